keylift_add_test(refine_command_test.cc LINK keylift_apps)
add_test(NAME cli_help COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cli_help_test.sh $<TARGET_FILE:keylift>)
keylift_add_test(cad_commands_test.cc LINK keylift_apps)
