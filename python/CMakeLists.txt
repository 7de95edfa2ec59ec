# The Python extension module `keylift` (pybind11): the solver, the KITTI
# evaluation and, when the network is built, the detector. Optional: without
# pybind11, Python's headers or an interpreter that has numpy, the module is
# left out with a message and the rest of the build goes on.
#
# The interpreter: Python3_EXECUTABLE when given; else the first of `python3`
# on PATH and /usr/bin/python3 that imports numpy (on this project's machines
# PATH's python3 is a pyenv build without numpy, Debian's /usr/bin/python3
# has it). The module is built for that interpreter and the Python tests run
# with it (KEYLIFT_PYTHON_EXECUTABLE).
#
# Outputs: <build>/python/keylift.<abi>.so (tests put <build>/python on
# PYTHONPATH); `cmake --install` copies it to <prefix>/KEYLIFT_PYTHON_INSTALL_DIR
# (default lib/python3.X/site-packages).

function(keylift_python_off reason)
  message(STATUS "keylift: Python module off: ${reason} (-DKEYLIFT_WITH_PYTHON=OFF silences this)")
endfunction()

if(NOT Python3_EXECUTABLE)
  find_program(KEYLIFT_PATH_PYTHON3 python3)
  foreach(candidate ${KEYLIFT_PATH_PYTHON3} /usr/bin/python3)
    if(EXISTS ${candidate})
      execute_process(COMMAND ${candidate} -c "import numpy"
                      RESULT_VARIABLE no_numpy OUTPUT_QUIET ERROR_QUIET)
      if(no_numpy EQUAL 0)
        set(Python3_EXECUTABLE ${candidate} CACHE FILEPATH "Python interpreter of the keylift module")
        break()
      endif()
    endif()
  endforeach()
  if(NOT Python3_EXECUTABLE)
    keylift_python_off("no python3 that imports numpy (install python3-numpy or pass -DPython3_EXECUTABLE)")
    return()
  endif()
endif()

find_package(Python3 COMPONENTS Interpreter Development.Module)
if(NOT Python3_Development.Module_FOUND)
  keylift_python_off("no Python headers for ${Python3_EXECUTABLE} (install python3-dev)")
  return()
endif()
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import numpy"
                RESULT_VARIABLE no_numpy OUTPUT_QUIET ERROR_QUIET)
if(NOT no_numpy EQUAL 0)
  keylift_python_off("${Python3_EXECUTABLE} cannot import numpy (install python3-numpy)")
  return()
endif()
# pybind11 then uses FindPython3's interpreter and headers, not its own search.
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT pybind11_FOUND)
  keylift_python_off("pybind11 not found (install pybind11-dev)")
  return()
endif()
message(STATUS "keylift: Python module for ${Python3_EXECUTABLE} (Python ${Python3_VERSION}, pybind11 ${pybind11_VERSION})")

set(KEYLIFT_PYTHON_EXECUTABLE ${Python3_EXECUTABLE} CACHE INTERNAL "")
set(KEYLIFT_PYTHON_INSTALL_DIR
    "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/site-packages"
    CACHE STRING "Where `cmake --install` puts the keylift module, relative to the prefix")

set(sources module.cc conversions.cc solver_bindings.cc)
if(TARGET keylift_kitti AND TARGET keylift_cad)
  list(APPEND sources kitti_bindings.cc)
endif()
if(TARGET keylift_network)
  list(APPEND sources detector_bindings.cc)
endif()
# NO_EXTRAS: no LTO (it doubles the link time on these 2-core machines).
pybind11_add_module(keylift_python NO_EXTRAS ${sources})
set_target_properties(keylift_python PROPERTIES
  OUTPUT_NAME keylift
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
target_compile_features(keylift_python PRIVATE cxx_std_17)
target_compile_options(keylift_python PRIVATE -Wall -Wextra)
target_compile_definitions(keylift_python PRIVATE KEYLIFT_VERSION="${PROJECT_VERSION}")
target_link_libraries(keylift_python PRIVATE keylift::solver)
if(TARGET keylift_kitti AND TARGET keylift_cad)
  target_link_libraries(keylift_python PRIVATE keylift::kitti keylift::cad)
  target_compile_definitions(keylift_python PRIVATE KEYLIFT_PYTHON_HAVE_KITTI)
endif()
if(TARGET keylift_network)
  # The detector: libtorch is Debian's shared libtorch 1.13, the same
  # libraries Debian's python3-torch loads, so both can live in one process.
  find_package(nlohmann_json 3 REQUIRED)
  target_link_libraries(keylift_python PRIVATE keylift::network nlohmann_json::nlohmann_json)
  target_compile_definitions(keylift_python PRIVATE KEYLIFT_PYTHON_HAVE_NETWORK)
endif()
# COMPONENT python: `cmake --install build --component python` installs the
# module alone (a plain `cmake --install` installs it with everything else).
install(TARGETS keylift_python LIBRARY DESTINATION ${KEYLIFT_PYTHON_INSTALL_DIR} COMPONENT python)
