keylift_add_test(refine_command_test.cc LINK keylift_apps)
add_test(NAME cli_help COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_help_test.sh $<TARGET_FILE:keylift>)
# OpenCV decodes what `show` writes.
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
keylift_add_test(cad_commands_test.cc LINK keylift_apps ${OpenCV_LIBS})
keylift_add_test(cli_test.cc LINK keylift_apps)
# tests/data/bad/: one file per failure class, each run through its command.
keylift_add_test(bad_input_corpus_test.cc LINK keylift_apps)
target_compile_definitions(apps_bad_input_corpus_test PRIVATE
  KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# synth -> detect -> eval with the shipped model, bad frames, the demo. Run
# alone (2 torch threads; see tests/network/CMakeLists.txt).
if(TARGET keylift_network)
  add_executable(apps_detect_command_test detect_command_test.cc)
  target_link_libraries(apps_detect_command_test PRIVATE keylift_apps GTest::gtest GTest::gtest_main)
  target_compile_options(apps_detect_command_test PRIVATE -Wall -Wextra)
  gtest_discover_tests(apps_detect_command_test DISCOVERY_TIMEOUT 60
    PROPERTIES RUN_SERIAL TRUE ENVIRONMENT "KEYLIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR};OMP_WAIT_POLICY=PASSIVE")
endif()
