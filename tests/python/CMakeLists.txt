# Python tests of the keylift module (python/), standard-library unittest run
# with the interpreter the module was built for, the build tree's module on
# PYTHONPATH. KEYLIFT_DATA (e.g. /work/shared/data) passes through from the
# environment; tests that need it skip without it.
add_executable(python_solver_peer solver_peer.cc)
target_link_libraries(python_solver_peer PRIVATE keylift::solver)
target_compile_options(python_solver_peer PRIVATE -Wall -Wextra)

set(env
  "PYTHONPATH=$<TARGET_FILE_DIR:keylift_python>:${CMAKE_CURRENT_SOURCE_DIR}"
  "KEYLIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "KEYLIFT_SOLVER_PEER=$<TARGET_FILE:python_solver_peer>"
  "OMP_WAIT_POLICY=PASSIVE")
if(TARGET keylift)
  list(APPEND env "KEYLIFT_BIN=$<TARGET_FILE:keylift>")
endif()

# keylift_add_python_test(<name>): tests/python/test_<name>.py as ctest python_<name>.
function(keylift_add_python_test name)
  add_test(NAME python_${name}
           COMMAND ${KEYLIFT_PYTHON_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/test_${name}.py -v)
  set_tests_properties(python_${name} PROPERTIES ENVIRONMENT "${env}" TIMEOUT 600)
endfunction()

foreach(name module solver peer errors leaks)
  keylift_add_python_test(${name})
endforeach()
if(TARGET keylift_kitti AND TARGET keylift_cad)
  keylift_add_python_test(kitti)
endif()
if(TARGET keylift_network)
  keylift_add_python_test(detector)
endif()

# From an install prefix: `cmake --install` into a fresh folder, then the
# import with only that prefix's site-packages on the path.
add_test(NAME python_install
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                 -DPREFIX=${CMAKE_CURRENT_BINARY_DIR}/install_test
                 -DPYTHON=${KEYLIFT_PYTHON_EXECUTABLE}
                 -DSITE_DIR=${KEYLIFT_PYTHON_INSTALL_DIR}
                 -DVERSION=${PROJECT_VERSION}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)

# bench/python_bench.py keeps running (a smoke run: 30 cars, no timing claim).
add_test(NAME python_bench_smoke
         COMMAND ${KEYLIFT_PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/python_bench.py
                 --peer $<TARGET_FILE:python_solver_peer> --cars 30 --rounds 1 --repeat 1
                 --json ${CMAKE_CURRENT_BINARY_DIR}/python_bench_smoke.json)
set_tests_properties(python_bench_smoke PROPERTIES ENVIRONMENT "${env}" TIMEOUT 300)
