// Keypoint labels (DESIGN §6): the in-memory label of one object and the
// keypoints_2 file format. The labels themselves are computed from 3D ground
// truth by labelling/keypoint_labels.h (it renders the CAD meshes; kitti/
// renders nothing and does not depend on cad_models/).
//
// keypoints_2 files (DESIGN §6), one line per label_2 line, same order:
//   <type> <template_id> u_0 v_0 vis_0 ... u_13 v_13 vis_13
// u, v in pixels (%.2f), vis in {0, 1}; objects that are not labelled (not a
// Car, or a Van without with_van) have template_id -1 and "-1 -1 0" for
// every keypoint. A labelled keypoint behind the camera is also "-1 -1 0".
//
// Example:
//   auto labels = keylift::kitti::ReadKeypointFile(dataset.KeypointsPath(id));
//   if (labels[i].labelled() && labels[i].visible[kHeadlightL]) { ... }
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "kitti/label.h"
#include "solver/cad_template.h"

namespace keylift::kitti {

struct KeypointLabel {
  std::string type;      // the label_2 type
  int template_id = -1;  // index into the template library, -1 = not labelled
  std::array<Eigen::Vector2d, kNumKeypoints>
      uv_in_image;  // (-1, -1) when absent
  std::array<bool, kNumKeypoints> visible{};
  // In a DontCare region (labelling/keypoint_labels.h): visibility there is
  // unknown. In memory only; keypoints_2 files do not carry it.
  std::array<bool, kNumKeypoints> in_dont_care{};

  KeypointLabel() { uv_in_image.fill(Eigen::Vector2d(-1.0, -1.0)); }
  bool labelled() const { return template_id >= 0; }
  int num_visible() const;
};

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
