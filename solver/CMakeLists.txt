keylift_add_library(NAME solver
  SOURCES plausibility.cc camera.cc box3d.cc cad_template.cc object_observation.cc lifting.cc pose_refiner.cc
    frame_ground.cc internal/residual_blocks.cc
  PUBLIC_HEADERS box3d.h cad_template.h camera.h frame_ground.h geometry.h lifting.h object_observation.h
    plausibility.h pose_prior.h pose_refiner.h residuals.h
    internal/projection.h  # included by residuals.h (header-only)
  PUBLIC_LINK Eigen3::Eigen Ceres::ceres glog::glog
  PRIVATE_LINK keylift::util)  # ParallelFor (LiftAndRefineBatch)
