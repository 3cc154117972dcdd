cmake_minimum_required(VERSION 3.25)
project(maorl VERSION 0.1.0 LANGUAGES C CXX)

# A Release build is the default: experiments are run, not debugged, and the
# golden hashes are pinned for the Release flags below.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# The instruction-set level is a pinned build setting: Eigen's vector code,
# and therefore every golden state hash, depends on it. Two levels have
# pinned golden hashes: x86-64-v4 (AVX-512; 1.8-1.9x faster SNGP training on
# the machine of record) and x86-64-v3 (AVX2, FMA; Haswell and later). "auto"
# (the default) picks v4 when the CPU configuring the build has it and v3
# otherwise, so a build always runs where it was configured; pin a level
# explicitly to build for other machines. "native" is allowed on request but
# has no pinned hashes. See docs/architecture.md.
set(MAORL_ISA "auto" CACHE STRING "Target ISA level passed to -march (auto, x86-64, x86-64-v2, x86-64-v3, x86-64-v4, native)")
set_property(CACHE MAORL_ISA PROPERTY STRINGS auto x86-64 x86-64-v2 x86-64-v3 x86-64-v4 native)
if(MAORL_ISA STREQUAL "auto")
  include(CheckCXXSourceRuns)
  set(CMAKE_REQUIRED_FLAGS "-march=x86-64")
  # Feature by feature (the set core/determinism.cpp checks at run time):
  # clang 14 does not know the level names.
  check_cxx_source_runs("
    int main() {
      __builtin_cpu_init();
      return __builtin_cpu_supports(\"avx2\") && __builtin_cpu_supports(\"fma\") && __builtin_cpu_supports(\"bmi2\") &&
             __builtin_cpu_supports(\"avx512f\") && __builtin_cpu_supports(\"avx512bw\") &&
             __builtin_cpu_supports(\"avx512cd\") && __builtin_cpu_supports(\"avx512dq\") &&
             __builtin_cpu_supports(\"avx512vl\") ? 0 : 1;
    }" MAORL_CPU_HAS_X86_64_V4)
  unset(CMAKE_REQUIRED_FLAGS)
  if(MAORL_CPU_HAS_X86_64_V4)
    set(MAORL_ISA_RESOLVED "x86-64-v4")
  else()
    set(MAORL_ISA_RESOLVED "x86-64-v3")
  endif()
  message(STATUS "MAORL_ISA=auto: building for ${MAORL_ISA_RESOLVED} (pin with -DMAORL_ISA=...)")
else()
  set(MAORL_ISA_RESOLVED "${MAORL_ISA}")
endif()
option(MAORL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MAORL_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)
# The CPython extension module (harness/python, docs/python.md). It links the
# engine's static libraries into a shared object, so those are compiled as
# position-independent code when it is on (no effect on results: the golden
# hashes are the same either way).
option(MAORL_PYTHON "Build the Python module 'maorl' into build/python (needs pybind11-dev, python3-dev)" ON)
if(MAORL_PYTHON)
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
endif()

# ---- dependencies (Debian packages only) ------------------------------------
find_package(Eigen3 3.4 NO_MODULE QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR "Eigen 3.4 not found. Install it with: apt-get install libeigen3-dev")
endif()

find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse)
find_library(CHOLMOD_LIBRARY cholmod)
find_library(SUITESPARSECONFIG_LIBRARY suitesparseconfig)
if(NOT CHOLMOD_INCLUDE_DIR OR NOT CHOLMOD_LIBRARY OR NOT SUITESPARSECONFIG_LIBRARY)
  message(FATAL_ERROR "SuiteSparse (CHOLMOD) not found. Install it with: apt-get install libsuitesparse-dev")
endif()
add_library(maorl_suitesparse INTERFACE)
target_include_directories(maorl_suitesparse SYSTEM INTERFACE ${CHOLMOD_INCLUDE_DIR})
target_link_libraries(maorl_suitesparse INTERFACE ${CHOLMOD_LIBRARY} ${SUITESPARSECONFIG_LIBRARY})

find_path(XXHASH_INCLUDE_DIR xxhash.h)
find_library(XXHASH_LIBRARY NAMES libxxhash.a xxhash)
if(NOT XXHASH_INCLUDE_DIR OR NOT XXHASH_LIBRARY)
  message(FATAL_ERROR "xxHash not found. Install it with: apt-get install libxxhash-dev")
endif()

find_path(TOMLPP_INCLUDE_DIR toml++/toml.h)
if(NOT TOMLPP_INCLUDE_DIR)
  message(FATAL_ERROR "toml++ not found. Install it with: apt-get install libtomlplusplus-dev")
endif()

# JSON files of the harness (summary.json, halt_metrics.json, the profile
# trace), without exceptions: harness/io/json_io.h. The engine core never uses it.
find_package(nlohmann_json 3.10 CONFIG QUIET)
if(NOT nlohmann_json_FOUND)
  message(FATAL_ERROR "nlohmann-json not found. Install it with: apt-get install nlohmann-json3-dev")
endif()

# Minari datasets (HDF5, the C API: no exceptions), harness/io/minari.cpp only.
find_package(HDF5 COMPONENTS C QUIET)
if(NOT HDF5_FOUND)
  message(FATAL_ERROR "HDF5 not found. Install it with: apt-get install libhdf5-dev")
endif()
add_library(maorl_hdf5 INTERFACE)
target_include_directories(maorl_hdf5 SYSTEM INTERFACE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(maorl_hdf5 INTERFACE ${HDF5_C_DEFINITIONS} ${HDF5_DEFINITIONS})
target_link_libraries(maorl_hdf5 INTERFACE ${HDF5_C_LIBRARIES})

if(MAORL_PYTHON)
  # Debian's numpy and pytest belong to /usr/bin/python3; a pyenv (or other)
  # python first on PATH would otherwise be found and the module would not
  # import under the interpreter the tests use. Override with
  # -DPython3_EXECUTABLE=... to build for another interpreter.
  if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter the module is built for")
  endif()
  find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
  find_package(pybind11 CONFIG QUIET)
  if(NOT Python3_FOUND OR NOT pybind11_FOUND)
    message(FATAL_ERROR "The Python module needs python3-dev and pybind11-dev. Install them with: "
                        "apt-get install python3-dev pybind11-dev (or configure with -DMAORL_PYTHON=OFF)")
  endif()
  message(STATUS "Python module for ${Python3_EXECUTABLE} (${Python3_VERSION})")
endif()

find_package(GTest QUIET)
if(NOT GTest_FOUND)
  message(FATAL_ERROR "GoogleTest not found. Install it with: apt-get install libgtest-dev")
endif()
if(MAORL_BUILD_BENCHMARKS)
  find_package(benchmark QUIET)
  if(NOT benchmark_FOUND)
    message(FATAL_ERROR "Google Benchmark not found. Install it with: apt-get install libbenchmark-dev (or configure with -DMAORL_BUILD_BENCHMARKS=OFF)")
  endif()
endif()

# ---- flags -------------------------------------------------------------------
# Determinism: no fused multiply-add contraction by the compiler, no fast-math,
# a pinned -march. Eigen's explicit FMA intrinsics are governed by MAORL_ISA.
# -fno-math-errno changes no result; it lets GCC vectorise std::sqrt.
add_library(maorl_flags INTERFACE)
target_compile_options(maorl_flags INTERFACE
  -march=${MAORL_ISA_RESOLVED} -ffp-contract=off -fno-fast-math -fno-math-errno
  -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wunused -Wnull-dereference
  -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough -Werror)
target_include_directories(maorl_flags INTERFACE ${PROJECT_SOURCE_DIR})
target_compile_definitions(maorl_flags INTERFACE MAORL_ISA_NAME="${MAORL_ISA_RESOLVED}")
# GCC 12's own AVX-512 headers trip -Wuninitialized and
# -Wmaybe-uninitialized through their _mm512_undefined_* helpers (GCC bug
# 105593, fixed in GCC 13), so with AVX-512 enabled those two warnings are
# off; the x86-64-v3 build, which .ci/run also compiles, keeps them.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13 AND
   (MAORL_ISA_RESOLVED STREQUAL "x86-64-v4" OR MAORL_ISA_RESOLVED STREQUAL "native"))
  target_compile_options(maorl_flags INTERFACE -Wno-uninitialized -Wno-maybe-uninitialized)
endif()
if(MAORL_SANITIZE)
  target_compile_options(maorl_flags INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(maorl_flags INTERFACE -fsanitize=address,undefined)
endif()

# The engine libraries: no exceptions, no RTTI.
add_library(maorl_engine_flags INTERFACE)
target_link_libraries(maorl_engine_flags INTERFACE maorl_flags)
# A consumer that sets the target property MAORL_EXCEPTIONS (only the Python
# module, harness/python) keeps exceptions and RTTI for its own sources; the
# engine libraries it links are compiled without, as everywhere else.
target_compile_options(maorl_engine_flags INTERFACE $<$<NOT:$<BOOL:$<TARGET_PROPERTY:MAORL_EXCEPTIONS>>>:-fno-exceptions$<SEMICOLON>-fno-rtti>)
target_compile_definitions(maorl_engine_flags INTERFACE EIGEN_NO_EXCEPTIONS)

# Adds a component library from every .cpp in the current directory.
function(maorl_component name)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  if(sources)
    add_library(${name} STATIC ${sources})
    target_link_libraries(${name} PUBLIC maorl_engine_flags ${ARGN})
  else()
    # A component with headers only (or not yet written) is an interface library.
    add_library(${name} INTERFACE)
    target_link_libraries(${name} INTERFACE maorl_engine_flags ${ARGN})
  endif()
endfunction()

add_subdirectory(alloc)
add_subdirectory(core)
add_subdirectory(env)
add_subdirectory(models)
add_subdirectory(align)
add_subdirectory(harness)
if(MAORL_PYTHON)
  add_subdirectory(harness/python)
endif()

enable_testing()
add_subdirectory(tests)
option(MAORL_FUZZ "Build libFuzzer targets (needs clang)" OFF)
if(MAORL_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
