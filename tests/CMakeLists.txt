# One test program per tests/test_<layer>_*.cpp, registered with CTest. The
# layer prefix picks the library the test links, so a test of env/ builds
# without models/ or align/.
include(GoogleTest)

function(maorl_layer_library out name)
  if(name MATCHES "^(test|bench)_(alloc|core)_")
    set(${out} maorl_core PARENT_SCOPE)
  elseif(name MATCHES "^(test|bench)_env_")
    set(${out} maorl_env PARENT_SCOPE)
  elseif(name MATCHES "^(test|bench)_models_")
    set(${out} maorl_models PARENT_SCOPE)
  elseif(name MATCHES "^(test|bench)_align_")
    set(${out} maorl_align PARENT_SCOPE)
  else()
    set(${out} maorl_harness PARENT_SCOPE)
  endif()
endfunction()

file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  maorl_layer_library(layer ${name})
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${layer} maorl_heap_counter GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE MAORL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" MAORL_BINARY_DIR="${PROJECT_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST PROPERTIES TIMEOUT 900)
endforeach()

if(MAORL_BUILD_BENCHMARKS)
  file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(source ${bench_sources})
    get_filename_component(name ${source} NAME_WE)
    maorl_layer_library(layer ${name})
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${layer} benchmark::benchmark benchmark::benchmark_main)
    target_compile_definitions(${name} PRIVATE MAORL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
endif()

# The Python module's tests (tests/python, pytest under the interpreter the
# module was built for: /usr/bin/python3 unless configured otherwise), one
# CTest entry per file: Python.env, Python.dataset_align, Python.runs,
# Python.errors. They drive the maorl binary for the reference results.
if(MAORL_PYTHON)
  foreach(name env dataset_align runs errors)
    add_test(NAME Python.${name}
             COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/test_${name}.py)
    set_tests_properties(Python.${name} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;MAORL_BIN=$<TARGET_FILE:maorl>;PYTHONDONTWRITEBYTECODE=1"
      TIMEOUT 600)
  endforeach()
endif()
