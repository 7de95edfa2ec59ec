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
target_compile_definitions(network_config_test PRIVATE
  KEYLIFT_TEST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
keylift_add_test(model_file_test.cc LINK keylift::network)
keylift_add_test(torchvision_test.cc LINK keylift::network)
# Trains a tiny network on 4 synthetic frames (about a minute on 2 cores),
# plus the determinism / resume contract of keylift train.
keylift_add_test(overfit_test.cc LINK keylift::network keylift::synth)
