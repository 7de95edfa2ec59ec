# keylift::synth — synthetic KITTI-format scenes rendered from the CAD meshes.
# See DESIGN.md §1 and the README section "Synthetic scenes".
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Threads REQUIRED)
keylift_add_library(NAME synth
  SOURCES
    car_distribution.cc
    car_distribution_default.cc
    dataset_generator.cc
    dataset_statistics.cc
    scene.cc
    scene_labels.cc
    scene_renderer.cc
  PUBLIC_HEADERS car_distribution.h dataset_generator.h dataset_statistics.h random.h scene.h scene_labels.h
    scene_renderer.h
  PUBLIC_LINK keylift::cad keylift::kitti keylift::labelling opencv_core opencv_imgproc opencv_imgcodecs
  PRIVATE_LINK keylift::util Threads::Threads)
