#include "kitti/keypoint_label.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "kitti/text_io.h"
#include "solver/geometry.h"
#include "solver/plausibility.h"

namespace keylift::kitti {
namespace {

constexpr int kColumns = 2 + 3 * kNumKeypoints;

bool IsLabelledType(const std::string& type,
                    const KeypointLabelOptions& options) {
  return type == "Car" || (options.with_van && type == "Van");
}

void CheckObject(const Object& o, size_t index) {
  if (!o.box.dims.IsValid() || !o.box.location_in_cam.allFinite() ||
      !std::isfinite(o.box.yaw)) {
    std::ostringstream msg;
    msg << "ComputeKeypointLabels: object " << index << " (" << o.type
        << ") has invalid dimensions or a non-finite pose: dims (h, w, l) = ("
        << o.box.dims.h << ", " << o.box.dims.w << ", " << o.box.dims.l
        << "), location (" << o.box.location_in_cam.transpose() << "), yaw "
        << o.box.yaw;
    throw std::invalid_argument(msg.str());
  }
}

}  // namespace

int KeypointLabel::num_visible() const {
  return static_cast<int>(std::count(visible.begin(), visible.end(), true));
}

void KeypointLabelOptions::Check() const {
  if (!std::isfinite(depth_tolerance_m) || depth_tolerance_m < 0.0 ||
      !std::isfinite(depth_tolerance_rel) || depth_tolerance_rel < 0.0) {
    std::ostringstream msg;
    msg << "KeypointLabelOptions: depth tolerances must be finite and >= 0, "
           "got "
        << depth_tolerance_m << " m + " << depth_tolerance_rel << " * z";
    throw std::invalid_argument(msg.str());
  }
  rasteriser.Check();
}

bool IsOccluderType(const std::string& type) {
  return type == "Car" || type == "Van";
}

std::vector<KeypointLabel> ComputeKeypointLabels(
    const std::vector<Object>& objects,
    const Camera& camera,
    int width,
    int height,
    const std::vector<cad::TemplateEntry>& templates,
    const KeypointLabelOptions& options,
    cad::RenderBuffers* buffers) {
  options.Check();
  if (templates.empty())
    throw std::invalid_argument("ComputeKeypointLabels: no templates");
  const std::string size_problem = limits::ImageSizeProblem(width, height);
  if (!size_problem.empty())
    throw std::invalid_argument("ComputeKeypointLabels: " + size_problem);
  auto report = [&](int step) {
    if (options.progress) options.progress(step, 4);
  };
  std::vector<KeypointLabel> labels(objects.size());
  // Three renders of the same cars: whole meshes (wheels, headlights), and
  // without the windshield / rear-window glass for the keypoints of that
  // window, which are seen through it.
  enum Pass { kAll = 0, kNoWindshield = 1, kNoRearWindow = 2 };
  std::vector<cad::MeshInstance> instances[3];
  bool has_windows = false;
  for (size_t i = 0; i < objects.size(); ++i) {
    const Object& o = objects[i];
    labels[i].type = o.type;
    const bool labelled = IsLabelledType(o.type, options);
    if (!labelled && !IsOccluderType(o.type)) continue;
    CheckObject(o, i);
    const int t = cad::AssignTemplate(o.box.dims, templates);
    if (labelled) labels[i].template_id = t;
    const cad::TemplateEntry& entry = templates[t];
    const cad::TriangleMesh* meshes[3] = {&entry.mesh,
                                          &entry.mesh_without_windshield,
                                          &entry.mesh_without_rear_window};
    for (int pass = 0; pass < 3; ++pass) {
      if (meshes[pass]->vertices.empty())
        meshes[pass] = &entry.mesh;  // not split
      if (meshes[pass]->faces.size() != entry.mesh.faces.size())
        has_windows = true;
      cad::MeshInstance instance;
      instance.mesh = meshes[pass];
      instance.rotation = RotationY(o.box.yaw);
      instance.translation = o.box.location_in_cam;
      instance.scale =
          Eigen::Vector3d(o.box.dims.l, o.box.dims.h, o.box.dims.w);
      instance.instance_id = static_cast<int32_t>(i);
      instances[pass].push_back(instance);
    }
  }
  cad::RenderBuffers local[3];
  cad::RenderBuffers* renders[3] = {buffers != nullptr ? buffers : &local[0],
                                    &local[1], &local[2]};
  cad::Rasterise(instances[kAll], camera, width, height, renders[kAll],
                 options.rasteriser);
  report(1);
  if (has_windows) {
    cad::Rasterise(instances[kNoWindshield], camera, width, height,
                   renders[kNoWindshield], options.rasteriser);
    report(2);
    cad::Rasterise(instances[kNoRearWindow], camera, width, height,
                   renders[kNoRearWindow], options.rasteriser);
    report(3);
  } else {
    renders[kNoWindshield] = renders[kNoRearWindow] = renders[kAll];
  }

  for (size_t i = 0; i < objects.size(); ++i) {
    KeypointLabel& label = labels[i];
    if (!label.labelled()) continue;
    const CadTemplate& cad = templates[label.template_id].cad;
    const Box3d& box = objects[i].box;
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector3d keypoint_in_cam =
          box.PointInCamera(cad.keypoints[k]);
      if (!(camera.ProjectiveDepth(keypoint_in_cam) >
            options.rasteriser.near_plane))
        continue;
      const Eigen::Vector2d uv = camera.Project(keypoint_in_cam);
      label.uv_in_image[k] = uv;
      if (!(uv.x() >= -0.5 && uv.x() < width - 0.5 && uv.y() >= -0.5 &&
            uv.y() < height - 0.5)) {
        continue;
      }
      const cad::RenderBuffers& render =
          *renders[k >= kWindshieldTopL && k <= kWindshieldBottomR
                       ? kNoWindshield
                   : k >= kRearwindowTopL && k <= kRearwindowBottomR
                       ? kNoRearWindow
                       : kAll];
      const bool visible = PassesDepthTest(render, uv, keypoint_in_cam.z(), options,
                                           [](int) { return true; });
      label.visible[k] = visible;
    }
  }
  report(4);
  return labels;
}

std::string FormatKeypointLine(const KeypointLabel& label) {
  std::string line = label.type + " " + std::to_string(label.template_id);
  // " %.2f %.2f %d" of any finite doubles: up to 2 * (1 + 309 + 3) + 3 chars.
  char buffer[700];
  for (int k = 0; k < kNumKeypoints; ++k) {
    const Eigen::Vector2d& uv = label.uv_in_image[k];
    if (label.labelled() && uv.allFinite() &&
        !(uv.x() == -1.0 && uv.y() == -1.0)) {
      std::snprintf(buffer, sizeof(buffer), " %.2f %.2f %d", uv.x(), uv.y(),
                    label.visible[k] ? 1 : 0);
    } else {
      std::snprintf(buffer, sizeof(buffer), " -1 -1 0");
    }
    line += buffer;
  }
  return line;
}

std::string FormatKeypointText(const std::vector<KeypointLabel>& labels) {
  std::string text;
  for (const KeypointLabel& label : labels)
    text += FormatKeypointLine(label) + "\n";
  return text;
}

void WriteKeypointFile(const std::string& path,
                       const std::vector<KeypointLabel>& labels) {
  internal::WriteFileAtomically(path, FormatKeypointText(labels));
}

std::vector<KeypointLabel> ParseKeypointText(std::string_view text,
                                             const std::string& path) {
  text = internal::StripUtf8Bom(text);
  std::vector<KeypointLabel> labels;
  std::vector<std::string_view> tokens;
  int line_number = 0;
  size_t start = 0;
  while (start <= text.size()) {
    const size_t end = std::min(text.find('\n', start), text.size());
    const std::string_view line = text.substr(start, end - start);
    start = end + 1;
    ++line_number;
    internal::SplitBlanks(line, &tokens);
    if (tokens.empty()) {
      if (end >= text.size()) break;
      continue;
    }
    if (tokens.size() != kColumns) {
      internal::ThrowAt(path, line_number,
                        "expected " + std::to_string(kColumns) +
                            " columns, got " + std::to_string(tokens.size()));
    }
    KeypointLabel label;
    label.type = std::string(tokens[0]);
    label.template_id =
        internal::ParseInteger(tokens[1], path, line_number, "template_id");
    if (label.template_id < -1) {
      internal::ThrowAt(
          path, line_number,
          "template_id must be >= -1, got " + std::string(tokens[1]));
    }
    for (int k = 0; k < kNumKeypoints; ++k) {
      const double u =
          internal::ParseFinite(tokens[2 + 3 * k], path, line_number, "u");
      const double v =
          internal::ParseFinite(tokens[3 + 3 * k], path, line_number, "v");
      const int vis =
          internal::ParseInteger(tokens[4 + 3 * k], path, line_number, "vis");
      if (vis != 0 && vis != 1) {
        internal::ThrowAt(path, line_number,
                          std::string("vis of ") + kKeypointNames[k] +
                              " must be 0 or 1, got " +
                              std::string(tokens[4 + 3 * k]));
      }
      if (!label.labelled() && vis == 1) {
        internal::ThrowAt(
            path, line_number,
            "an unlabelled object (template_id -1) has a visible keypoint");
      }
      label.uv_in_image[k] = Eigen::Vector2d(u, v);
      label.visible[k] = vis == 1;
    }
    labels.push_back(std::move(label));
    if (end >= text.size()) break;
  }
  return labels;
}

std::vector<KeypointLabel> ReadKeypointFile(const std::string& path) {
  return ParseKeypointText(internal::ReadWholeFile(path), path);
}

}  // namespace keylift::kitti
