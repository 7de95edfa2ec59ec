// Procedural car meshes for the five geometric classes: the generator behind
// cad_models/templates/*.obj and the keypoints of cad_models/templates.json
// (`keylift templates --generate DIR` writes them).
//
// A car is lofted from a side profile: at every station x (front = +x) the
// cross-section is a lower body of full width, a shoulder ledge at the belt
// line and a greenhouse (side glass, rounded roof) above it; wheel arches cut
// the lower body and four wheels (tyre + hub) sit in them. Everything is built
// in the normalised frame of DESIGN §2 (x in [-1/2, 1/2] by length, y in
// [-1, 0] by height with y down and 0 on the ground, z in [-1/2, 1/2] by width,
// driver's left = +z).
//
// The greenhouse has tumblehome: the side glass leans inward from the belt
// line (half width glass_belt_half_width) to the roof edge
// (glass_top_half_width), and the roof between the edges is narrower still
// (roof_half_width), as on real cars.
//
// Keypoints (DESIGN §3) lie on the surface, where they sit on real cars
// (sources of the proportions: docs/CAD_TEMPLATES.md):
//   windshield_top_*     top corner of the windshield glass: at the A-pillar
//                        station, on the roof edge, pillar_inset inboard of
//                        the side glass's top edge (the pillar's width);
//   windshield_bottom_*  the belt-line point below it (same x) on the base of
//                        the side glass: the pair is vertical in x and leans
//                        by the tumblehome in z (the lean and what it costs
//                        the lifting are measured in docs/CAD_TEMPLATES.md);
//   rearwindow_*         the same at the C-pillar station (top corner of the
//                        rear window, belt-line point below it);
//   wheel_*              centre of the outer hub face, at the axles;
//   headlight_*          lamp centre on the front face, headlight_height_m
//                        above the ground and headlight_inset_m in from the
//                        car's side.
#pragma once

#include <string>
#include <vector>

#include "cad_models/rasteriser.h"
#include "solver/cad_template.h"

namespace keylift::cad {

// Side profile and proportions of one car, all x/y/z normalised (see above).
struct CarProfile {
  std::string name;
  Dimensions reference_dims;  // (h, w, l) metres: wheel roundness, ratios
  // Top line front to rear as (x, y), x decreasing from +0.5 to -0.5.
  std::vector<Eigen::Vector2d> top_line;
  double belt_y = -0.6;       // belt line (side-window bottom)
  double a_pillar_x = 0.0;    // front end of the side glass (windshield top)
  double c_pillar_x = -0.3;   // rear end of the side glass (rear window top)
  double b_pillar_x = -0.12;  // centre of the B-pillar
  double clearance = 0.1;     // floor height
  double wheel_radius_m = 0.32;
  double front_axle_x = 0.3;
  double rear_axle_x = -0.32;
  // Greenhouse cross-section (normalised by width; see above).
  double glass_belt_half_width = 0.46;
  double glass_top_half_width = 0.46;
  double roof_half_width = 0.40;
  double pillar_inset = 0.0;  // windshield / rear-window corner inboard of the glass top edge
  double headlight_height_m = -1.0;  // < 0: 30 % down the front face (before issue 11)
  double headlight_inset_m = 0.0;    // lamp centre from the car's side; 0 = z 0.33
  // Centre of the class in KITTI box dimensions, for the assignment
  // (template_library.h); all zero = none.
  Dimensions class_centre{0.0, 0.0, 0.0};
};

// Face groups of a generated mesh, written as OBJ `g` names (body,
// side_glass, windshield, rear_window, wheel). Keypoint visibility looks
// through the windshield for the windshield keypoints and through the rear
// window for the rear-window ones (kitti/keypoint_label.h).
enum class CarPart : int {
  kBody = 0,
  kSideGlass = 1,
  kWindshield = 2,
  kRearWindow = 3,
  kWheel = 4,
};
constexpr int kNumCarParts = 5;
const char* CarPartName(CarPart part);

struct GeneratedCar {
  CadTemplate cad;    // keypoints, name, mean_dims = reference_dims
  TriangleMesh mesh;  // normalised, CCW from outside
  std::vector<CarPart> face_parts;  // one per face
};

// The five default profiles: sedan, hatchback, estate, suv, van.
std::vector<CarProfile> DefaultCarProfiles();

// Throws std::invalid_argument for an inconsistent profile (non-monotonic top
// line, pillars outside the greenhouse, ...).
GeneratedCar GenerateCar(const CarProfile& profile);

}  // namespace keylift::cad
