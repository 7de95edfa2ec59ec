// Box overlaps as the KITTI object devkit measures them
// (evaluate_object_3d_offline.cpp: imageBoxOverlap, groundBoxOverlap,
// box3DOverlap), computed exactly:
//
//   2D   axis-aligned pixel boxes (x1, y1, x2, y2), no +1 pixel convention.
//   BEV  the rotated rectangles of two Box3d in the camera x–z plane
//        (length along the object x axis, width along z, rotated by yaw as
//        R_y does), intersected by convex polygon clipping.
//   3D   BEV intersection area × overlap of the vertical extents; KITTI's y
//        axis points down and location is the bottom centre, so a box spans
//        y ∈ [y − h, y].
//
// The criterion picks the denominator, as in the devkit: kUnion is IoU,
// kFirst divides by the first box (the detection; used for DontCare
// regions), kSecond by the second.
//
// Example:
//   double iou = keylift::kitti::Box3dOverlap(detection.box, truth.box);
#pragma once

#include <array>

#include <Eigen/Core>

#include "solver/box3d.h"

namespace keylift::kitti {

enum class OverlapCriterion { kUnion, kFirst, kSecond };

// Pixel boxes (x1, y1, x2, y2). 0 when they do not overlap with positive area.
double ImageBoxOverlap(const Eigen::Vector4d& a,
                       const Eigen::Vector4d& b,
                       OverlapCriterion criterion = OverlapCriterion::kUnion);

// The 4 corners of the box footprint in the camera x–z plane, in the order
// (+l/2,+w/2), (+l/2,−w/2), (−l/2,−w/2), (−l/2,+w/2) of the object frame.
std::array<Eigen::Vector2d, 4> BevCorners(const Box3d& box);

// Area of the intersection of two convex polygons given by their vertices in
// either winding order (Sutherland–Hodgman clipping).
double ConvexIntersectionArea(const Eigen::Vector2d* a, int num_a,
                              const Eigen::Vector2d* b, int num_b);

// Bird's-eye-view overlap of the two footprints. Areas use |l|·|w| so that
// DontCare rows (dims −1) are well defined; a zero-area union gives 0.
double BevOverlap(const Box3d& a,
                  const Box3d& b,
                  OverlapCriterion criterion = OverlapCriterion::kUnion);

// 3D overlap: BEV intersection × vertical overlap, volumes |h|·|w|·|l|.
double Box3dOverlap(const Box3d& a,
                    const Box3d& b,
                    OverlapCriterion criterion = OverlapCriterion::kUnion);

}  // namespace keylift::kitti
