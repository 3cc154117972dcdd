// maorl align --dataset FILE --rollout FILE [...] --out PRIORITIES.csv
#pragma once

namespace maorl {

int cmd_align(int argc, char** argv);

}  // namespace maorl
