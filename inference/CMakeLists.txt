# keylift::inference: torch-free stages from decoded network heads to 3D
# boxes (select keypoints -> lift -> refine -> frame ground -> score), each a
# function of value types. network/'s Detector runs the network, decodes its
# tensors into DetectionHeads and calls FromHeads.
keylift_add_library(NAME inference
  SOURCES inference_options.cc stages.cc from_heads.cc
  PUBLIC_HEADERS detection_heads.h inference_options.h stages.h from_heads.h
  PUBLIC_LINK keylift::solver Eigen3::Eigen)
