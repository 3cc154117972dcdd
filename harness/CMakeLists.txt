# The agents (step loop) are a library so tests can drive them; main.cpp is
# the maorl binary.
file(GLOB agent_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER agent_sources EXCLUDE REGEX ".*/main\\.cpp$")
if(agent_sources)
  add_library(maorl_harness STATIC ${agent_sources})
  target_link_libraries(maorl_harness PUBLIC maorl_engine_flags maorl_env maorl_models maorl_align maorl_core
                                              nlohmann_json::nlohmann_json maorl_hdf5)
  # nlohmann-json without exceptions (a throw would abort): public, so every
  # translation unit that includes harness/json_io.h sees the same definition.
  target_compile_definitions(maorl_harness PUBLIC JSON_NOEXCEPTION)
else()
  add_library(maorl_harness INTERFACE)
  target_link_libraries(maorl_harness INTERFACE maorl_engine_flags maorl_env maorl_models maorl_align maorl_core)
endif()
add_executable(maorl main.cpp)
target_link_libraries(maorl PRIVATE maorl_harness)
