# ctest python_install: installs the build into PREFIX and imports keylift
# from PREFIX/SITE_DIR alone (PYTHONPATH replaced, run from PREFIX).
file(REMOVE_RECURSE ${PREFIX})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${PREFIX} --component python
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc})")
endif()
file(GLOB module ${PREFIX}/${SITE_DIR}/keylift*.so)
if(NOT module)
  message(FATAL_ERROR "no keylift module under ${PREFIX}/${SITE_DIR}")
endif()
execute_process(
  COMMAND ${CMAKE_COMMAND} -E env --unset=PYTHONPATH PYTHONPATH=${PREFIX}/${SITE_DIR}
          ${PYTHON} -c "import keylift, os; print(keylift.__version__); print(os.path.dirname(keylift.__file__))"
  WORKING_DIRECTORY ${PREFIX}
  RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "import keylift from ${PREFIX}/${SITE_DIR} failed: ${err}")
endif()
string(REPLACE "\n" ";" lines "${out}")
list(GET lines 0 version)
list(GET lines 1 where)
if(NOT version STREQUAL VERSION)
  message(FATAL_ERROR "keylift.__version__ = '${version}', expected '${VERSION}'")
endif()
if(NOT where STREQUAL "${PREFIX}/${SITE_DIR}")
  message(FATAL_ERROR "keylift imported from ${where}, not from the prefix ${PREFIX}/${SITE_DIR}")
endif()
message(STATUS "keylift ${version} imported from ${where}")
file(REMOVE_RECURSE ${PREFIX})
