# keylift::labelling — keypoint labels from 3D ground truth: the CAD template
# of each car at its pose, visibility by a z-buffer of every labelled object.
# Sits above kitti/ (files) and cad_models/ (meshes, rasteriser); see
# labelling/keypoint_labels.h.
keylift_add_library(NAME labelling
  SOURCES keypoint_labels.cc
  PUBLIC_HEADERS keypoint_labels.h
  PUBLIC_LINK keylift::kitti keylift::cad)
