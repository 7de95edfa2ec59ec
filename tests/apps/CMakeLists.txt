keylift_add_test(refine_command_test.cc LINK keylift_apps)
add_test(NAME cli_help COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_help_test.sh $<TARGET_FILE:keylift>)
keylift_add_test(cad_commands_test.cc LINK keylift_apps)
keylift_add_test(cli_test.cc LINK keylift_apps)
# tests/data/bad/: one file per failure class, each run through its command.
keylift_add_test(bad_input_corpus_test.cc LINK keylift_apps)
target_compile_definitions(apps_bad_input_corpus_test PRIVATE
  KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
