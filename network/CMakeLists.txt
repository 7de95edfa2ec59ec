# keylift::network — the libtorch model (DESIGN.md §1, §5b). Only this module
# and apps/ see torch; every header that code outside network/ includes
# (config.h, detector.h, trainer.h) is torch-free.
find_package(Torch REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Threads REQUIRED)
keylift_add_library(NAME network
  SOURCES
    calibration.cc
    config.cc
    backbone.cc
    tfjs_weights.cc
    keras_resnet.cc
    ops.cc
    rpn.cc
    roi_heads.cc
    lift.cc
    consistency_loss.cc
    keylift_net.cc
    data.cc
    model_file.cc
    trainer.cc
    detector.cc
    detection_json.cc
    validation.cc
    distributed.cc
    process_group.cc
  PUBLIC_HEADERS backbone.h calibration.h config.h consistency_loss.h data.h detection_json.h detector.h distributed.h keras_resnet.h
    keylift_net.h lift.h model_file.h ops.h roi_heads.h rpn.h tfjs_weights.h trainer.h validation.h  # not process_group.h (the trainer's)
  PUBLIC_LINK keylift::solver keylift::inference keylift::cad keylift::kitti keylift::synth
    opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE_LINK keylift::util nlohmann_json::nlohmann_json Threads::Threads)
target_link_libraries(keylift_network PUBLIC ${TORCH_LIBRARIES})
# minizip (libminizip-dev) checks a model file's zip CRCs before libtorch
# parses it (network/model_file.cc).
find_package(PkgConfig REQUIRED)
pkg_check_modules(MINIZIP REQUIRED IMPORTED_TARGET minizip)
target_link_libraries(keylift_network PRIVATE PkgConfig::MINIZIP)
# c10d's ProcessGroupGloo (data-parallel training) needs gloo's headers
# (libgloo-dev; libtorch itself links libgloo.so.0).
find_path(GLOO_INCLUDE_DIR gloo/algorithm.h)
if(NOT GLOO_INCLUDE_DIR)
  message(FATAL_ERROR "gloo headers not found: install libgloo-dev (scripts/setup.sh does)")
endif()
target_include_directories(keylift_network PRIVATE ${GLOO_INCLUDE_DIR})
set_source_files_properties(process_group.cc PROPERTIES COMPILE_DEFINITIONS USE_C10D_GLOO)
# The shipped model: DefaultModelPath() finds it in the source tree, else installed.
target_compile_definitions(keylift_network PRIVATE KEYLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  KEYLIFT_INSTALLED_MODEL="${CMAKE_INSTALL_FULL_DATADIR}/keylift/models/keylift_small.pt")
install(FILES ${PROJECT_SOURCE_DIR}/models/keylift_small.pt ${PROJECT_SOURCE_DIR}/models/keylift_small.json
  DESTINATION ${CMAKE_INSTALL_DATADIR}/keylift/models)
