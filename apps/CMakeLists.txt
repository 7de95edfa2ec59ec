find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)

# The sub-commands, as a library so tests/apps can call RunXxx directly.
add_library(keylift_apps STATIC
  cli.cc
  image_header.cc
  demo_command.cc
  drawing.cc
  object_json.cc
  eval_command.cc
  refine_command.cc
  synth_command.cc
  templates_command.cc
  label_command.cc
  show_command.cc
  shards.cc
  merge_command.cc)
target_include_directories(keylift_apps PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(keylift_apps PUBLIC
  keylift::solver CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_libraries(keylift_apps PUBLIC keylift::cad keylift::kitti keylift::labelling)
# Atomic writes, JSON checks (no apps/ header includes util/).
target_link_libraries(keylift_apps PRIVATE keylift::util)
# OpenCV draws the precision-recall PNGs of `keylift eval`.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
target_link_libraries(keylift_apps PRIVATE ${OpenCV_LIBS})
# keylift synth: the synthetic dataset generator.
target_link_libraries(keylift_apps PUBLIC keylift::synth)
if(TARGET keylift_network)
  target_sources(keylift_apps PRIVATE train_command.cc launcher.cc detect_command.cc calibrate_command.cc
    detection_drawing.cc
    detector_demo_command.cc)
  target_link_libraries(keylift_apps PUBLIC keylift::network)
  target_compile_definitions(keylift_apps PUBLIC KEYLIFT_HAVE_NETWORK)
endif()
target_compile_options(keylift_apps PRIVATE -Wall -Wextra)

add_executable(keylift keylift_main.cc)
target_link_libraries(keylift PRIVATE keylift_apps)
install(TARGETS keylift RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
