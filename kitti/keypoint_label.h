// Keypoint labels from 3D ground truth (paper §4 "Dataset"): every car gets the
// CAD template of its (h, w, l) ratios, placed at its ground-truth pose and
// scaled to its dimensions; its 14 keypoints are projected with P2 and are
// visible when inside the image and not hidden by any car of the frame
// (itself included), by a depth test against the z-buffer of all cars of the
// frame rendered together with cad::Rasterise. `keylift label` and the
// synthetic-scene generator (synth/) both call ComputeKeypointLabels, so the
// labels of real and synthetic frames come from the same code.
//
// Visibility rule. A keypoint at camera depth z (camera-0 z) projecting to
// (u, v) is visible when
//   - its projective depth is > the rasteriser's near plane,
//   - (u, v) lies in the image: -0.5 <= u < width - 0.5, -0.5 <= v < height -
//   0.5,
//   - one of the (up to 4) pixel centres around (u, v) (floor/ceil of u and
//     v, clamped to the image) holds depth >= z - tolerance, or no surface,
//     with tolerance = depth_tolerance_m + depth_tolerance_rel * z
//     (defaults 0.10 m + 1 % of z: a keypoint sits on the surface, but the
//     nearby pixel centres sample it up to a pixel away, which on a surface
//     seen at a grazing angle is several cm of depth at 40 m).
//
// Glass: the windshield keypoints are tested against a render without the
// windshield faces, the rear-window keypoints against one without the rear
// window (template groups "windshield" / "rear_window"; TemplateEntry): a
// window's corners are seen through that window, while the other window and
// all body panels stay opaque (so, from the front, the rear-window keypoints
// are hidden behind the windshield and the roof).
//
// keypoints_2 files (DESIGN §6), one line per label_2 line, same order:
//   <type> <template_id> u_0 v_0 vis_0 ... u_13 v_13 vis_13
// u, v in pixels (%.2f), vis in {0, 1}; objects that are not labelled (not a
// Car, or a Van without with_van) have template_id -1 and "-1 -1 0" for
// every keypoint. A labelled keypoint behind the camera is also "-1 -1 0".
//
// Example:
//   auto templates =
//   keylift::cad::LoadTemplates(keylift::cad::DefaultTemplatesPath()); auto
//   objects = keylift::kitti::ReadLabelFile(dataset.LabelPath(id)); auto labels
//   = keylift::kitti::ComputeKeypointLabels(objects, calib.camera2(),
//                                                       1242, 375, templates);
//   keylift::kitti::WriteKeypointFile(dataset.KeypointsPath(id), labels);
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "cad_models/rasteriser.h"
#include "cad_models/template_library.h"
#include "kitti/label.h"
#include "solver/cad_template.h"

namespace keylift::kitti {

struct KeypointLabel {
  std::string type;      // the label_2 type
  int template_id = -1;  // index into the template library, -1 = not labelled
  std::array<Eigen::Vector2d, kNumKeypoints>
      uv_in_image;  // (-1, -1) when absent
  std::array<bool, kNumKeypoints> visible{};

  KeypointLabel() { uv_in_image.fill(Eigen::Vector2d(-1.0, -1.0)); }
  bool labelled() const { return template_id >= 0; }
  int num_visible() const;
};

struct KeypointLabelOptions {
  bool with_van = false;            // label Van boxes too (they always occlude)
  double depth_tolerance_m = 0.10;  // see the visibility rule above
  double depth_tolerance_rel = 0.01;
  cad::RasteriserOptions
      rasteriser;  // threads of one frame's render, near plane
  // Called with (step, 4) after each of the three renders and the depth
  // tests, for progress on frames with thousands of cars; may be empty.
  std::function<void(int, int)> progress;
  // Throws std::invalid_argument for negative or non-finite tolerances.
  void Check() const;
};

// The depth test of the visibility rule above, on any render: true when one
// of the (up to 4) pixel centres around uv_in_image is not an occluder or
// holds depth >= z - (depth_tolerance_m + depth_tolerance_rel * z).
// is_occluder(pixel index) says which surfaces may hide the keypoint (all of
// them for ComputeKeypointLabels; synth/ passes its distractors). The caller
// has checked that uv_in_image lies in the image.
template <typename IsOccluder>
bool PassesDepthTest(const cad::RenderBuffers& render,
                     const Eigen::Vector2d& uv_in_image,
                     double depth_in_cam,
                     const KeypointLabelOptions& options,
                     IsOccluder is_occluder) {
  const double threshold =
      depth_in_cam - (options.depth_tolerance_m + options.depth_tolerance_rel * depth_in_cam);
  const int x0 = std::clamp(static_cast<int>(std::floor(uv_in_image.x())), 0, render.width - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor(uv_in_image.y())), 0, render.height - 1);
  const int x1 = std::clamp(static_cast<int>(std::ceil(uv_in_image.x())), 0, render.width - 1);
  const int y1 = std::clamp(static_cast<int>(std::ceil(uv_in_image.y())), 0, render.height - 1);
  for (int y : {y0, y1}) {
    for (int x : {x0, x1}) {
      const int index = render.index(x, y);
      if (!is_occluder(index) || render.depth[index] >= threshold) return true;
    }
  }
  return false;
}

// True for the types whose boxes are rendered as occluders: Car and Van.
bool IsOccluderType(const std::string& type);

// One label per object, in order. Car (and Van with options.with_van) boxes
// are labelled; every Car and Van box is rendered as an occluder with its own
// template. `buffers`, when not null, receives the frame's render (instance
// id = object index). Throws std::invalid_argument for an image size <= 0, an
// empty template library, or a labelled/occluding object with invalid
// dimensions or a non-finite pose (the message names the object index), and
// for an image size beyond limits::ImageSizeProblem.
std::vector<KeypointLabel> ComputeKeypointLabels(
    const std::vector<Object>& objects,
    const Camera& camera,
    int width,
    int height,
    const std::vector<cad::TemplateEntry>& templates,
    const KeypointLabelOptions& options = KeypointLabelOptions(),
    cad::RenderBuffers* buffers = nullptr);

// keypoints_2 I/O (format above). Reading is strict: 44 columns, integer
// template id >= -1, finite u v, vis in {0, 1}; errors are
// std::runtime_error("path:line: problem"). Writing is atomic.
std::vector<KeypointLabel> ReadKeypointFile(const std::string& path);
std::vector<KeypointLabel> ParseKeypointText(std::string_view text,
                                             const std::string& path);
void WriteKeypointFile(const std::string& path,
                       const std::vector<KeypointLabel>& labels);
std::string FormatKeypointLine(const KeypointLabel& label);
// The text WriteKeypointFile writes: one FormatKeypointLine per label.
std::string FormatKeypointText(const std::vector<KeypointLabel>& labels);

}  // namespace keylift::kitti
