#include "synth/scene_renderer.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <opencv2/imgproc.hpp>

#include "solver/geometry.h"
#include "synth/random.h"

namespace keylift::synth {
namespace {

using Vec3f = Eigen::Vector3f;

// Integer lattice hash -> [0, 1).
inline float Hash(int32_t x, int32_t y, uint32_t seed) {
  uint32_t h = static_cast<uint32_t>(x) * 374761393u + static_cast<uint32_t>(y) * 668265263u +
               seed * 2246822519u;
  h = (h ^ (h >> 13)) * 1274126177u;
  h ^= h >> 16;
  return static_cast<float>(h >> 8) * (1.0f / 16777216.0f);
}

// Smooth value noise in [0, 1) with unit lattice spacing.
inline float ValueNoise(double x, double y, uint32_t seed) {
  const double fx = std::floor(x);
  const double fy = std::floor(y);
  const int32_t ix = static_cast<int32_t>(fx);
  const int32_t iy = static_cast<int32_t>(fy);
  const float tx = static_cast<float>(x - fx);
  const float ty = static_cast<float>(y - fy);
  const float sx = tx * tx * (3.0f - 2.0f * tx);
  const float sy = ty * ty * (3.0f - 2.0f * ty);
  const float a = Hash(ix, iy, seed);
  const float b = Hash(ix + 1, iy, seed);
  const float c = Hash(ix, iy + 1, seed);
  const float d = Hash(ix + 1, iy + 1, seed);
  return (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy;
}

// Noise octave of wavelength `lambda` metres, faded out once the pixel's
// ground footprint approaches the wavelength (a cheap box filter: the mean of
// value noise is 1/2, so the faded octave tends to 0).
inline float Octave(double u, double v, double lambda, double footprint, uint32_t seed) {
  const double fade = std::clamp(1.0 - footprint / lambda, 0.0, 1.0);
  if (fade <= 0.0) return 0.0f;
  return static_cast<float>(fade) * (ValueNoise(u / lambda, v / lambda, seed) - 0.5f);
}

// Fraction of the interval [d - fp/2, d + fp/2] inside [-half_width, half_width].
inline float Coverage(double d, double half_width, double footprint) {
  const double fp = std::max(footprint, 1e-3);
  const double lo = std::max(d - 0.5 * fp, -half_width);
  const double hi = std::min(d + 0.5 * fp, half_width);
  return static_cast<float>(std::max(0.0, hi - lo) / fp);
}

// Coverage of dashes `on` metres long every `period` metres, along a line.
inline float DashCoverage(double along, double on, double period, double footprint) {
  if (footprint >= period) return static_cast<float>(on / period);
  const double phase = along - period * std::floor(along / period);  // [0, period)
  const double d = phase - 0.5 * on;
  return std::max(Coverage(d, 0.5 * on, footprint), Coverage(d - period, 0.5 * on, footprint));
}

inline Vec3f Mix(const Vec3f& a, const Vec3f& b, float t) { return a + (b - a) * t; }

// Road coordinates with the heading's sine and cosine computed once a frame.
struct RoadFrame {
  explicit RoadFrame(const Road& road)
      : sin_heading(std::sin(road.heading)),
        cos_heading(std::cos(road.heading)),
        num_lanes(static_cast<int>(
            std::lround((road.right_edge - road.left_edge) / road.lane_width))) {}
  double sin_heading;
  double cos_heading;
  int num_lanes;
};

Vec3f GroundAlbedo(const Scene& scene, const RoadFrame& frame, double x, double z, double fp_lat,
                   double fp_along) {
  const Road& road = scene.road;
  const double along = x * frame.sin_heading + z * frame.cos_heading;
  const double lat = x * frame.cos_heading - z * frame.sin_heading;
  const uint32_t seed = static_cast<uint32_t>(scene.seed);
  if (lat >= road.left_edge && lat <= road.right_edge) {
    float n = 1.0f + 0.35f * Octave(along, lat, 2.0, fp_along, seed) +
              0.25f * Octave(along, lat, 0.35, fp_along, seed + 1) +
              0.2f * Octave(along, lat, 0.08, fp_along, seed + 2);
    // Darker wheel tracks in the middle of each lane.
    const double lane_pos = (lat - road.left_edge) / road.lane_width;
    const double in_lane = lane_pos - std::floor(lane_pos);
    const float track = Coverage(in_lane - 0.25, 0.06, fp_lat / road.lane_width) +
                        Coverage(in_lane - 0.75, 0.06, fp_lat / road.lane_width);
    n *= 1.0f - 0.12f * track;
    Vec3f c = scene.asphalt * n;
    float paint = 0.0f;
    // Solid edge lines.
    paint = std::max(paint, Coverage(lat - (road.left_edge + 0.3), 0.075, fp_lat));
    paint = std::max(paint, Coverage(lat - (road.right_edge - 0.3), 0.075, fp_lat));
    // Lane lines between the lanes.
    for (int k = 1; k < frame.num_lanes; ++k) {
      const float across = Coverage(lat - (road.left_edge + k * road.lane_width), 0.06, fp_lat);
      if (across <= 0.0f) continue;
      const float dash = road.dashed_centre ? DashCoverage(along, 3.0, 9.0, fp_along) : 1.0f;
      paint = std::max(paint, across * dash);
    }
    return Mix(c, Vec3f(0.82f, 0.82f, 0.78f), 0.85f * paint);
  }
  const double beyond = lat < road.left_edge ? road.left_edge - lat : lat - road.right_edge;
  if (beyond <= road.sidewalk_width) {
    // Paving slabs: grooves every 0.6 m.
    const double u = along / 0.6;
    const double v = beyond / 0.6;
    const float groove =
        std::max(Coverage((u - std::round(u)) * 0.6, 0.015, fp_along),
                 Coverage((v - std::round(v)) * 0.6, 0.015, fp_lat));
    const float n = 1.0f + 0.2f * Octave(along, lat, 1.5, fp_along, seed + 3) +
                    0.15f * Octave(along, lat, 0.1, fp_along, seed + 4);
    return Vec3f(0.5f, 0.49f, 0.47f) * n * (1.0f - 0.3f * groove);
  }
  const float n1 = Octave(along, lat, 4.0, fp_along, seed + 5);
  const float n2 = Octave(along, lat, 0.7, fp_along, seed + 6);
  const float n3 = Octave(along, lat, 0.12, fp_along, seed + 7);
  Vec3f c = scene.verge * (1.0f + 0.6f * n1 + 0.4f * n2 + 0.35f * n3);
  // Patches of bare earth.
  const float earth = std::clamp(4.0f * n1, 0.0f, 1.0f);
  return Mix(c, Vec3f(0.38f, 0.32f, 0.24f), 0.5f * earth);
}

Vec3f SkyColour(const Lighting& light, double elevation) {
  const float e = static_cast<float>(std::clamp(elevation / 0.45, 0.0, 1.0));
  return Mix(light.sky_horizon, light.sky_zenith, e * (2.0f - e));
}

// Reflection highlight of the sun on a face seen from `view` (unit, towards
// the camera).
float Specular(const Eigen::Vector3d& n, const Eigen::Vector3d& sun, const Eigen::Vector3d& view,
               double power) {
  const Eigen::Vector3d r = 2.0 * n.dot(sun) * n - sun;
  return static_cast<float>(std::pow(std::max(0.0, r.dot(view)), power));
}

}  // namespace

CarMaterialMap CarMaterialMap::FromTemplate(const CadTemplate& cad) {
  CarMaterialMap map;
  for (int w = 0; w < 4; ++w) map.wheel[w] = cad.keypoints[kWheelFl + w];
  map.headlight[0] = cad.keypoints[kHeadlightL];
  map.headlight[1] = cad.keypoints[kHeadlightR];
  map.glass_bottom_y =
      0.25 * (cad.keypoints[kWindshieldBottomL].y() + cad.keypoints[kWindshieldBottomR].y() +
              cad.keypoints[kRearwindowBottomL].y() + cad.keypoints[kRearwindowBottomR].y());
  map.glass_top_y =
      0.25 * (cad.keypoints[kWindshieldTopL].y() + cad.keypoints[kWindshieldTopR].y() +
              cad.keypoints[kRearwindowTopL].y() + cad.keypoints[kRearwindowTopR].y());
  return map;
}

Material CarMaterialMap::At(const Eigen::Vector3d& point_in_obj,
                            const Eigen::Vector3d& normal_in_obj,
                            const Dimensions& dims) const {
  return At(point_in_obj, normal_in_obj, dims, /*details=*/false, nullptr);
}

Eigen::Vector3d CarMaterialMap::PlateCentre(const Dimensions& dims, bool front) const {
  const double lamp_y = headlight[0].y() * dims.h;  // < 0: above the ground
  return Eigen::Vector3d((front ? 0.5 : -0.5) * dims.l,
                         std::min(lamp_y + kPlateBelowHeadlight, -0.25), 0.0);
}

Material CarMaterialMap::At(const Eigen::Vector3d& point_in_obj,
                            const Eigen::Vector3d& normal_in_obj,
                            const Dimensions& dims,
                            bool details,
                            float* pattern) const {
  const Eigen::Vector3d dims_hwl = dims.AsHwl();
  for (const Eigen::Vector3d& k : wheel) {
    const Eigen::Vector3d w = ScaledPointInObject<double>(dims_hwl, k);
    const double radius = std::abs(w.y());
    const double dx = point_in_obj.x() - w.x();
    const double dy = point_in_obj.y() - w.y();
    const double r2 = dx * dx + dy * dy;
    if (r2 < 0.9 * 0.9 * radius * radius && point_in_obj.z() * w.z() > 0.0 &&
        std::abs(point_in_obj.z()) > std::abs(w.z()) - 0.3) {
      if (details && r2 < kRimRadius * kRimRadius * radius * radius &&
          std::abs(normal_in_obj.z()) > 0.5) {
        if (pattern != nullptr) {
          const double rr = std::sqrt(r2) / radius;
          float relief = 0.9f;  // hub
          if (rr > 0.52) {
            relief = 1.0f;  // the rim's lip
          } else if (rr > 0.2) {  // five spokes, the brake behind them dark
            relief = std::cos(5.0 * std::atan2(dy, dx)) > -0.2 ? 1.0f : 0.15f;
          } else if (rr < 0.08) {
            relief = 0.6f;  // centre cap
          }
          *pattern = relief;
        }
        return Material::kRim;
      }
      return Material::kTyre;
    }
  }
  if (std::abs(normal_in_obj.x()) > 0.4) {  // front or rear face
    if (details) {
      const Eigen::Vector3d c = PlateCentre(dims, point_in_obj.x() > 0.0);
      const double dy = std::abs(point_in_obj.y() - c.y());
      const double dz = std::abs(point_in_obj.z() - c.z());
      if (dy < 0.5 * kPlateHeight && dz < 0.5 * kPlateWidth) {
        if (pattern != nullptr) {
          *pattern = dy < 0.5 * kPlateHeight - kPlateBorder &&
                             dz < 0.5 * kPlateWidth - kPlateBorder
                         ? 1.0f
                         : 0.0f;
        }
        return Material::kPlate;
      }
    }
    for (const Eigen::Vector3d& k : headlight) {
      for (double sign : {1.0, -1.0}) {  // head lights and the mirrored tail lights
        const Eigen::Vector3d l =
            ScaledPointInObject<double>(dims_hwl, Eigen::Vector3d(sign * k.x(), k.y(), k.z()));
        const double dy = point_in_obj.y() - l.y();
        const double dz = point_in_obj.z() - l.z();
        if (point_in_obj.x() * l.x() > 0.0 && std::abs(dy) < 0.07 && std::abs(dz) < 0.2) {
          return Material::kLight;
        }
      }
    }
  }
  const double y = point_in_obj.y() / dims.h;  // normalised, -1 at the roof
  if (y < glass_bottom_y && y > glass_top_y - 0.04 && std::abs(normal_in_obj.y()) < 0.8) {
    if (pattern != nullptr) {
      *pattern = static_cast<float>(
          std::clamp((y - (glass_top_y - 0.04)) / (glass_bottom_y - glass_top_y + 0.04), 0.0, 1.0));
    }
    return Material::kGlass;
  }
  return Material::kBody;
}

namespace {

// Projects the shadow of a box (object frame, bottom centre origin) onto the
// ground along the sun and fills it into `mask` (anti-aliased). Skips boxes
// whose shadow reaches behind the camera.
void FillShadow(const GroundPlane& ground, const Eigen::Vector3d& sun, const Camera& camera,
                const Eigen::Matrix3d& rotation, const Eigen::Vector3d& origin,
                const Eigen::Vector3d& size_lhw, cv::Mat* mask) {
  const Eigen::Vector3d& up = ground.up;
  const double sun_up = up.dot(sun);
  if (sun_up < 0.05) return;
  std::vector<cv::Point2f> bev;
  for (const Eigen::Vector3d& k : kNormalisedBoxCorners) {
    const Eigen::Vector3d p = rotation * Eigen::Vector3d(k.x() * size_lhw.x(),
                                                         k.y() * size_lhw.y(),
                                                         k.z() * size_lhw.z()) +
                              origin;
    const double lift = std::max(0.0, up.dot(p) + ground.height);
    const Eigen::Vector3d q = p - sun * (lift / sun_up);
    bev.emplace_back(static_cast<float>(q.x()), static_cast<float>(q.z()));
  }
  std::vector<cv::Point2f> hull;
  cv::convexHull(bev, hull);
  std::vector<cv::Point> polygon;
  constexpr int kShift = 4;
  for (const cv::Point2f& h : hull) {
    const Eigen::Vector3d g(h.x, ground.YAt(h.x, h.y), h.y);
    if (camera.ProjectiveDepth(g) < 0.5) return;
    const Eigen::Vector2d uv = camera.Project(g);
    if (!std::isfinite(uv.x()) || !std::isfinite(uv.y()) || std::abs(uv.x()) > 1e5 ||
        std::abs(uv.y()) > 1e5) {
      return;
    }
    polygon.emplace_back(static_cast<int>(std::lround(uv.x() * (1 << kShift))),
                         static_cast<int>(std::lround(uv.y() * (1 << kShift))));
  }
  if (polygon.size() >= 3) {
    cv::fillConvexPoly(*mask, polygon, cv::Scalar(255), cv::LINE_AA, kShift);
  }
}

// Adds zero-mean noise of standard deviation sigma (8-bit levels) to every
// channel: the sum of four random bytes (Irwin-Hall, close to Gaussian, sd of
// the sum 147.8), each row from its own stream, independent of threads.
void AddSensorNoise(double sigma, uint64_t seed, cv::Mat* image) {
  constexpr float kMean = 4 * 127.5f;
  const float scale = static_cast<float>(sigma / std::sqrt(4.0 * (256.0 * 256.0 - 1.0) / 12.0));
  const uint64_t frame_key = SplitMix64(seed ^ 0x6E6F697365ULL);
  auto byte_sum = [](uint32_t v) {
    return static_cast<float>((v & 0xFF) + ((v >> 8) & 0xFF) + ((v >> 16) & 0xFF) + (v >> 24));
  };
  for (int y = 0; y < image->rows; ++y) {
    uint8_t* row = image->ptr<uint8_t>(y);
    const int n = image->cols * image->channels();
    Rng rng(frame_key + static_cast<uint64_t>(y));
    for (int i = 0; i < n; i += 2) {
      const uint64_t bits = rng.Next();
      row[i] = cv::saturate_cast<uint8_t>(
          row[i] + (byte_sum(static_cast<uint32_t>(bits)) - kMean) * scale);
      if (i + 1 < n) {
        row[i + 1] = cv::saturate_cast<uint8_t>(
            row[i + 1] + (byte_sum(static_cast<uint32_t>(bits >> 32)) - kMean) * scale);
      }
    }
  }
}

}  // namespace

cad::TriangleMesh UnitBoxMesh() {
  cad::TriangleMesh mesh;
  for (int i = 0; i < 8; ++i) {
    mesh.vertices.emplace_back((i & 1) ? 0.5f : -0.5f, (i & 2) ? -1.0f : 0.0f,
                               (i & 4) ? 0.5f : -0.5f);
  }
  // Quads by the axis they face; each split in two, wound so that the right-
  // hand normal points outwards.
  const int quads[6][4] = {{0, 2, 6, 4}, {1, 3, 7, 5}, {0, 1, 5, 4},
                           {2, 3, 7, 6}, {0, 1, 3, 2}, {4, 5, 7, 6}};
  const Eigen::Vector3f centre(0.0f, -0.5f, 0.0f);
  for (const auto& q : quads) {
    for (const Eigen::Vector3i& tri : {Eigen::Vector3i(q[0], q[1], q[2]),
                                      Eigen::Vector3i(q[0], q[2], q[3])}) {
      const Eigen::Vector3f& a = mesh.vertices[tri[0]];
      const Eigen::Vector3f& b = mesh.vertices[tri[1]];
      const Eigen::Vector3f& c = mesh.vertices[tri[2]];
      const Eigen::Vector3f n = (b - a).cross(c - a);
      if (n.dot((a + b + c) / 3.0f - centre) < 0.0f) {
        mesh.faces.emplace_back(tri[0], tri[2], tri[1]);
      } else {
        mesh.faces.push_back(tri);
      }
    }
  }
  return mesh;
}

SceneRenderer::SceneRenderer(const std::vector<cad::TemplateEntry>& templates,
                             const std::vector<cv::Mat>* backgrounds)
    : templates_(templates), backgrounds_(backgrounds), box_mesh_(UnitBoxMesh()) {
  for (const cad::TemplateEntry& entry : templates_) {
    material_maps_.push_back(CarMaterialMap::FromTemplate(entry.cad));
  }
}

std::vector<cad::MeshInstance> SceneRenderer::Instances(const Scene& scene) const {
  std::vector<cad::MeshInstance> instances;
  instances.reserve(scene.cars.size() + scene.distractors.size());
  for (size_t i = 0; i < scene.cars.size(); ++i) {
    const SceneCar& car = scene.cars[i];
    if (car.template_id < 0 || car.template_id >= static_cast<int>(templates_.size())) {
      throw std::invalid_argument("SceneRenderer: car " + std::to_string(i) + " has template " +
                                  std::to_string(car.template_id) + " of " +
                                  std::to_string(templates_.size()));
    }
    instances.push_back(cad::InstanceInBox(&templates_[car.template_id].mesh, car.box,
                                           static_cast<int32_t>(i)));
  }
  for (size_t j = 0; j < scene.distractors.size(); ++j) {
    const SceneBox& box = scene.distractors[j];
    cad::MeshInstance instance;
    instance.mesh = &box_mesh_;
    instance.rotation = RotationY(box.yaw);
    instance.translation = box.bottom_centre_in_cam;
    instance.scale = box.size;
    instance.instance_id = kFirstDistractorId + static_cast<int32_t>(j);
    instances.push_back(instance);
  }
  return instances;
}

RenderedScene SceneRenderer::Render(const Scene& scene) const {
  RenderedScene out;
  Render(scene, &out);
  return out;
}

void SceneRenderer::Render(const Scene& scene, RenderedScene* out) const {
  const Camera camera(scene.projection);
  if (scene.background_index >= 0 &&
      (backgrounds_ == nullptr ||
       scene.background_index >= static_cast<int>(backgrounds_->size()))) {
    throw std::invalid_argument("SceneRenderer: background index " +
                                std::to_string(scene.background_index) + " but " +
                                std::to_string(backgrounds_ ? backgrounds_->size() : 0) +
                                " photos loaded");
  }
  const std::vector<cad::MeshInstance> instances = Instances(scene);
  cad::RasteriserOptions raster_options;
  raster_options.num_threads = 1;  // frames are parallel, not pixels
  cad::Rasterise(instances, camera, scene.width, scene.height, &out->buffers, raster_options);

  const Lighting& light = scene.lighting;
  const Eigen::Vector3d& sun = light.sun_in_cam;
  const Eigen::Vector3d& up = scene.ground.up;
  const Eigen::Vector3d camera_centre = -camera.translation();

  // Flat shading terms of every face of every instance; car pixels pick
  // their material per pixel (CarMaterialMap) and combine these terms.
  struct FaceShade {
    Vec3f diffuse;                 // albedo * lighting (+ highlight for paint)
    Vec3f glass;                   // the same face as glass
    float lit = 0.0f;              // ambient + sun term
    float highlight = 0.0f;        // sun highlight for lights
    float fresnel = 0.0f;          // glass: share of the environment reflected
    float glass_specular = 0.0f;   // glass: sun highlight
    Eigen::Vector3d normal_in_obj; // visible side, object frame
  };
  std::vector<std::vector<FaceShade>> shades(instances.size());
  for (size_t i = 0; i < instances.size(); ++i) {
    const cad::MeshInstance& inst = instances[i];
    const bool is_car = i < scene.cars.size();
    const Vec3f albedo = is_car ? scene.cars[i].albedo : scene.distractors[i - scene.cars.size()].albedo;
    const size_t num_faces = inst.mesh->faces.size();
    shades[i].resize(num_faces);
    for (size_t f = 0; f < num_faces; ++f) {
      const Eigen::Vector3i& face = inst.mesh->faces[f];
      Eigen::Vector3d v[3];
      for (int k = 0; k < 3; ++k) {
        v[k] = inst.rotation *
                   (inst.scale.asDiagonal() * inst.mesh->vertices[face[k]].cast<double>()) +
               inst.translation;
      }
      Eigen::Vector3d n = (v[1] - v[0]).cross(v[2] - v[0]);
      const Eigen::Vector3d centroid = (v[0] + v[1] + v[2]) / 3.0;
      Eigen::Vector3d view = camera_centre - centroid;
      view.normalize();
      if (n.squaredNorm() == 0.0) n = view;
      n.normalize();
      if (n.dot(view) < 0.0) n = -n;  // the visible side of the face
      FaceShade& shade = shades[i][f];
      shade.normal_in_obj = inst.rotation.transpose() * n;
      const float diffuse = static_cast<float>(std::max(0.0, n.dot(sun)));
      shade.lit = light.ambient * (0.75f + 0.25f * static_cast<float>(-n.y())) +
                  light.sun * diffuse;
      if (is_car) {
        shade.diffuse = albedo * shade.lit +
                        Vec3f::Constant(0.6f * light.sun * Specular(n, sun, view, 24.0)) +
                        0.08f * light.sky_zenith * static_cast<float>(std::max(0.0, -n.y()));
        const float fresnel =
            0.15f + 0.6f * static_cast<float>(std::pow(1.0 - std::abs(n.dot(view)), 3.0));
        shade.fresnel = fresnel;
        shade.glass_specular = 0.8f * light.sun * Specular(n, sun, view, 60.0);
        shade.glass = Vec3f(0.03f, 0.04f, 0.05f) + fresnel * SkyColour(light, 0.3) +
                      Vec3f::Constant(shade.glass_specular);
        shade.highlight = 0.5f * light.sun * Specular(n, sun, view, 40.0);
      } else {
        shade.diffuse = albedo * shade.lit;
      }
    }
  }

  // Cast shadows and contact darkening on the ground, in image space.
  cv::Mat& shadow = out->shadow;
  cv::Mat& contact = out->contact;
  shadow.create(scene.height, scene.width, CV_8U);
  shadow.setTo(cv::Scalar(0));
  contact.create(scene.height, scene.width, CV_8U);
  contact.setTo(cv::Scalar(0));
  for (const SceneCar& car : scene.cars) {
    const Eigen::Matrix3d r = RotationY(car.box.yaw);
    FillShadow(scene.ground, sun, camera, r, car.box.location_in_cam,
               Eigen::Vector3d(0.92 * car.box.dims.l, 0.85 * car.box.dims.h,
                               0.92 * car.box.dims.w),
               &shadow);
    // Contact darkening: the footprint "shadow" of a sun straight overhead.
    FillShadow(scene.ground, up, camera, r, car.box.location_in_cam,
               Eigen::Vector3d(car.box.dims.l + 0.3, car.box.dims.h, car.box.dims.w + 0.3),
               &contact);
  }
  for (const SceneBox& box : scene.distractors) {
    if (box.size.y() < 0.5) continue;
    FillShadow(scene.ground, sun, camera, RotationY(box.yaw), box.bottom_centre_in_cam, box.size,
               &shadow);
  }

  cv::Mat background;
  if (scene.background_index >= 0) {
    const cv::Mat& photo = (*backgrounds_)[scene.background_index];
    const double s = std::max(static_cast<double>(scene.width) / photo.cols,
                              static_cast<double>(scene.height) / photo.rows);
    cv::Mat resized;
    cv::resize(photo, resized, cv::Size(), s, s, cv::INTER_AREA);
    background = resized(cv::Rect((resized.cols - scene.width) / 2,
                                  (resized.rows - scene.height) / 2, scene.width, scene.height))
                     .clone();
  }

  const Eigen::Matrix3d k_inverse = camera.intrinsics().inverse();
  const double fx = camera.fx();
  const float sun_on_ground = static_cast<float>(std::max(0.0, up.dot(sun)));
  const Vec3f haze = light.sky_horizon;
  const RoadFrame road_frame(scene.road);
  const double inverse_fog = 1.0 / light.fog_distance;
  out->image.create(scene.height, scene.width, CV_8UC3);
  const bool realism = scene.realism > 0.0;
  const double haze_scale = 1.0 - 0.6 * scene.realism;
  // Realism: the crown line of the distant trees per column (elevation, rad).
  // A pixel's azimuth atan2(d.x, d.z) depends on its column only.
  std::vector<float> crown(scene.width, 0.0f);
  const bool tree_line = realism && scene.tree_line > 0.0f && background.empty();
  if (tree_line) {
    const uint32_t seed = scene.texture_seed + 3;
    for (int x = 0; x < scene.width; ++x) {
      const Eigen::Vector3d d = k_inverse * Eigen::Vector3d(x, 0.0, 1.0);
      const double a = std::atan2(d.x(), d.z());
      // Groups of trees and hedges (gaps where the slow octave is low),
      // crowns, and ragged leaf edges.
      const float group = ValueNoise(a * 9.0, 0.5, seed);
      const float h = 1.0f + 1.6f * (group - 0.5f) +
                      0.7f * (ValueNoise(a * 45.0, 1.5, seed) - 0.5f) +
                      0.35f * (ValueNoise(a * 260.0, 2.5, seed) - 0.5f);
      crown[x] = scene.tree_line * std::max(0.0f, h);
    }
  }
  const float foliage_light = light.ambient + 0.5f * light.sun;
  for (int y = 0; y < scene.height; ++y) {
    cv::Vec3b* row = out->image.ptr<cv::Vec3b>(y);
    const uint8_t* shadow_row = shadow.ptr<uint8_t>(y);
    const uint8_t* contact_row = contact.ptr<uint8_t>(y);
    for (int x = 0; x < scene.width; ++x) {
      const int index = out->buffers.index(x, y);
      const Eigen::Vector3d d = k_inverse * Eigen::Vector3d(x, y, 1.0);  // z == 1
      const double d_norm = d.norm();
      const int32_t id = out->buffers.instance_id[index];
      Vec3f c;
      double distance;
      bool foliage = false;
      if (id >= 0) {
        const size_t i = id < kFirstDistractorId ? static_cast<size_t>(id)
                                                 : scene.cars.size() + (id - kFirstDistractorId);
        const int32_t f = out->buffers.face_id[index];
        const FaceShade& shade = shades[i][f];
        c = shade.diffuse;
        const double depth = out->buffers.depth[index];
        distance = (depth + camera.translation().z()) * d_norm;
        if (i < scene.cars.size()) {
          const SceneCar& car = scene.cars[i];
          const Eigen::Vector3d p = camera_centre + d * (depth + camera.translation().z());
          const Eigen::Vector3d q = instances[i].rotation.transpose() * (p - car.box.location_in_cam);
          float pattern = 0.0f;
          switch (material_maps_[car.template_id].At(q, shade.normal_in_obj, car.box.dims,
                                                     realism, &pattern)) {
            case Material::kGlass:
              if (realism) {
                // Reflections: sky in the upper glass, the dark street and
                // trees in the lower, and a soft streak whose phase follows
                // the view direction round the car (it slides as the car
                // turns or passes).
                const Eigen::Vector3d view_in_obj =
                    instances[i].rotation.transpose() * (-d / d_norm);
                const double phase = (0.9 * q.x() + 0.7 * q.y() + 0.9 * q.z()) / 1.8 +
                                     3.0 * std::atan2(view_in_obj.z(), view_in_obj.x());
                const float f = static_cast<float>(phase - std::floor(phase));
                float streak = std::max(0.0f, 1.0f - 6.0f * std::abs(f - 0.5f));
                streak *= streak;
                const Vec3f env = Mix(1.15f * SkyColour(light, 0.35),
                                      scene.tree_colour * foliage_light, pattern * pattern);
                // More reflection than the flat glass's: tinted, curved glass
                // mirrors the sky also when seen head-on.
                c = Vec3f(0.03f, 0.04f, 0.05f) + (0.08f + 1.3f * shade.fresnel) * env +
                    (0.5f * streak * (0.3f + shade.fresnel)) * light.sky_horizon +
                    Vec3f::Constant(shade.glass_specular);
              } else {
                c = shade.glass;
              }
              break;
            case Material::kRim:
              c = car.rim_albedo * (shade.lit * pattern) +
                  Vec3f::Constant(1.5f * pattern * shade.highlight) +
                  0.12f * pattern * light.sky_zenith;
              break;
            case Material::kPlate:
              if (pattern > 0.5f) {
                c = (q.x() > 0.0 ? car.front_plate_albedo : car.rear_plate_albedo) * shade.lit +
                    Vec3f::Constant(0.5f * shade.highlight);
              } else {
                c = Vec3f::Constant(0.05f * shade.lit);  // the frame
              }
              break;
            case Material::kTyre:
              c = Vec3f::Constant(0.045f * shade.lit);
              break;
            case Material::kLight:
              c = (q.x() > 0.0 ? Vec3f(0.85f, 0.85f, 0.8f) : Vec3f(0.6f, 0.05f, 0.04f)) *
                      shade.lit +
                  Vec3f::Constant(shade.highlight);
              break;
            default:
              break;
          }
        } else {
          const SceneBox& box = scene.distractors[i - scene.cars.size()];
          if (box.material == Material::kBuilding) {
            const Eigen::Vector3d p = camera_centre + d * (depth + camera.translation().z());
            const Eigen::Matrix3d& r = instances[i].rotation;
            const Eigen::Vector3d q = r.transpose() * (p - box.bottom_centre_in_cam);
            const Eigen::Vector3d& n_local = shade.normal_in_obj;
            if (std::abs(n_local.y()) < 0.5) {
              const double across = std::abs(n_local.x()) > 0.5 ? q.z() : q.x();
              const double level = -q.y();
              const double u = across / 3.0 - std::floor(across / 3.0);
              const double v = level / 3.2 - std::floor(level / 3.2);
              if (level > 1.0 && level < box.size.y() - 0.6 && u > 0.22 && u < 0.78 &&
                  v > 0.3 && v < 0.8) {
                c = Vec3f(0.08f, 0.1f, 0.13f) + 0.3f * SkyColour(light, 0.2);
              }
            }
          }
        }
      } else {
        const double down = -up.dot(d) / d_norm;  // cos of the angle to straight down
        const double s = (-scene.ground.height - up.dot(camera_centre)) / up.dot(d);
        if (up.dot(d) < 0.0 && s > 0.0 && s * d_norm < 3000.0) {
          const Eigen::Vector3d p = camera_centre + s * d;
          distance = s * d_norm;
          const double fp_lat = distance / fx;
          const double fp_along = fp_lat / std::max(down, 0.02);
          const Vec3f albedo = GroundAlbedo(scene, road_frame, p.x(), p.z(), fp_lat, fp_along);
          const float in_shadow = shadow_row[x] / 255.0f;
          const float near_car = contact_row[x] / 255.0f;
          c = albedo * (light.ambient * (1.0f - 0.45f * near_car) +
                        light.sun * sun_on_ground * (1.0f - in_shadow));
        } else {
          distance = 0.0;  // the sky gradient (or a photo) carries its own haze
          if (!background.empty()) {
            const cv::Vec3b& b = background.at<cv::Vec3b>(y, x);
            c = Vec3f(b[2], b[1], b[0]) / 255.0f;
          } else {
            const double elevation = up.dot(d) / d_norm;  // sin(elevation) ~ elevation
            if (tree_line && elevation < crown[x]) {
              // Distant canopy: dark, leafy, hazed like far ground.
              foliage = true;
              distance = 150.0;
              const float leaves = ValueNoise(x / 3.0, y / 3.0, scene.texture_seed + 6);
              c = scene.tree_colour * (foliage_light * (0.6f + 0.8f * leaves));
            } else {
              c = SkyColour(light, elevation);
              if (realism) {  // brighter and paler: a hazy, burnt-out sky
                c = scene.sky_gain * Mix(c, Vec3f::Constant(c.mean()), 0.3f * scene.realism);
              }
            }
          }
        }
      }
      if (realism) {
        // Image-space texture: two octaves of value noise and grain, in
        // [-1, 1] before the amplitude; none on the sky.
        const float n =
            scene.texture *
            (1.0f * (ValueNoise(x / 2.5, y / 2.5, scene.texture_seed) - 0.5f) +
             0.6f * (ValueNoise(x / 8.0, y / 8.0, scene.texture_seed + 1) - 0.5f) +
             1.0f * (Hash(x, y, scene.texture_seed + 2) - 0.5f));
        if (foliage) {
          c *= 1.0f + n;
        } else if (id >= kFirstDistractorId) {
          c *= scene.dark_albedo * (1.0f + n);
        } else if (id >= 0) {
          c *= 1.0f + 0.3f * n;
        } else if (distance > 0.0) {
          c *= scene.ground_gain * (1.0f + 0.6f * n);
        }
      }
      if (distance > 0.0) {  // sky and photos carry their own haze
        // Realism thins the haze (KITTI's horizon band is dark foliage and
        // facades, not a bright mist).
        c = Mix(haze, c, std::exp(static_cast<float>(-distance * inverse_fog * haze_scale)));
      }
      if (realism) {  // exposure (clipped by saturate_cast) and a contrast curve
        if (distance > 0.0) c *= scene.exposure;  // the sky is metered, not pushed
        c += scene.contrast * (c - Vec3f::Constant(0.5f));
      }
      row[x] = cv::Vec3b(cv::saturate_cast<uint8_t>(255.0f * c.z()),
                         cv::saturate_cast<uint8_t>(255.0f * c.y()),
                         cv::saturate_cast<uint8_t>(255.0f * c.x()));
    }
  }

  if (scene.blur_sigma > 0.0) {
    cv::GaussianBlur(out->image, out->image, cv::Size(0, 0), scene.blur_sigma);
  }
  if (scene.noise_sigma > 0.0) AddSensorNoise(scene.noise_sigma, scene.seed, &out->image);
}

}  // namespace keylift::synth
