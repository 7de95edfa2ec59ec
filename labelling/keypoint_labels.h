// Keypoint labels from 3D ground truth (paper §4 "Dataset"): every car gets the
// CAD template of its dimensions (cad::AssignTemplate), placed at its
// ground-truth pose and scaled to its dimensions; its 14 keypoints are
// projected with P2 and are visible when inside the image and not hidden by any
// labelled object of the frame (itself included), by a depth test against the
// z-buffer of all objects of the frame rendered together with cad::Rasterise.
// `keylift label` and the synthetic-scene generator (synth/) both call
// ComputeKeypointLabels, so the labels of real and synthetic frames come from
// the same code. This module sits above kitti/ (label and keypoints_2 files)
// and cad_models/ (meshes, rasteriser): kitti/ itself renders nothing.
//
// Occluders. Every labelled object with a 3D box is rendered: Car and Van with
// their CAD template; Truck, Tram and Misc as their box; Pedestrian and
// Person_sitting as an upright prism inscribed in the box; Cyclist as a
// bicycle slab plus a rider (cad_models/occluder_meshes.h). DontCare regions
// (2D boxes without 3D) decide nothing: a keypoint inside one keeps the answer
// of the depth test, and KeypointLabel::in_dont_care records it, so that a
// trainer can treat such keypoints as unknown (keypoints_2 files do not carry
// it; their format is DESIGN §6).
//
// Visibility rule. A keypoint at camera depth z (camera-0 z) projecting to
// (u, v) is visible when
//   - its projective depth is > the rasteriser's near plane,
//   - (u, v) lies in the image: -0.5 <= u < width - 0.5, -0.5 <= v < height - 0.5,
//   - the pixel centres around (u, v) that show a surface at depth
//     >= z - tolerance carry at least min_support (default 1/2) of the
//     bilinear weight of (u, v) among the (up to 4) centres floor(u) ..
//     floor(u) + 1, floor(v) .. floor(v) + 1 (clamped to the image), with
//     tolerance = depth_tolerance_m + depth_tolerance_rel * z (defaults
//     0.10 m + 1 % of z: the centres sample the surface up to a pixel away).
// A centre with no surface supports nothing: a keypoint on a silhouette edge
// (a rear hub seen from straight behind, just outside the body's outline; a
// headlight seen edge-on from the side) has half or more of its neighbourhood
// on the background or on a nearer panel and is hidden. (Until issue 11 one
// passing centre of four, empty ones included, was enough.)
//
// Glass: the windshield keypoints are tested against a render without the
// windshield faces, the rear-window keypoints against one without the rear
// window (template groups "windshield" / "rear_window"; TemplateEntry): a
// window's corners are seen through that window, while the other window and
// all body panels stay opaque (so, from the front, the rear-window keypoints
// are hidden behind the windshield and the roof).
//
// Example:
//   auto templates = keylift::cad::LoadTemplates(keylift::cad::DefaultTemplatesPath());
//   auto objects = keylift::kitti::ReadLabelFile(dataset.LabelPath(id));
//   auto labels = keylift::labelling::ComputeKeypointLabels(
//       objects, calib.camera2().WithImageSize(1242, 375), templates);
//   keylift::kitti::WriteKeypointFile(dataset.KeypointsPath(id), labels);
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "cad_models/rasteriser.h"
#include "cad_models/template_library.h"
#include "kitti/keypoint_label.h"
#include "kitti/label.h"
#include "solver/cad_template.h"

namespace keylift::labelling {

struct KeypointLabelOptions {
  bool with_van = false;            // label Van boxes too (they always occlude)
  double depth_tolerance_m = 0.10;  // see the visibility rule above
  double depth_tolerance_rel = 0.01;
  double min_support = 0.5;         // in (0, 1]; see the visibility rule above
  cad::RasteriserOptions rasteriser;  // threads of one frame's render, near plane
  // Called with (step, 4) after each of the three renders and the depth
  // tests, for progress on frames with thousands of objects; may be empty.
  std::function<void(int, int)> progress;
  // Throws std::invalid_argument for negative or non-finite tolerances or a
  // min_support outside (0, 1].
  void Check() const;
};

// The bilinear weights of the (up to 4) pixel centres around uv_in_image,
// clamped to the image (a clamped centre adds its weight to the one it
// coincides with). Calls visit(pixel index, weight) for each weight > 0.
template <typename Visit>
void ForEachNeighbourPixel(const cad::RenderBuffers& render,
                           const Eigen::Vector2d& uv_in_image,
                           Visit visit) {
  const double fx = std::floor(uv_in_image.x()), fy = std::floor(uv_in_image.y());
  const double tx = uv_in_image.x() - fx, ty = uv_in_image.y() - fy;
  const int x0 = static_cast<int>(fx), y0 = static_cast<int>(fy);
  const double wx[2] = {1.0 - tx, tx}, wy[2] = {1.0 - ty, ty};
  for (int j = 0; j < 2; ++j) {
    for (int i = 0; i < 2; ++i) {
      const double weight = wx[i] * wy[j];
      if (!(weight > 0.0)) continue;
      const int x = std::clamp(x0 + i, 0, render.width - 1);
      const int y = std::clamp(y0 + j, 0, render.height - 1);
      visit(render.index(x, y), weight);
    }
  }
}

// The bilinear weight (in [0, 1]) of the pixel centres around uv_in_image
// that do not hide a point at camera depth depth_in_cam: a pixel hides it when
// hides(pixel index, threshold) is true, threshold = depth_in_cam -
// (depth_tolerance_m + depth_tolerance_rel * depth_in_cam). The caller has
// checked that uv_in_image lies in the image.
template <typename Hides>
double SupportWeight(const cad::RenderBuffers& render,
                     const Eigen::Vector2d& uv_in_image,
                     double depth_in_cam,
                     const KeypointLabelOptions& options,
                     Hides hides) {
  const double threshold =
      depth_in_cam - (options.depth_tolerance_m + options.depth_tolerance_rel * depth_in_cam);
  double support = 0.0;
  ForEachNeighbourPixel(render, uv_in_image, [&](int index, double weight) {
    if (!hides(index, threshold)) support += weight;
  });
  return support;
}

// The visibility rule above on one render: a pixel hides the point when it
// shows no surface or one nearer than the threshold.
bool PassesDepthTest(const cad::RenderBuffers& render,
                     const Eigen::Vector2d& uv_in_image,
                     double depth_in_cam,
                     const KeypointLabelOptions& options);

// True for the types rendered as occluders (every type with a 3D box:
// Car, Van, Truck, Tram, Pedestrian, Person_sitting, Cyclist, Misc).
bool IsOccluderType(const std::string& type);

// One label per object, in order. Car (and Van with options.with_van) boxes
// are labelled; every object of an occluder type is rendered (see above).
// The image is the camera's (Camera(P, width, height) or WithImageSize; a
// calib file alone does not give one). `buffers`, when not null, receives
// the frame's render (instance id = object index). Throws
// std::invalid_argument for a camera without an image size, an empty
// template library, or a labelled/occluding object with invalid dimensions or
// a non-finite pose (the message names the object index).
std::vector<kitti::KeypointLabel> ComputeKeypointLabels(
    const std::vector<kitti::Object>& objects,
    const Camera& camera,
    const std::vector<cad::TemplateEntry>& templates,
    const KeypointLabelOptions& options = KeypointLabelOptions(),
    cad::RenderBuffers* buffers = nullptr);

}  // namespace keylift::labelling
