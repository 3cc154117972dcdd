# The CPython package `maorl` (docs/python.md): the compiled engine module
# maorl._core plus the pure-Python files of harness/python/maorl (__init__.py
# re-exports _core; gym.py is the Gymnasium environment). _core is the only
# target compiled with exceptions and RTTI (pybind11 needs both); it links the
# engine libraries, which stay -fno-exceptions. Built into build/python/maorl
# so `PYTHONPATH=build/python /usr/bin/python3 -c 'import maorl'` works.
set(maorl_package_dir ${PROJECT_BINARY_DIR}/python/maorl)
pybind11_add_module(maorl_python MODULE
  module.cpp)
set_property(SOURCE module.cpp APPEND PROPERTY OBJECT_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/helpers_py.inc)
set_target_properties(maorl_python PROPERTIES
  OUTPUT_NAME _core
  LIBRARY_OUTPUT_DIRECTORY ${maorl_package_dir}
  MAORL_EXCEPTIONS ON)
target_link_libraries(maorl_python PRIVATE maorl_harness)

# The package's Python files and the type stubs beside what they describe
# (_core.pyi next to _core*.so), copied whenever a source changes, not only
# when the extension relinks.
set(maorl_package_files __init__.py gym.py _core.pyi)
set(maorl_package_outputs)
foreach(file ${maorl_package_files})
  add_custom_command(OUTPUT ${maorl_package_dir}/${file}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/maorl/${file} ${maorl_package_dir}/${file}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/maorl/${file}
    VERBATIM)
  list(APPEND maorl_package_outputs ${maorl_package_dir}/${file})
endforeach()
add_custom_target(maorl_python_package ALL DEPENDS ${maorl_package_outputs})
add_dependencies(maorl_python maorl_python_package)

# Build trees from before the split hold a top-level maorl*.so and maorl.pyi;
# the package directory would shadow them, but a stale module beside it only
# misleads, so they go.
file(GLOB maorl_stale_module ${PROJECT_BINARY_DIR}/python/maorl.*.so ${PROJECT_BINARY_DIR}/python/maorl.pyi)
if(maorl_stale_module)
  file(REMOVE ${maorl_stale_module})
endif()
