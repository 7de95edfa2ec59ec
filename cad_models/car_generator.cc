#include "cad_models/car_generator.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace keylift::cad {
namespace {

constexpr double kLowerHalfWidth = 0.5;   // body side
constexpr double kFloorHalfWidth = 0.47;  // body side at the floor
constexpr double kRoofRounding = 0.035;   // roof-edge rounding height
constexpr double kWheelOuterZ = 0.485;  // outer hub face, inside the body side
constexpr double kTyreWidthM = 0.21;
constexpr double kArchScale = 1.15;  // arch radius / wheel radius
constexpr double kBPillarHalfWidth = 0.015;
constexpr int kWheelSegments = 20;
constexpr int kSectionPoints = 12;

double Interpolate(const std::vector<Eigen::Vector2d>& line, double x) {
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const Eigen::Vector2d& a = line[i];
    const Eigen::Vector2d& b = line[i + 1];
    if (x <= a.x() && x >= b.x()) {
      const double t =
          (a.x() - b.x()) > 0 ? (a.x() - x) / (a.x() - b.x()) : 0.0;
      return a.y() + t * (b.y() - a.y());
    }
  }
  return line.back().y();
}

class MeshBuilder {
 public:
  int AddVertex(const Eigen::Vector3d& v) {
    mesh_.vertices.push_back(v.cast<float>());
    return static_cast<int>(mesh_.vertices.size()) - 1;
  }
  // Adds a triangle wound so that its normal points along `outward`; drops
  // degenerate ones (collapsed parts of a section).
  void AddTriangle(
      int a, int b, int c, const Eigen::Vector3d& outward, CarPart part) {
    const Eigen::Vector3d pa = mesh_.vertices[a].cast<double>();
    const Eigen::Vector3d n = (mesh_.vertices[b].cast<double>() - pa)
                                  .cross(mesh_.vertices[c].cast<double>() - pa);
    if (n.norm() < 1e-10) return;
    if (n.dot(outward) < 0.0) std::swap(b, c);
    mesh_.faces.emplace_back(a, b, c);
    parts_.push_back(part);
  }
  void AddQuad(int a,
               int b,
               int c,
               int d,
               const Eigen::Vector3d& outward,
               CarPart part) {
    AddTriangle(a, b, c, outward, part);
    AddTriangle(a, c, d, outward, part);
  }
  TriangleMesh& mesh() { return mesh_; }
  std::vector<CarPart>& parts() { return parts_; }

 private:
  TriangleMesh mesh_;
  std::vector<CarPart> parts_;
};

void Fail(const CarProfile& p, const std::string& what) {
  throw std::invalid_argument("car profile '" + p.name + "': " + what);
}

void CheckProfile(const CarProfile& p) {
  if (!p.reference_dims.IsValid())
    Fail(p, "reference dimensions must be finite and > 0");
  if (p.top_line.size() < 3) Fail(p, "top line needs at least 3 points");
  if (std::abs(p.top_line.front().x() - 0.5) > 1e-9 ||
      std::abs(p.top_line.back().x() + 0.5) > 1e-9) {
    Fail(p, "top line must run from x = +0.5 to x = -0.5");
  }
  double min_y = 0.0;
  for (size_t i = 0; i < p.top_line.size(); ++i) {
    if (!p.top_line[i].allFinite()) Fail(p, "top line has a non-finite point");
    if (i > 0 && !(p.top_line[i].x() < p.top_line[i - 1].x())) {
      Fail(p, "top line x must decrease strictly, point " + std::to_string(i));
    }
    min_y = std::min(min_y, p.top_line[i].y());
  }
  if (std::abs(min_y + 1.0) > 1e-9)
    Fail(p, "the roof (top line minimum) must be at y = -1");
  const double front = p.top_line.front().y();
  const double rear = p.top_line.back().y();
  if (!(front >= p.belt_y && rear >= p.belt_y)) {
    Fail(p, "the car's ends must be below the belt line");
  }
  if (!(p.clearance > 0.0 && -p.clearance > std::max(front, rear))) {
    Fail(p, "clearance must be > 0 and below the ends' top");
  }
  if (!(Interpolate(p.top_line, p.a_pillar_x) < p.belt_y - 0.1) ||
      !(Interpolate(p.top_line, p.c_pillar_x) < p.belt_y - 0.1)) {
    Fail(p, "A- and C-pillar stations must lie in the greenhouse");
  }
  if (!(p.a_pillar_x > p.b_pillar_x + kBPillarHalfWidth &&
        p.b_pillar_x - kBPillarHalfWidth > p.c_pillar_x)) {
    Fail(p, "pillars must be ordered A > B > C along x");
  }
  if (!(p.glass_belt_half_width < kLowerHalfWidth &&
        p.glass_top_half_width <= p.glass_belt_half_width &&
        p.roof_half_width < p.glass_top_half_width && p.roof_half_width > 0.0)) {
    Fail(p, "greenhouse widths must satisfy 0 < roof < glass top <= glass belt < 0.5");
  }
  if (!(p.pillar_inset >= 0.0 &&
        p.pillar_inset <= p.glass_top_half_width - p.roof_half_width)) {
    Fail(p, "pillar inset must be in [0, glass top - roof half width]");
  }
  if (!(p.headlight_inset_m >= 0.0 && p.headlight_inset_m < 0.5 * p.reference_dims.w)) {
    Fail(p, "headlight inset must be in [0, w / 2)");
  }
  if (p.headlight_height_m >= 0.0 &&
      !(p.headlight_height_m / p.reference_dims.h < -p.top_line.front().y() &&
        p.headlight_height_m / p.reference_dims.h > p.clearance)) {
    Fail(p, "headlight height must lie on the front face (between the floor and its top)");
  }
  if (!(p.wheel_radius_m > 0.0 && p.front_axle_x > p.rear_axle_x)) {
    Fail(p,
         "wheel radius must be > 0 and the front axle ahead of the rear one");
  }
}

}  // namespace

const char* CarPartName(CarPart part) {
  switch (part) {
    case CarPart::kBody:
      return "body";
    case CarPart::kSideGlass:
      return "side_glass";
    case CarPart::kWindshield:
      return "windshield";
    case CarPart::kRearWindow:
      return "rear_window";
    case CarPart::kWheel:
      return "wheel";
  }
  return "body";
}

// Proportions of real European cars of each class (published overall
// dimensions, wheelbase and tyre sizes; lamp heights and greenhouse widths
// as documented in docs/CAD_TEMPLATES.md, which names the source of each).
std::vector<CarProfile> DefaultCarProfiles() {
  std::vector<CarProfile> profiles(5);
  auto& sedan = profiles[0];  // VW Passat B6 saloon, BMW 3 Series E90
  sedan.name = "sedan";
  sedan.reference_dims = {1.46, 1.80, 4.65};
  sedan.top_line = {{0.5, -0.52},   {0.47, -0.58},  {0.40, -0.61},
                    {0.17, -0.64},  {0.0, -0.97},   {-0.04, -1.0},
                    {-0.20, -1.0},  {-0.25, -0.96}, {-0.38, -0.64},
                    {-0.47, -0.62}, {-0.5, -0.52}};
  sedan.belt_y = -0.64;
  sedan.a_pillar_x = 0.0;
  sedan.b_pillar_x = -0.12;
  sedan.c_pillar_x = -0.25;
  sedan.clearance = 0.10;
  sedan.wheel_radius_m = 0.316;  // 205/55 R16
  sedan.front_axle_x = 0.305;
  sedan.rear_axle_x = -0.265;
  sedan.glass_belt_half_width = 0.45;
  sedan.glass_top_half_width = 0.38;
  sedan.roof_half_width = 0.33;
  sedan.pillar_inset = 0.04;
  sedan.headlight_height_m = 0.68;
  sedan.headlight_inset_m = 0.33;
  sedan.class_centre = {1.45, 1.65, 4.20};

  auto& hatch = profiles[1];  // VW Golf VI, VW Polo V
  hatch.name = "hatchback";
  hatch.reference_dims = {1.47, 1.74, 4.10};
  hatch.top_line = {{0.5, -0.52},   {0.46, -0.58},  {0.38, -0.61},
                    {0.20, -0.615}, {0.03, -0.97},  {-0.01, -1.0},
                    {-0.33, -0.99}, {-0.37, -0.95}, {-0.47, -0.66},
                    {-0.5, -0.56}};
  hatch.belt_y = -0.62;
  hatch.a_pillar_x = 0.03;
  hatch.b_pillar_x = -0.16;
  hatch.c_pillar_x = -0.37;
  hatch.clearance = 0.10;
  hatch.wheel_radius_m = 0.317;  // 195/65 R15
  hatch.front_axle_x = 0.295;
  hatch.rear_axle_x = -0.315;
  hatch.glass_belt_half_width = 0.45;
  hatch.glass_top_half_width = 0.38;
  hatch.roof_half_width = 0.33;
  hatch.pillar_inset = 0.04;
  hatch.headlight_height_m = 0.70;
  hatch.headlight_inset_m = 0.32;
  hatch.class_centre = {1.47, 1.60, 3.55};

  auto& estate = profiles[2];  // VW Passat B6 Variant
  estate.name = "estate";
  estate.reference_dims = {1.49, 1.80, 4.75};
  estate.top_line = {{0.5, -0.52},  {0.47, -0.58},  {0.40, -0.61},
                     {0.17, -0.635}, {0.02, -0.97}, {-0.02, -1.0},
                     {-0.38, -1.0}, {-0.41, -0.97}, {-0.49, -0.68},
                     {-0.5, -0.60}};
  estate.belt_y = -0.64;
  estate.a_pillar_x = 0.02;
  estate.b_pillar_x = -0.14;
  estate.c_pillar_x = -0.41;
  estate.clearance = 0.10;
  estate.wheel_radius_m = 0.316;  // 205/55 R16
  estate.front_axle_x = 0.305;
  estate.rear_axle_x = -0.265;
  estate.glass_belt_half_width = 0.45;
  estate.glass_top_half_width = 0.38;
  estate.roof_half_width = 0.33;
  estate.pillar_inset = 0.04;
  estate.headlight_height_m = 0.68;
  estate.headlight_inset_m = 0.33;
  estate.class_centre = {1.48, 1.70, 4.55};

  auto& suv = profiles[3];  // VW Tiguan (2007)
  suv.name = "suv";
  suv.reference_dims = {1.68, 1.81, 4.43};
  suv.top_line = {{0.5, -0.55},   {0.46, -0.58}, {0.38, -0.59}, {0.25, -0.59},
                  {0.09, -0.97},  {0.05, -1.0},  {-0.36, -1.0}, {-0.39, -0.96},
                  {-0.48, -0.62}, {-0.5, -0.54}};
  suv.belt_y = -0.59;
  suv.a_pillar_x = 0.09;
  suv.b_pillar_x = -0.14;
  suv.c_pillar_x = -0.39;
  suv.clearance = 0.12;
  suv.wheel_radius_m = 0.345;  // 215/65 R16
  suv.front_axle_x = 0.30;
  suv.rear_axle_x = -0.29;
  suv.glass_belt_half_width = 0.45;
  suv.glass_top_half_width = 0.40;
  suv.roof_half_width = 0.35;
  suv.pillar_inset = 0.04;
  suv.headlight_height_m = 0.85;
  suv.headlight_inset_m = 0.33;
  suv.class_centre = {1.70, 1.70, 4.10};

  auto& van = profiles[4];  // VW Caddy III, VW Touran
  van.name = "van";
  van.reference_dims = {1.85, 1.80, 4.40};
  van.top_line = {{0.5, -0.52},  {0.45, -0.545}, {0.36, -0.55},
                  {0.22, -0.88}, {0.16, -0.97},  {0.12, -1.0},
                  {-0.41, -1.0}, {-0.43, -0.97}, {-0.49, -0.58},
                  {-0.5, -0.50}};
  van.belt_y = -0.55;
  van.a_pillar_x = 0.16;
  van.b_pillar_x = -0.10;
  van.c_pillar_x = -0.43;
  van.clearance = 0.09;
  van.wheel_radius_m = 0.32;  // 205/55 R16
  van.front_axle_x = 0.31;
  van.rear_axle_x = -0.30;
  van.glass_belt_half_width = 0.46;
  van.glass_top_half_width = 0.41;
  van.roof_half_width = 0.36;
  van.pillar_inset = 0.04;
  van.headlight_height_m = 0.90;
  van.headlight_inset_m = 0.33;
  van.class_centre = {1.90, 1.75, 4.40};
  return profiles;
}

GeneratedCar GenerateCar(const CarProfile& p) {
  CheckProfile(p);
  const Dimensions& dims = p.reference_dims;
  const double wheel_rx = p.wheel_radius_m / dims.l;
  const double wheel_ry = p.wheel_radius_m / dims.h;
  const double axles[2] = {p.front_axle_x, p.rear_axle_x};

  auto floor_y = [&](double x) {
    double y = -p.clearance;
    for (double axle : axles) {
      const double u = (x - axle) / (kArchScale * wheel_rx);
      if (std::abs(u) < 1.0) {
        y = std::min(
            y, -wheel_ry - kArchScale * wheel_ry * std::sqrt(1.0 - u * u));
      }
    }
    return y;
  };

  // The side glass leans from the belt to the roof edge; where the greenhouse
  // is lower than the belt (bonnet, boot) the section collapses onto the top.
  auto glass_top = [&](double top) {
    const double span = std::max(1e-9, p.belt_y - (-1.0));
    const double t = std::clamp((p.belt_y - top) / span, 0.0, 1.0);
    return p.glass_belt_half_width + t * (p.glass_top_half_width - p.glass_belt_half_width);
  };

  // Stations, front to rear: a regular grid plus every x where the surface
  // has a crease or a part boundary.
  std::vector<double> stations;
  for (int i = 0; i <= 50; ++i) stations.push_back(0.5 - i * 0.02);
  for (const Eigen::Vector2d& q : p.top_line) stations.push_back(q.x());
  for (double x : {p.a_pillar_x, p.c_pillar_x, p.b_pillar_x - kBPillarHalfWidth,
                   p.b_pillar_x + kBPillarHalfWidth}) {
    stations.push_back(x);
  }
  for (size_t i = 0; i + 1 < p.top_line.size(); ++i) {  // belt crossings
    const Eigen::Vector2d& a = p.top_line[i];
    const Eigen::Vector2d& b = p.top_line[i + 1];
    if ((a.y() - p.belt_y) * (b.y() - p.belt_y) < 0.0) {
      stations.push_back(a.x() + (p.belt_y - a.y()) / (b.y() - a.y()) *
                                     (b.x() - a.x()));
    }
  }
  for (double axle : axles) {
    for (int k = -8; k <= 8; ++k)
      stations.push_back(axle + kArchScale * wheel_rx * k / 8.0);
  }
  std::sort(stations.begin(), stations.end(), std::greater<double>());
  stations.erase(
      std::unique(stations.begin(), stations.end(),
                  [](double a, double b) { return std::abs(a - b) < 1e-6; }),
      stations.end());

  MeshBuilder builder;
  // Section point j at station i: (z, y); index i * kSectionPoints + j.
  std::vector<std::array<Eigen::Vector2d, kSectionPoints>> sections;
  std::vector<bool> greenhouse;
  for (double x : stations) {
    const double top = Interpolate(p.top_line, x);
    const double low = floor_y(x);
    const double belt = std::max(p.belt_y, top);  // down to the hood when lower
    const double shoulder = belt + std::min(0.06, 0.5 * (low - belt));
    const double rounding = std::min(kRoofRounding, belt - top);
    std::array<Eigen::Vector2d, kSectionPoints> s = {
        Eigen::Vector2d(kFloorHalfWidth, low),
        Eigen::Vector2d(kLowerHalfWidth, shoulder),
        Eigen::Vector2d(kLowerHalfWidth, belt),
        Eigen::Vector2d(p.glass_belt_half_width, belt),
        Eigen::Vector2d(glass_top(top), top + rounding),
        Eigen::Vector2d(p.roof_half_width, top),
        Eigen::Vector2d(-p.roof_half_width, top),
        Eigen::Vector2d(-glass_top(top), top + rounding),
        Eigen::Vector2d(-p.glass_belt_half_width, belt),
        Eigen::Vector2d(-kLowerHalfWidth, belt),
        Eigen::Vector2d(-kLowerHalfWidth, shoulder),
        Eigen::Vector2d(-kFloorHalfWidth, low)};
    for (const Eigen::Vector2d& zy : s)
      builder.AddVertex(Eigen::Vector3d(x, zy.y(), zy.x()));
    sections.push_back(s);
    greenhouse.push_back(top < p.belt_y - 1e-9);
  }

  // Strips between consecutive stations.
  for (size_t i = 0; i + 1 < stations.size(); ++i) {
    const double x_mid = 0.5 * (stations[i] + stations[i + 1]);
    const bool in_greenhouse = greenhouse[i] || greenhouse[i + 1];
    for (int j = 0; j < kSectionPoints; ++j) {
      const int k = (j + 1) % kSectionPoints;
      // Outward direction in the (z, y) plane: away from the section centre.
      const Eigen::Vector2d a = sections[i][j], b = sections[i][k];
      const Eigen::Vector2d mid = 0.5 * (a + b);
      const Eigen::Vector2d centre(
          0.0, 0.5 * (sections[i][0].y() + sections[i][5].y()));
      Eigen::Vector2d n(b.y() - a.y(), -(b.x() - a.x()));
      if (n.dot(mid - centre) < 0.0) n = -n;
      const Eigen::Vector3d outward(0.0, n.y(), n.x());
      CarPart part = CarPart::kBody;
      const bool side_glass = (j == 3 || j == 7);
      const bool top_glass = (j >= 4 && j <= 6);
      if (in_greenhouse && side_glass && x_mid < p.a_pillar_x &&
          x_mid > p.c_pillar_x &&
          std::abs(x_mid - p.b_pillar_x) > kBPillarHalfWidth) {
        part = CarPart::kSideGlass;
      }
      if (in_greenhouse && top_glass && x_mid > p.a_pillar_x)
        part = CarPart::kWindshield;
      if (in_greenhouse && top_glass && x_mid < p.c_pillar_x)
        part = CarPart::kRearWindow;
      const int base0 = static_cast<int>(i) * kSectionPoints;
      const int base1 = base0 + kSectionPoints;
      builder.AddQuad(base0 + j, base0 + k, base1 + k, base1 + j, outward,
                      part);
    }
  }
  // End caps: fans from the section centroid (the end sections are convex).
  for (int end = 0; end < 2; ++end) {
    const size_t i = end == 0 ? 0 : stations.size() - 1;
    Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
    for (const Eigen::Vector2d& zy : sections[i])
      centroid += zy / kSectionPoints;
    const int c = builder.AddVertex(
        Eigen::Vector3d(stations[i], centroid.y(), centroid.x()));
    const Eigen::Vector3d outward(end == 0 ? 1.0 : -1.0, 0.0, 0.0);
    const int base = static_cast<int>(i) * kSectionPoints;
    for (int j = 0; j < kSectionPoints; ++j) {
      builder.AddTriangle(c, base + j, base + (j + 1) % kSectionPoints, outward,
                          CarPart::kBody);
    }
  }
  // Wheels: tyre band plus flat outer and inner faces.
  const double tyre_width = kTyreWidthM / dims.w;
  std::array<Eigen::Vector3d, 4> wheel_centres;
  int w = 0;
  for (double axle : axles) {
    for (double side : {1.0, -1.0}) {  // +z = driver's left first
      const double z_out = side * kWheelOuterZ;
      const double z_in = side * (kWheelOuterZ - tyre_width);
      const Eigen::Vector3d centre(axle, -wheel_ry, z_out);
      wheel_centres[w++] = centre;
      const int hub_out = builder.AddVertex(centre);
      const int hub_in =
          builder.AddVertex(Eigen::Vector3d(axle, -wheel_ry, z_in));
      std::vector<int> ring_out, ring_in;
      for (int s = 0; s < kWheelSegments; ++s) {
        const double t = 2.0 * M_PI * s / kWheelSegments;
        const double x = axle + wheel_rx * std::cos(t);
        const double y = -wheel_ry + wheel_ry * std::sin(t);
        ring_out.push_back(builder.AddVertex(Eigen::Vector3d(x, y, z_out)));
        ring_in.push_back(builder.AddVertex(Eigen::Vector3d(x, y, z_in)));
      }
      for (int s = 0; s < kWheelSegments; ++s) {
        const int s1 = (s + 1) % kWheelSegments;
        const double t = 2.0 * M_PI * (s + 0.5) / kWheelSegments;
        const Eigen::Vector3d radial(std::cos(t), std::sin(t), 0.0);
        builder.AddQuad(ring_out[s], ring_out[s1], ring_in[s1], ring_in[s],
                        radial, CarPart::kWheel);
        builder.AddTriangle(hub_out, ring_out[s], ring_out[s1],
                            Eigen::Vector3d(0, 0, side), CarPart::kWheel);
        builder.AddTriangle(hub_in, ring_in[s], ring_in[s1],
                            Eigen::Vector3d(0, 0, -side), CarPart::kWheel);
      }
    }
  }

  GeneratedCar car;
  car.cad.name = p.name;
  car.cad.mean_dims = dims;
  car.cad.keypoints[kWheelFl] = wheel_centres[0];
  car.cad.keypoints[kWheelFr] = wheel_centres[1];
  car.cad.keypoints[kWheelRl] = wheel_centres[2];
  car.cad.keypoints[kWheelRr] = wheel_centres[3];
  // Window corners: the top one on the roof edge (segment from the glass top
  // edge to the roof's flat part), pillar_inset inboard of the glass edge;
  // the bottom one on the base of the side glass at the belt line.
  auto pillar = [&](double x, double side, bool top) {
    if (!top) return Eigen::Vector3d(x, p.belt_y, side * p.glass_belt_half_width);
    const double roof = Interpolate(p.top_line, x);
    const double rounding = std::min(kRoofRounding, p.belt_y - roof);
    const double z_edge = glass_top(roof);
    const double z = z_edge - p.pillar_inset;
    const double t = (z_edge - z) / std::max(1e-9, z_edge - p.roof_half_width);
    const double y = (roof + rounding) + t * (roof - (roof + rounding));
    return Eigen::Vector3d(x, y, side * z);
  };
  car.cad.keypoints[kWindshieldTopL] = pillar(p.a_pillar_x, 1.0, true);
  car.cad.keypoints[kWindshieldTopR] = pillar(p.a_pillar_x, -1.0, true);
  car.cad.keypoints[kWindshieldBottomL] = pillar(p.a_pillar_x, 1.0, false);
  car.cad.keypoints[kWindshieldBottomR] = pillar(p.a_pillar_x, -1.0, false);
  car.cad.keypoints[kRearwindowTopL] = pillar(p.c_pillar_x, 1.0, true);
  car.cad.keypoints[kRearwindowTopR] = pillar(p.c_pillar_x, -1.0, true);
  car.cad.keypoints[kRearwindowBottomL] = pillar(p.c_pillar_x, 1.0, false);
  car.cad.keypoints[kRearwindowBottomR] = pillar(p.c_pillar_x, -1.0, false);
  const double front_top = p.top_line.front().y();
  const double headlight_y = p.headlight_height_m >= 0.0
                                 ? -p.headlight_height_m / dims.h
                                 : front_top + 0.3 * (floor_y(0.5) - front_top);
  const double headlight_z =
      p.headlight_inset_m > 0.0 ? 0.5 - p.headlight_inset_m / dims.w : 0.33;
  car.cad.keypoints[kHeadlightL] = Eigen::Vector3d(0.5, headlight_y, headlight_z);
  car.cad.keypoints[kHeadlightR] = Eigen::Vector3d(0.5, headlight_y, -headlight_z);
  car.cad.Check();
  car.mesh = std::move(builder.mesh());
  car.face_parts = std::move(builder.parts());
  return car;
}

}  // namespace keylift::cad
