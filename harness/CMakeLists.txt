# The harness as rooms (docs/architecture.md, "Rooms"). Each sub-folder is one
# static library and links only the rooms below it:
#
#   cli -> sweep -> report -> engine -> agents -> io   (then align, models, env, core)
#
# io      files, JSON, Minari/CSV dataset files, CLI error lines, progress lines
# agents  one file per agent family and the learned model; the step loop's hooks
# engine  the Engine state, engine_init/step/snapshot, the run configuration
# report  statistics, run scores, SVG/PNG, `maorl figures`
# sweep   `maorl sweep`: options, run folders, scheduler, tables, Slurm
# cli     the `maorl` binary: main, the command table and the other commands
#
# agents/ sees engine/engine.h as a header (the Engine struct is the agents'
# state) but may call nothing in engine/: the link checks below enforce it.
function(maorl_room name dir)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.cpp)
  list(FILTER sources EXCLUDE REGEX ".*/main\\.cpp$")
  add_library(${name} STATIC ${sources})
  target_link_libraries(${name} PUBLIC maorl_engine_flags ${ARGN})
  # A room must link on its own: a shared object of the whole room with no
  # undefined symbols left, linked against only the rooms it names. A call
  # into a room above (or one not named) fails this link. Needs PIC objects,
  # which the default build has (MAORL_PYTHON); the sanitizer and fuzz trees
  # skip it (their runtime symbols are resolved only in an executable).
  if(CMAKE_POSITION_INDEPENDENT_CODE AND NOT MAORL_SANITIZE AND NOT MAORL_FUZZ)
    add_library(${name}_link_check SHARED ${CMAKE_CURRENT_SOURCE_DIR}/link_check.cpp)
    target_link_libraries(${name}_link_check PRIVATE "$<LINK_LIBRARY:WHOLE_ARCHIVE,${name}>" ${ARGN})
    target_link_options(${name}_link_check PRIVATE -Wl,--no-undefined)
    set_target_properties(${name}_link_check PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/link_check)
  endif()
endfunction()

maorl_room(maorl_harness_io io maorl_env maorl_core nlohmann_json::nlohmann_json maorl_hdf5)
# nlohmann-json without exceptions (a throw would abort): public, so every
# translation unit that includes harness/io/json_io.h sees the same definition.
target_compile_definitions(maorl_harness_io PUBLIC JSON_NOEXCEPTION)
maorl_room(maorl_harness_agents agents maorl_harness_io maorl_align maorl_models maorl_env maorl_core)
maorl_room(maorl_harness_engine engine maorl_harness_agents maorl_harness_io maorl_align maorl_models maorl_env maorl_core)
maorl_room(maorl_harness_report report maorl_harness_engine maorl_harness_io maorl_core)
maorl_room(maorl_harness_sweep sweep maorl_harness_report maorl_harness_engine maorl_harness_io maorl_core)
maorl_room(maorl_harness_cli cli maorl_harness_sweep maorl_harness_report maorl_harness_engine maorl_harness_agents
           maorl_harness_io maorl_align maorl_models maorl_env maorl_core)

# Everything the harness is, for the Python module, the top-level tests and
# the fuzzers' configuration of the engine.
add_library(maorl_harness INTERFACE)
target_link_libraries(maorl_harness INTERFACE maorl_harness_cli)

# The binary stays at build/harness/maorl, where the README, scripts and
# tests call it.
add_executable(maorl cli/main.cpp)
target_link_libraries(maorl PRIVATE maorl_harness_cli)
set_target_properties(maorl PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
