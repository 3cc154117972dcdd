// The one source of each room's link check (harness/CMakeLists.txt): a shared
// object needs a source of its own; the room's code comes in whole-archive.
namespace maorl {
int harness_link_check_anchor = 0;
}  // namespace maorl
