keylift_add_library(NAME solver
  SOURCES plausibility.cc camera.cc box3d.cc cad_template.cc object_observation.cc lifting.cc pose_refiner.cc internal/residual_blocks.cc
  PUBLIC_LINK Eigen3::Eigen Ceres::ceres glog::glog)
