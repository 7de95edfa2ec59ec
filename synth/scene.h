// Scene: everything one synthetic frame contains, as plain data, and
// SampleScene(), which draws it from a seed.
//
// A scene is a KITTI camera above a ground plane (camera height 1.65 m with a
// small pitch/roll jitter), a straight road with lanes, kerbs, sidewalks and
// verges, distractor boxes (buildings, walls, poles, kerbs, clutter), 0-12
// cars whose locations, yaws and dimensions come from a CarDistribution, and
// the lighting (sun direction, ambient, sky). Cars stand on the ground plane
// and never overlap each other or a distractor in bird's-eye view; every
// point of a car is at least 1 m in front of the camera.
//
// Example:
//   keylift::synth::Scene scene = keylift::synth::SampleScene(
//       options, distribution, templates, camera, keylift::synth::FrameSeed(7, 0));
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "cad_models/rasteriser.h"
#include "cad_models/template_library.h"
#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "synth/car_distribution.h"

namespace keylift::synth {

struct SceneOptions {
  int width = 1242;
  int height = 375;
  int max_cars = CarDistribution::kMaxCarsPerFrame;  // cap on the sampled count
  double camera_height = 1.65;    // m, KITTI
  double max_pitch_deg = 1.0;     // ground plane tilt jitter, uniform +-
  double max_roll_deg = 1.0;
  int max_distractors = 24;       // clutter boxes and poles beyond kerbs/walls
  double blur_probability = 0.25; // chance of a Gaussian blur on the image
  double max_blur_sigma = 1.2;    // px
  double max_noise_sigma = 4.0;   // sensor noise, 8-bit levels, uniform in [0, max]
  // Realism / domain randomisation strength in [0, 1] (issue 11). 0 = the
  // style the shipped model was trained on (byte-identical scenes). Above 0,
  // per frame and scaled by it: image-space texture (value noise at 2.5 and
  // 8 px plus grain) on the ground, distractors and (weaker) cars, darker
  // facades and foliage, brighter road, an exposure gain up to 1.5x with
  // clipping at 255 and a contrast curve (sensor response); car details
  // (metal wheel rims, silver or dark per car; EU licence plates front and
  // rear; window reflections that vary with the view instead of flat sky);
  // a dark tree line across the horizon behind the scene and a brighter,
  // partly burnt-out procedural sky. Drawn from a
  // stream of its own, so the geometry and labels of a seed do not change.
  double realism = 0.0;
  // Chance per frame of a row of 2-6 cars parked nose to tail along one kerb
  // (issue 11: real streets have them, and they occlude each other and run
  // out of the image at the side). The row is made of the frame's own sampled
  // cars that move along the road (within 20 deg of its axis; they keep their
  // dimensions), so cars per frame and the share of road-aligned cars keep
  // KITTI's distribution; it sits inside the kerb line, along the road
  // (within +-3 deg, facing either way, mostly with the traffic on the
  // right), gaps 0.5-2.5 m, its first car 0-20 m ahead. 0 = the scenes the
  // shipped model was trained on (byte-identical).
  double parked_row_probability = 0.0;
  // Chance per car standing off the road (its footprint entirely beyond a
  // kerb line by 0.5 m or more) of a screen between it and the road: a hedge
  // (chance 0.65; 1.0-1.9 m high, 0.4-0.9 m thick) or a low wall (0.8-1.5 m,
  // 0.2-0.3 m), at the sidewalk's outer edge or 0.6 m in front of the car,
  // never on the kerb stone, as long as the car looks from the camera plus
  // 0.5-2.5 m each way (issue 11: KITTI's occlusion level 3 is almost only
  // truncated side cars that are also hidden, 432 of its 802 by no labelled
  // object: foliage, walls, poles). Cars stay as they are: only their
  // occlusion (and keypoint visibility) changes. Drawn from a stream of its
  // own after the rest of the scene and appended to `distractors`; 0 = the
  // scenes the shipped model was trained on (byte-identical).
  double roadside_screen_probability = 0.0;
  // Chance per frame (frames with >= 2 cars) of a parking strip beyond the
  // kerb, on the left with chance 0.75: bays at right angles to the road
  // (chance 0.5; 2.4-2.8 m wide) or at 45-60 deg, their near line 0.8 m to
  // the sidewalk's width + 1 m beyond the kerb line, the first bay 1 m behind
  // to 8 m ahead of the camera, so that each car hides much of the next
  // one's flank and the nearest run out of the image (issue 11: 38 % of
  // KITTI's truncated level-3 Cars are cross-axis, 78 % on the left). The
  // strip is made of the frame's own sampled cars that do not move along the
  // road (more than 20 deg off its axis; they keep their dimensions and take
  // a bay's place and yaw, within +-3 deg), so cars per frame and the share
  // of road-aligned cars keep the distribution's; it needs >= 2 of them.
  // Drawn from a stream of its own; 0 = the scenes the shipped model was
  // trained on (byte-identical).
  double angled_parking_probability = 0.0;
  // Throws std::invalid_argument naming the field and value.
  void Check() const;
};

// Ground plane: points p on it satisfy up.dot(p) == -height (up ~ (0, -1, 0),
// camera 0 frame).
struct GroundPlane {
  Eigen::Vector3d up = Eigen::Vector3d(0.0, -1.0, 0.0);
  double height = 1.65;
  // y of the ground below (x, z).
  double YAt(double x, double z) const {
    return (-height - up.x() * x - up.z() * z) / up.y();
  }
};

// A straight road through the camera position. Road coordinates of a ground
// point (x, z): along = x sin(heading) + z cos(heading), lateral = x
// cos(heading) - z sin(heading) (metres, lateral positive to the right).
struct Road {
  double heading = 0.0;      // rad, road direction relative to camera z
  double left_edge = -5.0;   // lateral of the left kerb line, m (< 0)
  double right_edge = 5.0;   // lateral of the right kerb line, m (> 0)
  double lane_width = 3.5;
  double sidewalk_width = 2.5;
  bool dashed_centre = true;
  double Along(double x, double z) const;
  double Lateral(double x, double z) const;
};

enum class Material : int {
  kBody = 0,
  kGlass = 1,
  kTyre = 2,
  kLight = 3,
  kMatte = 4,     // distractors: diffuse only
  kBuilding = 5,  // diffuse with a window pattern
  kRim = 6,       // cars at realism > 0: metal wheel disc inside the tyre
  kPlate = 7,     // cars at realism > 0: licence plate on the front and rear
};

struct SceneCar {
  int template_id = 0;          // index into the template library
  Box3d box;                    // KITTI label box (bottom centre, dims, yaw)
  Eigen::Vector3f albedo = Eigen::Vector3f(0.5f, 0.5f, 0.5f);  // linear RGB
  // Drawn only at realism > 0 (SampleScene draws them per car from the
  // realism stream; these defaults serve hand-built scenes): wheel rims
  // (silver or dark) and the plates (white, or yellow at the rear).
  Eigen::Vector3f rim_albedo = Eigen::Vector3f(0.62f, 0.63f, 0.65f);
  Eigen::Vector3f front_plate_albedo = Eigen::Vector3f(0.86f, 0.86f, 0.83f);
  Eigen::Vector3f rear_plate_albedo = Eigen::Vector3f(0.86f, 0.86f, 0.83f);
};

// A distractor: an axis box in its own frame (the car convention: bottom
// centre, x along `size.x()`, y up to -size.y(), z across `size.z()`).
struct SceneBox {
  Eigen::Vector3d bottom_centre_in_cam = Eigen::Vector3d::Zero();
  double yaw = 0.0;
  Eigen::Vector3d size = Eigen::Vector3d::Ones();  // (length, height, width), m
  Eigen::Vector3f albedo = Eigen::Vector3f(0.5f, 0.5f, 0.5f);
  Material material = Material::kMatte;
};

struct Lighting {
  Eigen::Vector3d sun_in_cam = Eigen::Vector3d(0.3, -0.8, 0.5);  // unit, towards the sun
  float ambient = 0.45f;
  float sun = 0.6f;
  Eigen::Vector3f sky_zenith = Eigen::Vector3f(0.25f, 0.45f, 0.85f);
  Eigen::Vector3f sky_horizon = Eigen::Vector3f(0.75f, 0.82f, 0.9f);
  double fog_distance = 250.0;  // m, e-folding distance of the haze
};

struct Scene {
  uint64_t seed = 0;  // the frame seed it was drawn from
  Eigen::Matrix<double, 3, 4> projection = Eigen::Matrix<double, 3, 4>::Zero();  // P2
  int width = 0;
  int height = 0;
  GroundPlane ground;
  Road road;
  Lighting lighting;
  std::vector<SceneCar> cars;
  std::vector<SceneBox> distractors;
  Eigen::Vector3f asphalt = Eigen::Vector3f(0.2f, 0.2f, 0.21f);
  Eigen::Vector3f verge = Eigen::Vector3f(0.25f, 0.35f, 0.15f);
  int background_index = -1;  // -1: procedural sky; else a background photo
  double blur_sigma = 0.0;    // 0: no blur
  double noise_sigma = 0.0;   // 8-bit levels
  // SceneOptions::realism and the look it drew (all neutral at 0).
  double realism = 0.0;
  float exposure = 1.0f;      // linear gain before clipping
  float contrast = 0.0f;      // c + contrast * (c - 1/2) after the gain
  float texture = 0.0f;       // relative albedo modulation amplitude
  float dark_albedo = 1.0f;   // distractor albedo factor (facades, foliage)
  float ground_gain = 1.0f;   // ground albedo factor
  uint32_t texture_seed = 0;
  // Realism > 0, procedural sky only: a dark band of distant tree canopy and
  // hedges across the horizon (real KITTI's middle third is dark there). Its
  // crown line reaches up to about 2 * tree_line rad above the horizon; it
  // sits behind everything and is not in the z-buffer, so labels do not see it.
  float tree_line = 0.0f;     // rad, mean height of the crown line; 0: none
  Eigen::Vector3f tree_colour = Eigen::Vector3f(0.1f, 0.14f, 0.08f);
  // Realism > 0: gain on the procedural sky (KITTI's auto-exposure meters
  // the street, so its sky is often burnt out).
  float sky_gain = 1.0f;
};

// Instance ids in the render buffers: car i has id i, distractor j has
// kFirstDistractorId + j.
constexpr int32_t kFirstDistractorId = 1000;

// Draws a scene. Each car's template is cad::AssignTemplate of its sampled
// dimensions (the geometric class a KITTI box of that shape gets).
// `num_backgrounds` photos are available (0: none; otherwise each frame uses
// one with probability 1/2). Throws std::invalid_argument on bad options or
// an empty template library.
Scene SampleScene(const SceneOptions& options,
                  const CarDistribution& distribution,
                  const std::vector<cad::TemplateEntry>& templates,
                  const Camera& camera,
                  uint64_t seed,
                  int num_backgrounds = 0);

}  // namespace keylift::synth
