find_package(GTest REQUIRED)
include(GoogleTest)
add_subdirectory(util)
add_subdirectory(solver)
if(TARGET keylift_python)
  add_subdirectory(python)
endif()
if(KEYLIFT_SOLVER_ONLY)
  return()
endif()
foreach(module inference cad_models kitti labelling synth apps)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
if(TARGET keylift_network AND EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/network/CMakeLists.txt)
  add_subdirectory(network)
endif()
# scripts/fetch_weights.sh's cache and checks, without the network.
add_test(NAME fetch_weights
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/fetch_weights_test.sh ${PROJECT_SOURCE_DIR}/scripts/fetch_weights.sh)
# The Python diagnostics in scripts/ (stdlib only), where a python3 is found.
find_program(KEYLIFT_PYTHON3 python3)
if(KEYLIFT_PYTHON3)
  add_test(NAME truth_substitution
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/truth_substitution_test.sh
                   ${PROJECT_SOURCE_DIR}/scripts/truth_substitution.py)
  add_test(NAME nees
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/nees_test.sh ${PROJECT_SOURCE_DIR}/scripts/nees.py)
  add_test(NAME keypoint_errors
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/keypoint_errors_test.sh
                   ${PROJECT_SOURCE_DIR}/scripts/keypoint_errors.py)
  if(TARGET keylift)
    add_test(NAME table1
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/scripts/table1_test.sh $<TARGET_FILE:keylift>
                     ${PROJECT_SOURCE_DIR}/scripts/table1.py)
  endif()
endif()
