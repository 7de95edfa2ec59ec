#include "synth/scene_labels.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>

#include "solver/geometry.h"

namespace keylift::synth {
namespace {

struct PixelStats {
  int count = 0;
  int min_x = std::numeric_limits<int>::max();
  int min_y = std::numeric_limits<int>::max();
  int max_x = -1;
  int max_y = -1;
};

// Pixels of one instance rendered alone, inside the image. Renders only the
// image window under the car's projected 3D box (the mesh lies inside the
// box), through a camera whose principal point is shifted by the window's
// integer origin so that pixel centres coincide with the full frame's.
int UnoccludedPixels(const cad::MeshInstance& instance, const Camera& camera, int width,
                     int height, const Eigen::Vector4d& box_rect) {
  // Clamped as doubles: a corner just in front of the camera projects far
  // outside the int range.
  auto pixel = [](double v, int max) {
    return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(max)));
  };
  const int x0 = pixel(std::floor(box_rect[0]) - 1, width - 1);
  const int y0 = pixel(std::floor(box_rect[1]) - 1, height - 1);
  const int x1 = pixel(std::ceil(box_rect[2]) + 1, width - 1);
  const int y1 = pixel(std::ceil(box_rect[3]) + 1, height - 1);
  if (x1 < x0 || y1 < y0) return 0;
  Eigen::Matrix3d shift = Eigen::Matrix3d::Identity();
  shift(0, 2) = -x0;
  shift(1, 2) = -y0;
  const Camera window_camera(shift * camera.projection());
  cad::RenderBuffers buffers;
  cad::RasteriserOptions options;
  options.num_threads = 1;
  cad::Rasterise({instance}, window_camera, x1 - x0 + 1, y1 - y0 + 1, &buffers, options);
  int count = 0;
  for (int32_t id : buffers.instance_id) count += id == instance.instance_id;
  return count;
}

}  // namespace

const char* Box2dConventionName(Box2dConvention convention) {
  return convention == Box2dConvention::kProjected3dBox ? "projected" : "visible";
}

Box2dConvention ParseBox2dConvention(const std::string& name) {
  if (name == "projected") return Box2dConvention::kProjected3dBox;
  if (name == "visible") return Box2dConvention::kVisiblePixels;
  throw std::invalid_argument("2D box convention '" + name +
                              "' is not one of: projected, visible");
}

void LabelOptions::Check() const {
  if (!(partly_visible_fraction > 0.0 && partly_visible_fraction <= fully_visible_fraction &&
        fully_visible_fraction <= 1.0)) {
    throw std::invalid_argument("LabelOptions: need 0 < partly_visible_fraction (" +
                                std::to_string(partly_visible_fraction) +
                                ") <= fully_visible_fraction (" +
                                std::to_string(fully_visible_fraction) + ") <= 1");
  }
  if (!(unknown_min_truncation > 0.0 && unknown_min_truncation <= 1.0)) {
    throw std::invalid_argument("LabelOptions: unknown_min_truncation = " +
                                std::to_string(unknown_min_truncation) + " must be in (0, 1]");
  }
  if (min_visible_pixels < 1) {
    throw std::invalid_argument("LabelOptions: min_visible_pixels = " +
                                std::to_string(min_visible_pixels) + " must be >= 1");
  }
}

std::vector<CarLabel> ComputeCarLabels(const Scene& scene,
                                       const SceneRenderer& renderer,
                                       const cad::RenderBuffers& buffers,
                                       const LabelOptions& options) {
  options.Check();
  if (buffers.width != scene.width || buffers.height != scene.height ||
      buffers.instance_id.size() != static_cast<size_t>(scene.width) * scene.height) {
    throw std::invalid_argument("ComputeCarLabels: buffers are " + std::to_string(buffers.width) +
                                "x" + std::to_string(buffers.height) + ", scene is " +
                                std::to_string(scene.width) + "x" + std::to_string(scene.height));
  }
  const Camera camera(scene.projection);
  const int num_cars = static_cast<int>(scene.cars.size());
  std::vector<PixelStats> stats(num_cars);
  for (int y = 0; y < buffers.height; ++y) {
    for (int x = 0; x < buffers.width; ++x) {
      const int32_t id = buffers.instance_id[buffers.index(x, y)];
      if (id < 0 || id >= num_cars) continue;
      PixelStats& s = stats[id];
      ++s.count;
      s.min_x = std::min(s.min_x, x);
      s.max_x = std::max(s.max_x, x);
      s.min_y = std::min(s.min_y, y);
      s.max_y = std::max(s.max_y, y);
    }
  }
  const std::vector<cad::MeshInstance> instances = renderer.Instances(scene);
  std::vector<CarLabel> labels;
  for (int i = 0; i < num_cars; ++i) {
    const PixelStats& s = stats[i];
    if (s.count == 0) continue;
    const SceneCar& car = scene.cars[i];
    // Rectangle around the projected 3D box (all corners are in front of the
    // camera: SampleScene guarantees it).
    const std::optional<Eigen::Vector4d> projected = ProjectedRectangle(car.box, camera);
    if (!projected) {
      throw std::invalid_argument("ComputeCarLabels: car " + std::to_string(i) +
                                  " has a corner behind the camera");
    }
    const Eigen::Vector4d& rect = *projected;
    const double area = (rect[2] - rect[0]) * (rect[3] - rect[1]);
    const double inside_w =
        std::max(0.0, std::min(rect[2], scene.width - 0.5) - std::max(rect[0], -0.5));
    const double inside_h =
        std::max(0.0, std::min(rect[3], scene.height - 0.5) - std::max(rect[1], -0.5));
    const double truncation = area > 0.0 ? 1.0 - inside_w * inside_h / area : 0.0;

    CarLabel label;
    label.car_index = i;
    label.visible_pixels = s.count;
    label.unoccluded_pixels =
        std::max(s.count, UnoccludedPixels(instances[i], camera, scene.width, scene.height, rect));
    label.visible_fraction = static_cast<double>(s.count) / label.unoccluded_pixels;
    kitti::Object& o = label.object;
    o.type = "Car";
    o.truncation = std::clamp(truncation, 0.0, 1.0);
    if (s.count < options.min_visible_pixels) {
      o.occlusion = 3;
    } else if (label.visible_fraction >= options.fully_visible_fraction) {
      o.occlusion = 0;
    } else if (label.visible_fraction >= options.partly_visible_fraction) {
      o.occlusion = 1;
    } else {
      // KITTI: a largely occluded car that is also truncated is "unknown".
      o.occlusion = o.truncation >= options.unknown_min_truncation ? 3 : 2;
    }
    o.box = car.box;
    o.box.yaw = WrapAngle(car.box.yaw);
    o.alpha = AlphaFromYaw(o.box.yaw, o.box.location_in_cam.x(), o.box.location_in_cam.z());
    if (options.box2d == Box2dConvention::kProjected3dBox) {
      const double max_x = scene.width - 1.0, max_y = scene.height - 1.0;
      o.box2d = Eigen::Vector4d(std::clamp(rect[0], 0.0, max_x), std::clamp(rect[1], 0.0, max_y),
                                std::clamp(rect[2], 0.0, max_x), std::clamp(rect[3], 0.0, max_y));
    } else {
      o.box2d = Eigen::Vector4d(s.min_x, s.min_y, s.max_x, s.max_y);
    }
    labels.push_back(label);
  }
  return labels;
}

std::vector<kitti::KeypointLabel> ComputeCarKeypoints(
    const Scene& scene,
    const std::vector<CarLabel>& cars,
    const std::vector<cad::TemplateEntry>& templates,
    const cad::RenderBuffers& buffers,
    const labelling::KeypointLabelOptions& options) {
  const Camera camera(scene.projection, scene.width, scene.height);
  std::vector<kitti::Object> objects(scene.cars.size());
  for (size_t i = 0; i < scene.cars.size(); ++i) {
    objects[i].type = "Car";
    objects[i].box = scene.cars[i].box;
    if (cad::AssignTemplate(scene.cars[i].box.dims, templates) != scene.cars[i].template_id) {
      throw std::invalid_argument("ComputeCarKeypoints: car " + std::to_string(i) +
                                  " is rendered with template " +
                                  std::to_string(scene.cars[i].template_id) +
                                  " but its dims give template " +
                                  std::to_string(cad::AssignTemplate(scene.cars[i].box.dims,
                                                                     templates)));
    }
  }
  const std::vector<kitti::KeypointLabel> all =
      labelling::ComputeKeypointLabels(objects, camera, templates, options);
  std::vector<kitti::KeypointLabel> labels;
  labels.reserve(cars.size());
  for (const CarLabel& car : cars) {
    kitti::KeypointLabel label = all[car.car_index];
    const CadTemplate& cad = templates[label.template_id].cad;
    for (int k = 0; k < kNumKeypoints; ++k) {
      if (!label.visible[k]) continue;
      // Visible among the cars (their glass rules included); hidden in the
      // scene when distractors nearer than the keypoint minus the same
      // tolerance cover more than 1 - min_support of its bilinear
      // neighbourhood in the frame's z-buffer (labelling/keypoint_labels.h,
      // "Visibility rule"). A pixel showing a car was judged by the car pass.
      const double z = scene.cars[car.car_index].box.PointInCamera(cad.keypoints[k]).z();
      const double support = labelling::SupportWeight(
          buffers, label.uv_in_image[k], z, options, [&](int index, double threshold) {
            return buffers.instance_id[index] >= kFirstDistractorId &&
                   buffers.depth[index] < threshold;
          });
      label.visible[k] = support >= options.min_support - 1e-12;
    }
    labels.push_back(label);
  }
  return labels;
}

}  // namespace keylift::synth
