#include "synth/scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "solver/geometry.h"
#include "synth/random.h"

namespace keylift::synth {
namespace {

constexpr double kDeg = kPi / 180.0;

// An oriented rectangle in bird's-eye view (camera x, z).
struct Footprint {
  Eigen::Vector2d centre;
  Eigen::Vector2d axis_l;  // unit, along the length
  Eigen::Vector2d axis_w;  // unit, across
  double half_l = 0.0;
  double half_w = 0.0;
};

Footprint MakeFootprint(double x, double z, double yaw, double length, double width,
                        double margin) {
  Footprint f;
  f.centre = Eigen::Vector2d(x, z);
  // RotationY(yaw) maps object x to (cos, -sin) and object z to (sin, cos) in (x, z).
  f.axis_l = Eigen::Vector2d(std::cos(yaw), -std::sin(yaw));
  f.axis_w = Eigen::Vector2d(std::sin(yaw), std::cos(yaw));
  f.half_l = 0.5 * length + margin;
  f.half_w = 0.5 * width + margin;
  return f;
}

double ProjectedRadius(const Footprint& f, const Eigen::Vector2d& axis) {
  return f.half_l * std::abs(f.axis_l.dot(axis)) + f.half_w * std::abs(f.axis_w.dot(axis));
}

// Separating-axis test for two oriented rectangles.
bool Overlap(const Footprint& a, const Footprint& b) {
  const Eigen::Vector2d d = b.centre - a.centre;
  for (const Eigen::Vector2d& axis : {a.axis_l, a.axis_w, b.axis_l, b.axis_w}) {
    if (std::abs(d.dot(axis)) > ProjectedRadius(a, axis) + ProjectedRadius(b, axis)) {
      return false;
    }
  }
  return true;
}

bool OverlapsAny(const Footprint& f, const std::vector<Footprint>& others) {
  for (const Footprint& o : others) {
    if (Overlap(f, o)) return true;
  }
  return false;
}

Eigen::Vector3f Jitter(Rng* rng, const Eigen::Vector3f& c, double amount) {
  Eigen::Vector3f out;
  const float scale = static_cast<float>(1.0 + rng->Uniform(-amount, amount));
  for (int k = 0; k < 3; ++k) {
    out[k] = std::clamp(c[k] * scale + static_cast<float>(rng->Uniform(-0.02, 0.02)), 0.0f,
                        1.0f);
  }
  return out;
}

// Car paints, RGB in [0, 1], weighted roughly like European traffic.
Eigen::Vector3f SampleCarPaint(Rng* rng) {
  struct Paint {
    float r, g, b;
    double weight;
  };
  static const std::array<Paint, 12> kPaints = {{
      {0.88f, 0.88f, 0.86f, 0.20},  // white
      {0.62f, 0.63f, 0.65f, 0.18},  // silver
      {0.36f, 0.37f, 0.39f, 0.16},  // grey
      {0.06f, 0.06f, 0.07f, 0.16},  // black
      {0.10f, 0.16f, 0.40f, 0.08},  // dark blue
      {0.20f, 0.35f, 0.70f, 0.04},  // blue
      {0.70f, 0.08f, 0.07f, 0.07},  // red
      {0.40f, 0.05f, 0.06f, 0.03},  // dark red
      {0.12f, 0.30f, 0.16f, 0.03},  // green
      {0.62f, 0.55f, 0.42f, 0.02},  // beige
      {0.90f, 0.70f, 0.10f, 0.02},  // yellow
      {0.45f, 0.28f, 0.15f, 0.01},  // brown
  }};
  std::vector<double> weights;
  for (const Paint& p : kPaints) weights.push_back(p.weight);
  const Paint& p = kPaints[rng->Categorical(weights)];
  return Jitter(rng, Eigen::Vector3f(p.r, p.g, p.b), 0.12);
}

// The bottom-centre point of road coordinates (along, lateral) on the ground.
Eigen::Vector3d RoadPoint(const Road& road, const GroundPlane& ground, double along,
                          double lateral) {
  const double s = std::sin(road.heading);
  const double c = std::cos(road.heading);
  const double x = along * s + lateral * c;
  const double z = along * c - lateral * s;
  return Eigen::Vector3d(x, ground.YAt(x, z), z);
}

class DistractorPlacer {
 public:
  DistractorPlacer(Scene* scene, const std::vector<Footprint>& car_footprints)
      : scene_(scene), cars_(car_footprints) {}

  // Adds a road-aligned box at (along, lateral) unless it would stand on a
  // car or on the camera. Returns whether it was added.
  bool Add(double along, double lateral, const Eigen::Vector3d& size, const Eigen::Vector3f& albedo,
           Material material, double extra_yaw = 0.0) {
    SceneBox box;
    box.bottom_centre_in_cam = RoadPoint(scene_->road, scene_->ground, along, lateral);
    box.yaw = scene_->road.heading - 0.5 * kPi + extra_yaw;
    box.size = size;
    box.albedo = albedo;
    box.material = material;
    const Footprint f = MakeFootprint(box.bottom_centre_in_cam.x(), box.bottom_centre_in_cam.z(),
                                      box.yaw, size.x(), size.z(), 0.2);
    const Footprint camera = MakeFootprint(0.0, -0.5, 0.5 * kPi, 2.0, 6.0, 0.3);
    if (OverlapsAny(f, cars_) || Overlap(f, camera)) return false;
    scene_->distractors.push_back(box);
    return true;
  }

 private:
  Scene* scene_;
  const std::vector<Footprint>& cars_;
};

void SampleLighting(Rng* rng, Scene* scene) {
  Lighting& light = scene->lighting;
  const bool overcast = rng->Bernoulli(0.3);
  const double elevation = rng->Uniform(15.0, 70.0) * kDeg;
  const double azimuth = rng->Uniform(0.0, 2.0 * kPi);
  const Eigen::Vector3d up = scene->ground.up;
  light.sun_in_cam = (std::cos(elevation) * Eigen::Vector3d(std::cos(azimuth), 0.0,
                                                            std::sin(azimuth)) +
                      std::sin(elevation) * up)
                         .normalized();
  if (overcast) {
    light.sun = static_cast<float>(rng->Uniform(0.1, 0.25));
    light.ambient = static_cast<float>(rng->Uniform(0.65, 0.85));
    const float g = static_cast<float>(rng->Uniform(0.62, 0.82));
    light.sky_zenith = Eigen::Vector3f(g * 0.92f, g * 0.94f, g);
    light.sky_horizon = Eigen::Vector3f(g + 0.08f, g + 0.08f, g + 0.09f).cwiseMin(1.0f);
    light.fog_distance = rng->Uniform(150.0, 300.0);
  } else {
    light.sun = static_cast<float>(rng->Uniform(0.5, 0.8));
    light.ambient = static_cast<float>(rng->Uniform(0.3, 0.5));
    light.sky_zenith = Jitter(rng, Eigen::Vector3f(0.28f, 0.48f, 0.85f), 0.15);
    light.sky_horizon = Jitter(rng, Eigen::Vector3f(0.78f, 0.85f, 0.93f), 0.06);
    light.fog_distance = rng->Uniform(250.0, 600.0);
  }
}

void SampleRoad(Rng* rng, Scene* scene) {
  Road& road = scene->road;
  road.heading = rng->Uniform(-6.0, 6.0) * kDeg;
  road.lane_width = rng->Uniform(3.0, 3.8);
  const int num_lanes = rng->UniformInt(2, 4);
  const int camera_lane = rng->UniformInt(0, num_lanes - 1);
  road.left_edge = -(camera_lane + rng->Uniform(0.35, 0.65)) * road.lane_width;
  road.right_edge = road.left_edge + num_lanes * road.lane_width;
  road.sidewalk_width = rng->Uniform(1.5, 4.0);
  road.dashed_centre = rng->Bernoulli(0.8);
  const float a = static_cast<float>(rng->Uniform(0.16, 0.32));
  scene->asphalt = Eigen::Vector3f(a, a, a * 1.04f);
  const bool dry = rng->Bernoulli(0.35);
  scene->verge = dry ? Jitter(rng, Eigen::Vector3f(0.42f, 0.38f, 0.24f), 0.15)
                     : Jitter(rng, Eigen::Vector3f(0.22f, 0.34f, 0.13f), 0.2);
}

// A kerbside row stands in for the frame's sampled cars that move along the
// road: those within this angle of its axis, either way. (A row is 100 %
// aligned: rows that replaced randomly chosen sampled cars put 82 % of the
// cars of `--parked-rows 0.5` within 20 deg of the axis, against 74 % without
// rows and 73 % on KITTI train.)
constexpr double kRowYawToleranceDeg = 20.0;

bool MovesAlongRoad(double yaw, const Road& road) {
  const double off_axis = std::abs(WrapAngle(yaw - (road.heading - 0.5 * kPi)));
  return std::min(off_axis, kPi - off_axis) <= kRowYawToleranceDeg * kDeg;
}

// SceneOptions::parked_row_probability: the cars of `samples` (their
// dimensions; location and yaw are the row's) nose to tail inside one kerb
// line, the row's geometry from its own stream `rng`. Adds them to the scene
// and their footprints; returns how many it placed.
int SampleParkedRow(Rng* rng,
                    const std::vector<CarSample>& samples,
                    const std::vector<cad::TemplateEntry>& templates,
                    const Camera& camera,
                    const Footprint& ego,
                    std::vector<Footprint>* footprints,
                    Scene* scene) {
  const Road& road = scene->road;
  const bool right = rng->Bernoulli(0.6);
  // Facing away from the camera (+along) is with the traffic on the right.
  const bool away = rng->Bernoulli(right ? 0.8 : 0.5);
  // Road direction (along) in camera (x, z): (sin h, cos h); a car's x axis
  // is (cos yaw, -sin yaw) there, so yaw = h - pi/2 faces along the road.
  const double yaw_along = road.heading - 0.5 * kPi;
  const Eigen::Vector2d along_axis(std::sin(road.heading), std::cos(road.heading));
  const Eigen::Vector2d lateral_axis(std::cos(road.heading), -std::sin(road.heading));
  double along = rng->Uniform(0.0, 20.0);
  int placed = 0;
  for (size_t i = 0; i < samples.size(); ++i) {
    const CarSample& sample = samples[i];
    const double lateral = right ? road.right_edge - 0.5 * sample.dims.w - rng->Uniform(0.15, 0.5)
                                 : road.left_edge + 0.5 * sample.dims.w + rng->Uniform(0.15, 0.5);
    if (i > 0) along += 0.5 * sample.dims.l + rng->Uniform(0.5, 2.5);
    const Eigen::Vector2d xz = along * along_axis + lateral * lateral_axis;
    along += 0.5 * sample.dims.l;
    SceneCar car;
    car.box.dims = sample.dims;
    car.box.yaw = WrapAngle(yaw_along + (away ? 0.0 : kPi) + rng->Uniform(-3.0, 3.0) * kDeg);
    car.box.location_in_cam = Eigen::Vector3d(xz.x(), scene->ground.YAt(xz.x(), xz.y()), xz.y());
    car.template_id = cad::AssignTemplate(car.box.dims, templates);
    car.albedo = SampleCarPaint(rng);
    bool in_front = true;
    for (const Eigen::Vector3d& corner : car.box.CornersInCamera()) {
      if (camera.ProjectiveDepth(corner) < 1.0) in_front = false;
    }
    const Footprint f = MakeFootprint(xz.x(), xz.y(), car.box.yaw, sample.dims.l, sample.dims.w, 0.2);
    if (!in_front || Overlap(f, ego) || OverlapsAny(f, *footprints)) continue;
    footprints->push_back(f);
    scene->cars.push_back(car);
    ++placed;
  }
  return placed;
}

// SceneOptions::angled_parking_probability: the cars of `samples` (their
// dimensions; location and yaw are the bays') side by side in a parking strip
// beyond one kerb line, its geometry from its own stream `rng`. Each car takes
// the first free bay (in front of the camera, clear of the ego car and of the
// cars placed so far) at or after the previous car's. Adds them to the scene
// and their footprints; returns how many it placed.
int SampleAngledParking(Rng* rng,
                        const std::vector<CarSample>& samples,
                        const std::vector<cad::TemplateEntry>& templates,
                        const Camera& camera,
                        const Footprint& ego,
                        std::vector<Footprint>* footprints,
                        Scene* scene) {
  const Road& road = scene->road;
  const bool left = rng->Bernoulli(0.75);
  const double sign = left ? -1.0 : 1.0;  // lateral, outwards
  const double edge = left ? road.left_edge : road.right_edge;
  const bool perpendicular = rng->Bernoulli(0.5);
  const double angle = perpendicular ? 0.5 * kPi : rng->Uniform(45.0, 60.0) * kDeg;
  const double lean = rng->Bernoulli(0.5) ? 1.0 : -1.0;  // angled bays open one way
  const bool nose_in = rng->Bernoulli(0.7);
  // The bays' near line, beyond the kerb stone (0-0.3 m) and clear of it.
  const double near_line = rng->Uniform(0.8, road.sidewalk_width + 1.0);
  // Across the bay; along the road a bay takes bay / sin(angle).
  const double bay = rng->Uniform(2.4, 2.8);
  const Eigen::Vector2d along_axis(std::sin(road.heading), std::cos(road.heading));
  const Eigen::Vector2d lateral_axis(std::cos(road.heading), -std::sin(road.heading));
  double along = rng->Uniform(-1.0, 8.0);
  constexpr double kLastBay = 45.0;  // m ahead; farther bays are not tried
  int placed = 0;
  for (const CarSample& sample : samples) {
    // A fixed number of draws per car, so one car's bay does not move the
    // next one's paint.
    const double a = angle + rng->Uniform(-3.0, 3.0) * kDeg;
    const double setback = rng->Uniform(0.0, 0.3);
    const double shift = rng->Uniform(-0.15, 0.15);
    const Eigen::Vector3f paint = SampleCarPaint(rng);
    // Nose direction in (along, lateral outwards), and in camera (x, z).
    const double nose = nose_in ? 1.0 : -1.0;
    const Eigen::Vector2d dir =
        nose * (lean * std::cos(a) * along_axis + sign * std::sin(a) * lateral_axis);
    // The footprint's depth across the road.
    const double depth = sample.dims.l * std::sin(a) + sample.dims.w * std::abs(std::cos(a));
    const double lateral = edge + sign * (near_line + setback + 0.5 * depth);
    const double step = std::max(bay, sample.dims.w + 0.5) / std::sin(angle);
    SceneCar car;
    car.box.dims = sample.dims;
    car.box.yaw = WrapAngle(std::atan2(-dir.y(), dir.x()));
    car.template_id = cad::AssignTemplate(car.box.dims, templates);
    car.albedo = paint;
    for (; along < kLastBay; along += step) {
      const Eigen::Vector2d xz = (along + shift) * along_axis + lateral * lateral_axis;
      car.box.location_in_cam =
          Eigen::Vector3d(xz.x(), scene->ground.YAt(xz.x(), xz.y()), xz.y());
      bool in_front = true;
      for (const Eigen::Vector3d& corner : car.box.CornersInCamera()) {
        if (camera.ProjectiveDepth(corner) < 1.0) in_front = false;
      }
      const Footprint f =
          MakeFootprint(xz.x(), xz.y(), car.box.yaw, sample.dims.l, sample.dims.w, 0.2);
      if (!in_front || Overlap(f, ego) || OverlapsAny(f, *footprints)) continue;
      footprints->push_back(f);
      scene->cars.push_back(car);
      ++placed;
      along += step;
      break;
    }
  }
  return placed;
}

void SampleDistractors(Rng* rng, const SceneOptions& options,
                       const std::vector<Footprint>& car_footprints, Scene* scene) {
  DistractorPlacer placer(scene, car_footprints);
  const Road& road = scene->road;
  const Eigen::Vector3f kerb_stone(0.55f, 0.55f, 0.53f);
  for (int side = 0; side < 2; ++side) {
    const double sign = side == 0 ? -1.0 : 1.0;
    const double edge = side == 0 ? road.left_edge : road.right_edge;
    // Kerbs: 8 m stones along the road edge.
    if (rng->Bernoulli(0.8)) {
      for (double along = -4.0; along < 140.0; along += 8.0) {
        placer.Add(along + 4.0, edge + sign * 0.15, Eigen::Vector3d(7.9, 0.14, 0.3),
                   Jitter(rng, kerb_stone, 0.05), Material::kMatte);
      }
    }
    const double outer = edge + sign * road.sidewalk_width;
    // A wall or fence behind the sidewalk.
    if (rng->Bernoulli(0.35)) {
      const double start = rng->Uniform(0.0, 30.0);
      const double length = rng->Uniform(10.0, 50.0);
      const Eigen::Vector3f colour = Jitter(rng, Eigen::Vector3f(0.6f, 0.57f, 0.5f), 0.25);
      const double height = rng->Uniform(0.6, 2.5);
      for (double along = start; along < start + length; along += 5.0) {
        placer.Add(along + 2.5, outer + sign * 0.3, Eigen::Vector3d(5.0, height, 0.3), colour,
                   Material::kMatte);
      }
    }
    // Buildings.
    if (rng->Bernoulli(0.7)) {
      double along = rng->Uniform(-5.0, 20.0);
      while (along < 130.0) {
        const double length = rng->Uniform(8.0, 25.0);
        const double depth = rng->Uniform(8.0, 15.0);
        const double setback = rng->Uniform(0.5, 8.0);
        const double height = rng->Uniform(4.0, 18.0);
        const Eigen::Vector3f colour = Jitter(
            rng,
            rng->Bernoulli(0.5) ? Eigen::Vector3f(0.72f, 0.66f, 0.55f)
                                : Eigen::Vector3f(0.55f, 0.38f, 0.30f),
            0.3);
        placer.Add(along + 0.5 * length, outer + sign * (setback + 0.5 * depth),
                   Eigen::Vector3d(length, height, depth), colour, Material::kBuilding);
        along += length + rng->Uniform(0.0, 12.0);
      }
    }
  }
  // Poles, trees and clutter on the sidewalks and verges.
  const int num_extra = rng->UniformInt(0, options.max_distractors);
  for (int i = 0; i < num_extra; ++i) {
    const bool left = rng->Bernoulli(0.5);
    const double sign = left ? -1.0 : 1.0;
    const double edge = left ? road.left_edge : road.right_edge;
    const double along = rng->Uniform(4.0, 70.0);
    const int kind = rng->Categorical({0.4, 0.25, 0.35});
    if (kind == 0) {  // pole (sign post, street light)
      const double lateral = edge + sign * rng->Uniform(0.4, 1.0);
      const double t = rng->Uniform(0.08, 0.2);
      placer.Add(along, lateral, Eigen::Vector3d(t, rng->Uniform(2.5, 8.0), t),
                 Jitter(rng, Eigen::Vector3f(0.45f, 0.46f, 0.45f), 0.3), Material::kMatte);
    } else if (kind == 1) {  // tree: trunk and a canopy
      const double lateral = edge + sign * rng->Uniform(1.0, road.sidewalk_width + 3.0);
      const double trunk = rng->Uniform(1.8, 3.0);
      const double canopy = rng->Uniform(2.0, 4.5);
      if (placer.Add(along, lateral, Eigen::Vector3d(0.3, trunk, 0.3),
                     Jitter(rng, Eigen::Vector3f(0.3f, 0.22f, 0.14f), 0.2), Material::kMatte)) {
        SceneBox crown = scene->distractors.back();
        crown.size = Eigen::Vector3d(canopy, canopy * rng->Uniform(0.7, 1.1), canopy);
        // Lifted to the top of the trunk (up points to -y).
        crown.bottom_centre_in_cam += scene->ground.up * trunk;
        crown.albedo = Jitter(rng, Eigen::Vector3f(0.16f, 0.3f, 0.1f), 0.3);
        crown.yaw += rng->Uniform(-0.5, 0.5);
        const Footprint f = MakeFootprint(crown.bottom_centre_in_cam.x(),
                                          crown.bottom_centre_in_cam.z(), crown.yaw,
                                          crown.size.x(), crown.size.z(), 0.2);
        if (!OverlapsAny(f, car_footprints)) scene->distractors.push_back(crown);
      }
    } else {  // clutter: bins, boxes, booths, on the far side of the kerb
      const double lateral = edge + sign * rng->Uniform(0.5, road.sidewalk_width + 6.0);
      const Eigen::Vector3d size(rng->Uniform(0.4, 3.0), rng->Uniform(0.4, 2.5),
                                 rng->Uniform(0.4, 2.0));
      placer.Add(along, lateral, size,
                 Jitter(rng, Eigen::Vector3f(static_cast<float>(rng->Uniform(0.1, 0.8)),
                                             static_cast<float>(rng->Uniform(0.1, 0.8)),
                                             static_cast<float>(rng->Uniform(0.1, 0.8))),
                        0.1),
                 Material::kMatte, rng->Uniform(-0.4, 0.4));
    }
  }
}

// SceneOptions::roadside_screen_probability: for each car off the road, with
// that chance, a hedge or low wall between it and the road, from its own
// stream `rng` (a fixed number of draws per candidate car, so one car's
// outcome does not move the next one's). Appended to the distractors in
// pieces of at most 2.5 m, each left out where it would stand on a car.
void SampleRoadsideScreens(Rng* rng, double probability,
                           const std::vector<Footprint>& car_footprints, Scene* scene) {
  DistractorPlacer placer(scene, car_footprints);
  const Road& road = scene->road;
  const size_t num_cars = scene->cars.size();
  for (size_t i = 0; i < num_cars; ++i) {
    // Road coordinates (along, lateral) of the car's four footprint corners.
    const Box3d& box = scene->cars[i].box;
    const Footprint f = MakeFootprint(box.location_in_cam.x(), box.location_in_cam.z(), box.yaw,
                                      box.dims.l, box.dims.w, 0.0);
    std::array<Eigen::Vector2d, 4> corners;  // (along, lateral)
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d xz = f.centre + ((k & 1) ? 1.0 : -1.0) * f.half_l * f.axis_l +
                                 ((k & 2) ? 1.0 : -1.0) * f.half_w * f.axis_w;
      corners[k] = Eigen::Vector2d(road.Along(xz.x(), xz.y()), road.Lateral(xz.x(), xz.y()));
    }
    double min_lateral = corners[0].y(), max_lateral = corners[0].y();
    for (const Eigen::Vector2d& c : corners) {
      min_lateral = std::min(min_lateral, c.y());
      max_lateral = std::max(max_lateral, c.y());
    }
    const bool right = min_lateral > road.right_edge + 0.5;
    const bool left = max_lateral < road.left_edge - 0.5;
    if (!right && !left) continue;
    // Every candidate draws the same values, used or not.
    const bool use = rng->Bernoulli(probability);
    const bool hedge = rng->Bernoulli(0.65);
    const double height = hedge ? rng->Uniform(1.0, 1.9) : rng->Uniform(0.8, 1.5);
    const double thickness = hedge ? rng->Uniform(0.4, 0.9) : rng->Uniform(0.2, 0.3);
    const double extend_near = rng->Uniform(0.5, 2.5);
    const double extend_far = rng->Uniform(0.5, 2.5);
    const Eigen::Vector3f albedo =
        hedge ? Jitter(rng, Eigen::Vector3f(0.12f, 0.22f, 0.07f), 0.3)
              : Jitter(rng, Eigen::Vector3f(0.6f, 0.57f, 0.5f), 0.25);
    if (!use) continue;
    // Distances from the road's centre line towards the car's side.
    const double sign = right ? 1.0 : -1.0;
    const double edge = sign * (right ? road.right_edge : road.left_edge);
    const double near_side = right ? min_lateral : -max_lateral;
    // At the sidewalk's outer edge (a property line) where the car stands
    // beyond it, else just in front of the car; behind the kerb stone (which
    // spans 0-0.3 m beyond the kerb line).
    double centre = edge + road.sidewalk_width + 0.5 * thickness;
    // 0.6 m clear of the car: the placer keeps a margin of 0.2 m round the
    // screen and 0.25 m round the car.
    centre = std::min(centre, near_side - 0.6 - 0.5 * thickness);
    if (centre - 0.5 * thickness < edge + 0.35) continue;
    // The along range that hides the car from the camera: where the rays to
    // its corners cross the screen's near face, extended both ways.
    const double face = centre - 0.5 * thickness;
    double start = std::numeric_limits<double>::max();
    double end = std::numeric_limits<double>::lowest();
    for (const Eigen::Vector2d& c : corners) {
      const double along = c.x() * face / (sign * c.y());
      start = std::min(start, along);
      end = std::max(end, along);
    }
    start -= extend_near;
    end += extend_far;
    const int pieces = std::max(1, static_cast<int>(std::ceil((end - start) / 2.5)));
    const double piece = (end - start) / pieces;
    for (int k = 0; k < pieces; ++k) {
      placer.Add(start + (k + 0.5) * piece, sign * centre,
                 Eigen::Vector3d(piece, height, thickness), albedo, Material::kMatte);
    }
  }
}

}  // namespace

void SceneOptions::Check() const {
  auto fail = [](const std::string& field, double value) {
    std::ostringstream out;
    out << "SceneOptions: " << field << " = " << value << " is out of range";
    throw std::invalid_argument(out.str());
  };
  if (width < 16 || width > 16384) fail("width", width);
  if (height < 16 || height > 16384) fail("height", height);
  if (max_cars < 0 || max_cars > 64) fail("max_cars", max_cars);
  if (!(camera_height > 0.1 && camera_height < 10.0)) fail("camera_height", camera_height);
  if (!(max_pitch_deg >= 0.0 && max_pitch_deg <= 10.0)) fail("max_pitch_deg", max_pitch_deg);
  if (!(max_roll_deg >= 0.0 && max_roll_deg <= 10.0)) fail("max_roll_deg", max_roll_deg);
  if (max_distractors < 0 || max_distractors > 1000) fail("max_distractors", max_distractors);
  if (!(blur_probability >= 0.0 && blur_probability <= 1.0)) {
    fail("blur_probability", blur_probability);
  }
  if (!(max_blur_sigma >= 0.0 && max_blur_sigma <= 10.0)) fail("max_blur_sigma", max_blur_sigma);
  if (!(max_noise_sigma >= 0.0 && max_noise_sigma <= 64.0)) {
    fail("max_noise_sigma", max_noise_sigma);
  }
  if (!(realism >= 0.0 && realism <= 1.0)) fail("realism", realism);
  if (!(parked_row_probability >= 0.0 && parked_row_probability <= 1.0)) {
    fail("parked_row_probability", parked_row_probability);
  }
  if (!(roadside_screen_probability >= 0.0 && roadside_screen_probability <= 1.0)) {
    fail("roadside_screen_probability", roadside_screen_probability);
  }
  if (!(angled_parking_probability >= 0.0 && angled_parking_probability <= 1.0)) {
    fail("angled_parking_probability", angled_parking_probability);
  }
}

double Road::Along(double x, double z) const {
  return x * std::sin(heading) + z * std::cos(heading);
}

double Road::Lateral(double x, double z) const {
  return x * std::cos(heading) - z * std::sin(heading);
}

Scene SampleScene(const SceneOptions& options,
                  const CarDistribution& distribution,
                  const std::vector<cad::TemplateEntry>& templates,
                  const Camera& camera,
                  uint64_t seed,
                  int num_backgrounds) {
  options.Check();
  if (templates.empty()) throw std::invalid_argument("SampleScene: empty template library");
  Rng rng(seed);
  Scene scene;
  scene.seed = seed;
  scene.projection = camera.projection();
  scene.width = options.width;
  scene.height = options.height;

  // Ground plane: camera height with a small pitch/roll jitter.
  const double pitch = rng.Uniform(-options.max_pitch_deg, options.max_pitch_deg) * kDeg;
  const double roll = rng.Uniform(-options.max_roll_deg, options.max_roll_deg) * kDeg;
  scene.ground.up =
      Eigen::Vector3d(std::sin(roll), -std::cos(roll) * std::cos(pitch), std::sin(pitch))
          .normalized();
  scene.ground.height = options.camera_height;

  SampleRoad(&rng, &scene);
  SampleLighting(&rng, &scene);

  // Cars, rejection-sampled until they fit without overlapping.
  const int wanted = std::min(distribution.SampleCount(&rng), options.max_cars);
  std::vector<Footprint> footprints;
  const Footprint ego = MakeFootprint(0.0, -0.5, 0.5 * kPi, 5.0, 2.2, 0.3);
  // Samples drawn before the loop below and not taken by a parked row, placed
  // first and in order.
  std::vector<CarSample> drawn;
  size_t row_taken = 0;  // samples drawn above and taken by the row
  if (options.parked_row_probability > 0.0) {
    // A stream of its own, drawn only when asked: at 0 the scene is unchanged.
    Rng row(SplitMix64(seed ^ 0x7061726B6564ULL));
    if (wanted >= 2 && row.Bernoulli(options.parked_row_probability)) {
      // The row is made of the frame's own samples that move along the road
      // (up to its length, from the first `wanted` samples), so the frame keeps
      // the distribution's share of road-aligned cars; the others stay where
      // they were drawn.
      const int length = std::min(wanted, row.UniformInt(2, 6));
      std::vector<CarSample> row_samples;
      for (int i = 0; i < wanted && static_cast<int>(row_samples.size()) < length; ++i) {
        CarSample sample = distribution.Sample(&rng);
        (MovesAlongRoad(sample.yaw, scene.road) ? row_samples : drawn).push_back(sample);
      }
      row_taken = row_samples.size();
      SampleParkedRow(&row, row_samples, templates, camera, ego, &footprints, &scene);
    }
  }
  if (options.angled_parking_probability > 0.0) {
    // A stream of its own, drawn only when asked: at 0 the scene is unchanged.
    Rng lot(SplitMix64(seed ^ 0x616E676C6564ULL));
    if (wanted >= 2 && lot.Bernoulli(options.angled_parking_probability)) {
      // The strip is made of the frame's first `wanted` samples that do not
      // move along the road (the row took only ones that do).
      while (static_cast<int>(row_taken + drawn.size()) < wanted) {
        drawn.push_back(distribution.Sample(&rng));
      }
      std::vector<CarSample> lot_samples, rest;
      for (const CarSample& sample : drawn) {
        (!MovesAlongRoad(sample.yaw, scene.road) && lot_samples.size() < 6 ? lot_samples : rest)
            .push_back(sample);
      }
      if (lot_samples.size() >= 2) {
        drawn = rest;
        SampleAngledParking(&lot, lot_samples, templates, camera, ego, &footprints, &scene);
      }
    }
  }
  size_t next_drawn = 0;
  for (int attempt = 0; attempt < 30 * wanted && static_cast<int>(scene.cars.size()) < wanted;
       ++attempt) {
    const CarSample sample =
        next_drawn < drawn.size() ? drawn[next_drawn++] : distribution.Sample(&rng);
    SceneCar car;
    car.box.dims = sample.dims;
    car.box.yaw = sample.yaw;
    car.box.location_in_cam =
        Eigen::Vector3d(sample.x, scene.ground.YAt(sample.x, sample.z), sample.z);
    bool in_front = true;
    for (const Eigen::Vector3d& corner : car.box.CornersInCamera()) {
      if (camera.ProjectiveDepth(corner) < 1.0) in_front = false;
    }
    if (!in_front) continue;
    const Footprint f =
        MakeFootprint(sample.x, sample.z, sample.yaw, sample.dims.l, sample.dims.w, 0.25);
    if (Overlap(f, ego) || OverlapsAny(f, footprints)) continue;
    footprints.push_back(f);
    car.template_id = cad::AssignTemplate(car.box.dims, templates);
    car.albedo = SampleCarPaint(&rng);
    scene.cars.push_back(car);
  }

  SampleDistractors(&rng, options, footprints, &scene);
  if (options.roadside_screen_probability > 0.0) {
    // A stream of its own, drawn only when asked, after the distractors: the
    // rest of the scene is unchanged and the screens come last.
    Rng screens(SplitMix64(seed ^ 0x73637265656EULL));
    SampleRoadsideScreens(&screens, options.roadside_screen_probability, footprints, &scene);
  }

  if (num_backgrounds > 0 && rng.Bernoulli(0.5)) {
    scene.background_index = rng.UniformInt(0, num_backgrounds - 1);
  }
  if (rng.Bernoulli(options.blur_probability)) {
    scene.blur_sigma = rng.Uniform(0.3, std::max(0.3, options.max_blur_sigma));
  }
  scene.noise_sigma = rng.Uniform(0.0, options.max_noise_sigma);
  if (options.realism > 0.0) {
    // A stream of its own: the rest of the scene is the same as at realism 0.
    Rng look(SplitMix64(seed ^ 0x7265616C69736DULL));
    const double r = options.realism;
    scene.realism = r;
    scene.exposure = static_cast<float>(std::exp(r * look.Uniform(0.0, std::log(1.5))));
    scene.contrast = static_cast<float>(r * look.Uniform(0.1, 0.3));
    scene.texture = static_cast<float>(r * look.Uniform(0.3, 0.6));
    scene.dark_albedo = static_cast<float>(1.0 - r * look.Uniform(0.45, 0.7));
    scene.ground_gain = static_cast<float>(1.0 + r * look.Uniform(0.3, 0.7));
    scene.texture_seed = static_cast<uint32_t>(look.Next());
    // Drawn after the look above, so those stay what they were for a seed.
    scene.tree_line = static_cast<float>(r * look.Uniform(0.035, 0.085));
    scene.tree_colour =
        Eigen::Vector3f(static_cast<float>(look.Uniform(0.07, 0.13)),
                        static_cast<float>(look.Uniform(0.1, 0.17)),
                        static_cast<float>(look.Uniform(0.05, 0.1)));
    scene.sky_gain = static_cast<float>(1.0 + r * look.Uniform(0.05, 0.3));
    for (SceneCar& car : scene.cars) {
      // Alloy (silver) on most cars, dark steel or black alloy on the rest.
      const float rim = look.Bernoulli(0.65) ? static_cast<float>(look.Uniform(0.5, 0.75))
                                             : static_cast<float>(look.Uniform(0.08, 0.2));
      car.rim_albedo = Eigen::Vector3f(rim, rim * 1.01f, rim * 1.04f);
      const float paper = static_cast<float>(look.Uniform(0.78, 0.9));
      car.front_plate_albedo = Eigen::Vector3f(paper, paper, 0.96f * paper);
      // Yellow rear plates (the Netherlands, the UK) on some cars.
      car.rear_plate_albedo = look.Bernoulli(0.15) ? Eigen::Vector3f(0.85f, 0.7f, 0.1f)
                                                   : car.front_plate_albedo;
    }
  }
  return scene;
}

}  // namespace keylift::synth
