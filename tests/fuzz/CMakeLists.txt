# libFuzzer targets, one per reader of outside data (issue 8). Configure a
# separate tree with clang: scripts/fuzz.sh does
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DMAORL_FUZZ=ON -DMAORL_SANITIZE=ON
# and `cmake --build build-fuzz --target fuzz` builds all of them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "MAORL_FUZZ needs clang (libFuzzer); configure with CC=clang CXX=clang++")
endif()

# The warning-free guarantee is for the gcc build (-Werror there). clang 14
# warns about things gcc accepts (an unused private field, a float->double
# promotion gcc does not flag), and a fuzz tree must not stop on those, so
# in this tree warnings are shown but are not errors.
target_compile_options(maorl_flags INTERFACE -Wno-error)
# Coverage instrumentation for every library the fuzzers link, so libFuzzer
# is guided by the readers' branches, not only by the target files.
target_compile_options(maorl_flags INTERFACE -fsanitize=fuzzer-no-link)

# The engine room of the harness (engine, agents, io; harness/CMakeLists.txt),
# without the command-line rooms: the fuzzers call the readers directly, and
# the commands are not needed to restore a snapshot or resolve a configuration.

set(maorl_fuzzers fuzz_snapshot fuzz_config fuzz_layout fuzz_dataset_csv fuzz_minari)
foreach(name ${maorl_fuzzers})
  add_executable(${name} ${name}.cpp)
  # All four link the engine: the snapshot and config targets need it and
  # the binding table, and one library keeps the flags uniform.
  target_link_libraries(${name} PRIVATE maorl_harness_engine)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
add_custom_target(fuzz DEPENDS ${maorl_fuzzers})
