# keylift::kitti — KITTI label/calib/result/ImageSets I/O, keypoints_2 files,
# the official AP evaluation and pose-error metrics. See DESIGN.md §1. It does
# not link keylift::cad: keypoint visibility by rendering is labelling/.
# No OpenCV here: the precision-recall PNGs are drawn by `keylift eval`.
keylift_add_library(NAME kitti
  SOURCES
    text_io.cc
    label.cc
    calib.cc
    image_sets.cc
    dataset.cc
    box_overlap.cc
    evaluation.cc
    evaluation_io.cc
    pose_errors.cc
    keypoint_label.cc
  PUBLIC_HEADERS box_overlap.h calib.h dataset.h evaluation.h evaluation_io.h
    image_sets.h keypoint_label.h label.h pose_errors.h  # not text_io.h (kitti::internal)
  PUBLIC_LINK keylift::solver
  PRIVATE_LINK keylift::util)  # file I/O, ParallelFor
