# The CPython extension module `maorl` (docs/python.md). The only target
# compiled with exceptions and RTTI (pybind11 needs both); it links the
# engine libraries, which stay -fno-exceptions. Built into build/python so
# `PYTHONPATH=build/python /usr/bin/python3 -c 'import maorl'` works.
pybind11_add_module(maorl_python MODULE
  module.cpp)
set_property(SOURCE module.cpp APPEND PROPERTY OBJECT_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/helpers_py.inc)
set_target_properties(maorl_python PROPERTIES
  OUTPUT_NAME maorl
  LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/python
  MAORL_EXCEPTIONS ON)
target_link_libraries(maorl_python PRIVATE maorl_harness)
# The type stubs beside the shared object, so editors and mypy find them.
add_custom_command(TARGET maorl_python POST_BUILD
  COMMAND ${CMAKE_COMMAND} -E copy_if_different ${CMAKE_CURRENT_SOURCE_DIR}/maorl.pyi ${PROJECT_BINARY_DIR}/python/maorl.pyi
  VERBATIM)
