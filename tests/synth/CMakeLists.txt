keylift_add_test(car_distribution_test.cc LINK keylift::synth)
keylift_add_test(scene_test.cc LINK keylift::synth)
keylift_add_test(scene_labels_test.cc LINK keylift::synth)
keylift_add_test(scene_renderer_test.cc LINK keylift::synth)
keylift_add_test(dataset_generator_test.cc LINK keylift::synth)
keylift_add_test(dataset_statistics_test.cc LINK keylift::synth)
if(TARGET keylift_apps)
  keylift_add_test(synth_command_test.cc LINK keylift_apps)
  # The kill test runs the real executable in a child process.
  add_dependencies(synth_synth_command_test keylift)
  target_compile_definitions(synth_synth_command_test PRIVATE
    KEYLIFT_BINARY="$<TARGET_FILE:keylift>")
endif()
