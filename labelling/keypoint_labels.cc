#include "labelling/keypoint_labels.h"

#include <sstream>
#include <stdexcept>

#include "cad_models/occluder_meshes.h"

namespace keylift::labelling {
namespace {

bool IsLabelledType(const std::string& type, const KeypointLabelOptions& options) {
  return type == "Car" || (options.with_van && type == "Van");
}

void CheckObject(const kitti::Object& o, size_t index) {
  if (!o.box.dims.IsValid() || !o.box.location_in_cam.allFinite() || !std::isfinite(o.box.yaw)) {
    std::ostringstream msg;
    msg << "ComputeKeypointLabels: object " << index << " (" << o.type
        << ") has invalid dimensions or a non-finite pose: dims (h, w, l) = (" << o.box.dims.h
        << ", " << o.box.dims.w << ", " << o.box.dims.l << "), location ("
        << o.box.location_in_cam.transpose() << "), yaw " << o.box.yaw;
    throw std::invalid_argument(msg.str());
  }
}

bool InsideBox2d(const Eigen::Vector4d& box, const Eigen::Vector2d& uv) {
  return uv.x() >= box[0] && uv.x() <= box[2] && uv.y() >= box[1] && uv.y() <= box[3];
}

}  // namespace

void KeypointLabelOptions::Check() const {
  if (!std::isfinite(depth_tolerance_m) || depth_tolerance_m < 0.0 ||
      !std::isfinite(depth_tolerance_rel) || depth_tolerance_rel < 0.0) {
    std::ostringstream msg;
    msg << "KeypointLabelOptions: depth tolerances must be finite and >= 0, got "
        << depth_tolerance_m << " m + " << depth_tolerance_rel << " * z";
    throw std::invalid_argument(msg.str());
  }
  if (!(min_support > 0.0 && min_support <= 1.0)) {
    std::ostringstream msg;
    msg << "KeypointLabelOptions: min_support must be in (0, 1], got " << min_support;
    throw std::invalid_argument(msg.str());
  }
  rasteriser.Check();
}

bool PassesDepthTest(const cad::RenderBuffers& render,
                     const Eigen::Vector2d& uv_in_image,
                     double depth_in_cam,
                     const KeypointLabelOptions& options) {
  const double support =
      SupportWeight(render, uv_in_image, depth_in_cam, options, [&](int index, double threshold) {
        const float depth = render.depth[index];
        return depth == cad::RenderBuffers::kEmptyDepth || depth < threshold;
      });
  return support >= options.min_support - 1e-12;
}

bool IsOccluderType(const std::string& type) {
  return type == "Car" || type == "Van" || cad::OccluderMeshForType(type) != nullptr;
}

std::vector<kitti::KeypointLabel> ComputeKeypointLabels(
    const std::vector<kitti::Object>& objects,
    const Camera& camera,
    const std::vector<cad::TemplateEntry>& templates,
    const KeypointLabelOptions& options,
    cad::RenderBuffers* buffers) {
  options.Check();
  if (templates.empty()) throw std::invalid_argument("ComputeKeypointLabels: no templates");
  if (!camera.has_image_size()) {
    throw std::invalid_argument(
        "ComputeKeypointLabels: the camera has no image size (give it one with "
        "Camera::WithImageSize)");
  }
  // Camera's constructor checked the size against limits::ImageSizeProblem.
  const int width = camera.image_width(), height = camera.image_height();
  auto report = [&](int step) {
    if (options.progress) options.progress(step, 4);
  };
  std::vector<kitti::KeypointLabel> labels(objects.size());
  // Three renders of the same objects: whole meshes (wheels, headlights), and
  // cars without the windshield / rear-window glass for the keypoints of that
  // window, which are seen through it.
  enum Pass { kAll = 0, kNoWindshield = 1, kNoRearWindow = 2 };
  std::vector<cad::MeshInstance> instances[3];
  bool has_windows = false;
  for (size_t i = 0; i < objects.size(); ++i) {
    const kitti::Object& o = objects[i];
    labels[i].type = o.type;
    const bool labelled = IsLabelledType(o.type, options);
    if (!labelled && !IsOccluderType(o.type)) continue;
    CheckObject(o, i);
    const cad::TriangleMesh* meshes[3];
    if (o.type == "Car" || o.type == "Van") {
      const int t = cad::AssignTemplate(o.box.dims, templates);
      if (labelled) labels[i].template_id = t;
      const cad::TemplateEntry& entry = templates[t];
      meshes[kAll] = &entry.mesh;
      meshes[kNoWindshield] = &entry.mesh_without_windshield;
      meshes[kNoRearWindow] = &entry.mesh_without_rear_window;
    } else {
      meshes[kAll] = meshes[kNoWindshield] = meshes[kNoRearWindow] =
          cad::OccluderMeshForType(o.type);
    }
    for (int pass = 0; pass < 3; ++pass) {
      if (meshes[pass]->vertices.empty()) meshes[pass] = meshes[kAll];  // not split
      if (meshes[pass]->faces.size() != meshes[kAll]->faces.size()) has_windows = true;
      instances[pass].push_back(cad::InstanceInBox(meshes[pass], o.box, static_cast<int32_t>(i)));
    }
  }
  cad::RenderBuffers local[3];
  cad::RenderBuffers* renders[3] = {buffers != nullptr ? buffers : &local[0], &local[1],
                                    &local[2]};
  cad::Rasterise(instances[kAll], camera, width, height, renders[kAll], options.rasteriser);
  report(1);
  if (has_windows) {
    cad::Rasterise(instances[kNoWindshield], camera, width, height, renders[kNoWindshield],
                   options.rasteriser);
    report(2);
    cad::Rasterise(instances[kNoRearWindow], camera, width, height, renders[kNoRearWindow],
                   options.rasteriser);
    report(3);
  } else {
    renders[kNoWindshield] = renders[kNoRearWindow] = renders[kAll];
  }

  std::vector<Eigen::Vector4d> dont_care;
  for (const kitti::Object& o : objects) {
    if (o.type == "DontCare" && o.box2d.allFinite()) dont_care.push_back(o.box2d);
  }
  for (size_t i = 0; i < objects.size(); ++i) {
    kitti::KeypointLabel& label = labels[i];
    if (!label.labelled()) continue;
    const CadTemplate& cad = templates[label.template_id].cad;
    const Box3d& box = objects[i].box;
    for (int k = 0; k < kNumKeypoints; ++k) {
      const Eigen::Vector3d keypoint_in_cam = box.PointInCamera(cad.keypoints[k]);
      if (!(camera.ProjectiveDepth(keypoint_in_cam) > options.rasteriser.near_plane)) continue;
      const Eigen::Vector2d uv = camera.Project(keypoint_in_cam);
      label.uv_in_image[k] = uv;
      if (!(uv.x() >= -0.5 && uv.x() < width - 0.5 && uv.y() >= -0.5 && uv.y() < height - 0.5)) {
        continue;
      }
      for (const Eigen::Vector4d& region : dont_care)
        label.in_dont_care[k] = label.in_dont_care[k] || InsideBox2d(region, uv);
      const cad::RenderBuffers& render =
          *renders[k >= kWindshieldTopL && k <= kWindshieldBottomR   ? kNoWindshield
                   : k >= kRearwindowTopL && k <= kRearwindowBottomR ? kNoRearWindow
                                                                     : kAll];
      label.visible[k] = PassesDepthTest(render, uv, keypoint_in_cam.z(), options);
    }
  }
  report(4);
  return labels;
}

}  // namespace keylift::labelling
