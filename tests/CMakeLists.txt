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
    set(${out} maorl_harness_io PARENT_SCOPE)
  endif()
endfunction()

# A harness test links the highest room (harness/CMakeLists.txt) whose
# headers it includes; harness_test_util.h builds engines, so it counts as
# the engine room. A test that includes a room it does not link fails to
# build, so the choice follows the code.
function(maorl_harness_room out source)
  # The test's own includes, and those of the test files it includes (the
  # corpus test compiles the fuzz targets' sources).
  file(STRINGS ${source} includes REGEX "^#include \"")
  foreach(line ${includes})
    if(line MATCHES "^#include \"(tests/[a-z_/]+\\.(h|cpp))\"")
      file(STRINGS ${PROJECT_SOURCE_DIR}/${CMAKE_MATCH_1} nested REGEX "^#include \"")
      list(APPEND includes ${nested})
    endif()
  endforeach()
  set(room "")
  foreach(candidate agents engine report sweep cli)
    foreach(line ${includes})
      if(line MATCHES "harness/${candidate}/" OR (candidate STREQUAL "engine" AND line MATCHES "harness_test_util"))
        set(room ${candidate})
      endif()
    endforeach()
  endforeach()
  if(room)
    set(${out} maorl_harness_${room} PARENT_SCOPE)
  endif()
endfunction()

# The model cache of one CTest run (D90): testing::make_config points
# sngp.model_cache here, so the tests that fit the same model (data, sngp.*
# keys, seed) fit it once per run and read it after that, bit for bit
# (ModelCacheRuns). The setup test empties it before every CTest run, so no
# entry of an earlier build's arithmetic is ever read; the fit itself is
# still exercised by the first test of each key and by every test that
# bypasses make_config.
set(MAORL_TEST_MODEL_CACHE ${PROJECT_BINARY_DIR}/test-model-cache)
add_test(NAME TestModelCache.EmptiedBeforeTheRun COMMAND ${CMAKE_COMMAND} -E rm -rf ${MAORL_TEST_MODEL_CACHE})
set_tests_properties(TestModelCache.EmptiedBeforeTheRun PROPERTIES FIXTURES_SETUP test_model_cache)

file(GLOB test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(source ${test_sources})
  get_filename_component(name ${source} NAME_WE)
  maorl_layer_library(layer ${name})
  if(name MATCHES "^test_harness_")
    maorl_harness_room(layer ${source})
  endif()
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${layer} maorl_heap_counter GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE MAORL_SOURCE_DIR="${PROJECT_SOURCE_DIR}" MAORL_BINARY_DIR="${PROJECT_BINARY_DIR}")
  # The soak is the longest test under the sanitizers (about 10 minutes
  # there): a high COST starts it first, so that it overlaps the rest
  # instead of ending the run alone (a clean build has no timing history).
  set(cost "")
  if(name STREQUAL "test_harness_soak")
    set(cost COST 5000)
  endif()
  gtest_discover_tests(${name} DISCOVERY_MODE PRE_TEST PROPERTIES TIMEOUT 900 FIXTURES_REQUIRED test_model_cache
                       ENVIRONMENT "MAORL_TEST_MODEL_CACHE=${MAORL_TEST_MODEL_CACHE}" ${cost})
endforeach()

if(MAORL_BUILD_BENCHMARKS)
  file(GLOB bench_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_*.cpp)
  foreach(source ${bench_sources})
    get_filename_component(name ${source} NAME_WE)
    maorl_layer_library(layer ${name})
    if(name MATCHES "^bench_harness_")
      maorl_harness_room(layer ${source})
    endif()
    add_executable(${name} ${source})
    target_link_libraries(${name} PRIVATE ${layer} benchmark::benchmark benchmark::benchmark_main)
    target_compile_definitions(${name} PRIVATE MAORL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  endforeach()
endif()

# The sweep statistics cross-checked against numpy (tests/test_harness_stats.py
# drives stats_probe and the maorl binary). Debian's python3-numpy belongs to
# /usr/bin/python3, so that interpreter is preferred over any other python3 on
# PATH; without numpy the script exits 77 and CTest reports the test skipped.
add_executable(stats_probe stats_probe.cpp)
target_link_libraries(stats_probe PRIVATE maorl_harness_report)
if(EXISTS /usr/bin/python3)
  set(MAORL_TEST_PYTHON /usr/bin/python3)
else()
  find_program(MAORL_TEST_PYTHON python3)
endif()
if(MAORL_TEST_PYTHON)
  add_test(NAME HarnessStats.NumpyCrossCheck
           COMMAND ${MAORL_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_harness_stats.py $<TARGET_FILE:stats_probe> $<TARGET_FILE:maorl>)
  set_tests_properties(HarnessStats.NumpyCrossCheck PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
  # The Minari exports read with h5py (python3-h5py); exit 77 without it.
  add_test(NAME HarnessMinari.H5pyLayout
           COMMAND ${MAORL_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/test_harness_minari_h5py.py $<TARGET_FILE:maorl>)
  set_tests_properties(HarnessMinari.H5pyLayout PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 COST 3000)
  # No function over 70 lines in core/, alloc/, env/, models/, align/ and
  # harness/ (issue 14, item 6); the self-test runs the checker on made-up
  # files (a multi-line signature, braces in literals, a table, lambdas, the
  # CLI's reason comment) so that a broken checker cannot pass silently.
  add_test(NAME FunctionLength.SelfTest COMMAND ${MAORL_TEST_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/function-length.py --self-test)
  add_test(NAME FunctionLength.AtMost70Lines COMMAND ${MAORL_TEST_PYTHON} ${PROJECT_SOURCE_DIR}/scripts/function-length.py ${PROJECT_SOURCE_DIR})
else()
  message(STATUS "python3 not found: the numpy cross-check of the sweep statistics (HarnessStats.NumpyCrossCheck) is not registered")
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

# The field's own libraries (Gymnasium, Minari, d3rlpy, rliable, MiniGrid;
# docs/reliability.md): pytest under .venv, which scripts/test.sh makes from
# tests/python/requirements.txt before it runs CTest (scripts/python-env.sh).
# One CTest entry per file of tests/python/field; without the venv each fails
# and names the script that makes it, so a missing venv never reads as a pass.
set(MAORL_TEST_VENV ${PROJECT_SOURCE_DIR}/.venv CACHE PATH "virtual environment of the field-library tests")
if(MAORL_PYTHON)
  file(GLOB field_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/field/test_*.py)
  foreach(source ${field_tests})
    get_filename_component(name ${source} NAME_WE)
    string(REGEX REPLACE "^test_" "" name ${name})
    add_test(NAME Field.${name}
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/python/field/run.sh ${MAORL_TEST_VENV} ${source})
    set_tests_properties(Field.${name} PROPERTIES
      ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;MAORL_BIN=$<TARGET_FILE:maorl>;MAORL_STATS_PROBE=$<TARGET_FILE:stats_probe>;PYTHONDONTWRITEBYTECODE=1;MAORL_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
      TIMEOUT 900)
  endforeach()
  # rliable's bootstrap parity is the longest test of the first stage (2-3
  # minutes); registered last, it would otherwise start last on a clean build.
  if(TEST Field.rliable)
    set_tests_properties(Field.rliable PROPERTIES COST 8000)
  endif()
endif()

# The scripts of `maorl sweep --emit slurm` submitted to a real one-node Slurm that
# scripts/slurm-local.sh starts in a temporary folder (installing slurm-wlm and munge
# when they are missing): job array, afterok aggregation, a scancel and a time-limit
# kill, resubmission, and the state hashes against the local sweep (docs/scaling.md).
# Exit 77 (skipped, with the reason) only where Slurm cannot be set up on the machine;
# about two minutes, most of it waiting for Slurm's one-minute time limit to fire.
find_program(MAORL_BASH bash)
if(MAORL_BASH)
  add_test(NAME Slurm.SweepArray
           COMMAND ${MAORL_BASH} ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm_sweep.sh $<TARGET_FILE:maorl> ${PROJECT_SOURCE_DIR})
  # COST: started first, so its waiting for the time limit overlaps the CPU-bound tests.
  set_tests_properties(Slurm.SweepArray PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600 COST 10000)
endif()
