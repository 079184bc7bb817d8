# The Python module `anymorph` (issue #27): pybind11 over the C++ libraries. It builds into
# build/python/anymorph/ (the compiled _core plus the pure-Python files beside it), importable with
# PYTHONPATH=build/python. ON by default; skipped, with the reason, when pybind11, the Python
# headers or numpy are missing.
option(ANYMORPH_PYTHON "Build the Python module anymorph (needs pybind11-dev, python3-dev, python3-numpy)" ON)
if(NOT ANYMORPH_PYTHON)
  message(STATUS "Python module: off (ANYMORPH_PYTHON=OFF)")
  return()
endif()

# Debian's python3-numpy and pybind11 serve /usr/bin/python3: prefer it to whatever python3 is first
# on PATH (a pyenv or venv without numpy), unless -DPython_EXECUTABLE says otherwise.
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python 3.8 COMPONENTS Interpreter Development.Module QUIET)
set(why "")
if(ANYMORPH_SANITIZE)
  # An AddressSanitizer module cannot be loaded into an interpreter built without it.
  set(why "ANYMORPH_SANITIZE builds cannot be imported by an uninstrumented Python")
elseif(NOT Python_FOUND)
  set(why "no Python 3 interpreter with its headers (python3-dev)")
else()
  set(PYBIND11_FINDPYTHON ON)
  find_package(pybind11 2.6 CONFIG QUIET)
  if(NOT pybind11_FOUND)
    set(why "pybind11 not found (pybind11-dev)")
  else()
    execute_process(COMMAND ${Python_EXECUTABLE} -c "import numpy"
                    RESULT_VARIABLE numpy_rc OUTPUT_QUIET ERROR_QUIET)
    if(NOT numpy_rc EQUAL 0)
      set(why "${Python_EXECUTABLE} cannot import numpy (python3-numpy)")
    endif()
  endif()
endif()
if(NOT why STREQUAL "")
  message(STATUS "Python module: off: ${why}; the rest builds without it")
  set(ANYMORPH_PYTHON_BUILT OFF PARENT_SCOPE)
  return()
endif()
message(STATUS "Python module: on (${Python_EXECUTABLE}, Python ${Python_VERSION}, pybind11 ${pybind11_VERSION})")
set(ANYMORPH_PYTHON_BUILT ON PARENT_SCOPE)
set(ANYMORPH_PYTHON_EXECUTABLE ${Python_EXECUTABLE} PARENT_SCOPE)

# A shared module links the static libraries: they are compiled position-independent (Debian's
# GCC makes PIE executables anyway; -fno-semantic-interposition keeps calls within a library
# direct and inlinable, as they are in the executable). Measured on the CLI: `bench sim` 1-3%
# and `bench policy` 0-3% slower than without, within the VM's noise.
set(ANYMORPH_PIC_TARGETS anymorph_morph anymorph_sim anymorph_policy anymorph_rl anymorph_draw
    anymorph_figures anymorph_build_info)
set_target_properties(${ANYMORPH_PIC_TARGETS} PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  foreach(t ${ANYMORPH_PIC_TARGETS})
    target_compile_options(${t} PRIVATE -fno-semantic-interposition)
  endforeach()
endif()

set(ANYMORPH_PY_DIR ${CMAKE_BINARY_DIR}/python/anymorph)
pybind11_add_module(anymorph_python MODULE NO_EXTRAS
  src/module.cpp
  src/env.cpp
  src/vec_env.cpp
  src/morph.cpp
  src/policy.cpp
  src/train.cpp)
target_include_directories(anymorph_python PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(anymorph_python PRIVATE anymorph_figures anymorph_draw anymorph_rl
                      anymorph_sim anymorph_policy anymorph_morph OpenMP::OpenMP_CXX)
set_target_properties(anymorph_python PROPERTIES OUTPUT_NAME _core
                      LIBRARY_OUTPUT_DIRECTORY ${ANYMORPH_PY_DIR})

# The pure-Python part, copied beside _core whenever it changes.
file(GLOB ANYMORPH_PY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/anymorph/*.py)
set(copied "")
foreach(src ${ANYMORPH_PY_SOURCES})
  get_filename_component(name ${src} NAME)
  add_custom_command(OUTPUT ${ANYMORPH_PY_DIR}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different ${src} ${ANYMORPH_PY_DIR}/${name}
                     DEPENDS ${src} VERBATIM)
  list(APPEND copied ${ANYMORPH_PY_DIR}/${name})
endforeach()
add_custom_target(anymorph_python_files ALL DEPENDS ${copied})
add_dependencies(anymorph_python anymorph_python_files)
