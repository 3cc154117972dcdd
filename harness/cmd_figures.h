// maorl figures DIR: SVG figures from run folders (see cmd_figures.cpp).
#pragma once

namespace maorl {

int cmd_figures(int argc, char** argv);

}  // namespace maorl
