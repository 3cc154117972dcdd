# Arenas and fixed-capacity containers: the bottom layer.
maorl_component(maorl_alloc)

# Heap-allocation counter for tests (replaces global operator new/delete and
# the malloc family); linked only into test programs, never into the engine.
add_library(maorl_heap_counter STATIC heap_counter/heap_counter.cpp)
target_link_libraries(maorl_heap_counter PUBLIC maorl_flags)
