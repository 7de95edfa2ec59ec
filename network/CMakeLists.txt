# keylift::network — the libtorch model (DESIGN.md §1, §5b). Only this module
# and apps/ see torch; every header that code outside network/ includes
# (config.h, detector.h, trainer.h) is torch-free.
find_package(Torch REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Threads REQUIRED)
keylift_add_library(NAME network
  SOURCES
    config.cc
    backbone.cc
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
  PUBLIC_HEADERS backbone.h config.h consistency_loss.h data.h detector.h keylift_net.h lift.h
    model_file.h ops.h roi_heads.h rpn.h trainer.h
  PUBLIC_LINK keylift::solver keylift::cad keylift::kitti keylift::synth
    opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE_LINK nlohmann_json::nlohmann_json Threads::Threads)
target_link_libraries(keylift_network PUBLIC ${TORCH_LIBRARIES})
# The shipped model: DefaultModelPath() finds it in the source tree, else installed.
target_compile_definitions(keylift_network PRIVATE KEYLIFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  KEYLIFT_INSTALLED_MODEL="${CMAKE_INSTALL_FULL_DATADIR}/keylift/models/keylift_small.pt")
install(FILES ${PROJECT_SOURCE_DIR}/models/keylift_small.pt ${PROJECT_SOURCE_DIR}/models/keylift_small.json
  DESTINATION ${CMAKE_INSTALL_DATADIR}/keylift/models)
