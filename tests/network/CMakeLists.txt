# Tests of keylift::network (the libtorch model), one executable per file.
keylift_add_test(ops_test.cc LINK keylift::network)
# The NMS reference: OpenCV's dnn::NMSBoxes, in this test only, when present.
find_package(OpenCV 4 QUIET COMPONENTS dnn)
if(OpenCV_FOUND AND TARGET opencv_dnn)
  target_link_libraries(network_ops_test PRIVATE opencv_dnn)
  target_compile_definitions(network_ops_test PRIVATE KEYLIFT_HAVE_OPENCV_DNN=1)
endif()
keylift_add_test(lift_test.cc LINK keylift::network)
keylift_add_test(consistency_loss_test.cc LINK keylift::network)
keylift_add_test(config_test.cc LINK keylift::network)
keylift_add_test(detector_score_test.cc LINK keylift::network)
keylift_add_test(data_test.cc LINK keylift::network keylift::synth)
find_package(nlohmann_json 3 REQUIRED)
keylift_add_test(calibration_test.cc LINK keylift::network nlohmann_json::nlohmann_json)
target_compile_definitions(network_config_test PRIVATE
  KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
keylift_add_test(model_file_test.cc LINK keylift::network)
keylift_add_test(torchvision_test.cc LINK keylift::network)
# Trains a tiny network on 4 synthetic frames (about two minutes on 2 cores),
# plus the determinism / resume contract of keylift train. Run alone: two
# 2-thread torch processes on 2 cores spend most of their time in OpenMP's
# spin-waits (measured: 2.5x the CPU time for the same work).
add_executable(network_overfit_test overfit_test.cc)
target_link_libraries(network_overfit_test PRIVATE keylift::network keylift::synth keylift::util GTest::gtest GTest::gtest_main)
target_compile_options(network_overfit_test PRIVATE -Wall -Wextra)
gtest_discover_tests(network_overfit_test DISCOVERY_TIMEOUT 60
  PROPERTIES RUN_SERIAL TRUE ENVIRONMENT "KEYLIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
# Data-parallel training: real `keylift train` processes (2 ranks on
# loopback), about a minute; run alone for the same reason as the overfit test.
add_executable(network_distributed_test distributed_test.cc)
target_link_libraries(network_distributed_test PRIVATE keylift::network GTest::gtest GTest::gtest_main)
target_compile_options(network_distributed_test PRIVATE -Wall -Wextra)
add_dependencies(network_distributed_test keylift)
target_compile_definitions(network_distributed_test PRIVATE KEYLIFT_BINARY="$<TARGET_FILE:keylift>")
gtest_discover_tests(network_distributed_test DISCOVERY_TIMEOUT 60
  PROPERTIES RUN_SERIAL TRUE TIMEOUT 400 ENVIRONMENT "KEYLIFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
target_compile_definitions(network_model_file_test PRIVATE KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
keylift_add_test(tfjs_weights_test.cc LINK keylift::network)
# Keras' ImageNet ResNet50 (scripts/fetch_weights.sh) classifying darknet's
# sample photographs (Debian's darknet package); skips without either.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
keylift_add_test(keras_resnet_test.cc LINK keylift::network opencv_imgcodecs opencv_imgproc)
