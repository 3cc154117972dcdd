// maorl profile [run options] [--steps N] [--trace FILE]
#pragma once

namespace maorl {

int cmd_profile(int argc, char** argv);

}  // namespace maorl
