// synth_visibility: how much of each synthetic car is visible, for the cars of
// kerbside parked rows, the cars standing behind a row car, the cars off the
// road, and the others, with the occlusion levels they get (issue 11: which
// cars reach KITTI's occlusion level 3).
//
//   ./build/bench/synth_visibility --parked-rows 0.5 --screens 0.5 --frames 200 --seed 1
//   (--angled-parking A: keylift synth --angled-parking; its bay cars count as "off the road")
//
// Frames are those of `keylift synth --seed S --parked-rows P --screens Q`
// (built-in car distribution, default calib). A row car is one inside a kerb
// line (0.15-0.5 m from it) within 3 deg of the road axis; "behind a row car"
// is any other car whose projected 3D box overlaps, in image columns, that of
// a row car nearer to the camera; "off the road" is any other car whose
// footprint lies beyond a kerb line by 0.5 m or more (the cars that
// SceneOptions::roadside_screen_probability may screen). The visible fraction
// f is CarLabel's; a car with no visible pixel (f = 0) gets no label.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <optional>
#include <vector>

#include <CLI/CLI.hpp>

#include "cad_models/template_library.h"
#include "solver/geometry.h"
#include "synth/dataset_generator.h"

namespace {

using keylift::kPi;
using keylift::WrapAngle;
namespace synth = keylift::synth;

enum Category { kRow = 0, kBehindRow = 1, kOffRoad = 2, kOther = 3, kNumCategories = 4 };

bool InRow(const synth::Scene& scene, const keylift::Box3d& box) {
  const synth::Road& road = scene.road;
  const double off = std::abs(WrapAngle(box.yaw - (road.heading - 0.5 * kPi)));
  const double lateral = road.Lateral(box.location_in_cam.x(), box.location_in_cam.z());
  const double half_width = 0.5 * box.dims.w;
  const double right_inset = road.right_edge - lateral - half_width;
  const double left_inset = lateral - road.left_edge - half_width;
  auto at_kerb = [](double inset) { return inset >= 0.15 - 1e-6 && inset <= 0.5 + 1e-6; };
  return std::min(off, kPi - off) <= 3.0 * kPi / 180.0 + 1e-9 &&
         (at_kerb(right_inset) || at_kerb(left_inset));
}

// The footprint (the box's four bottom corners) beyond a kerb line by 0.5 m.
bool OffRoad(const synth::Scene& scene, const keylift::Box3d& box) {
  double min_lateral = 1e9, max_lateral = -1e9;
  const std::array<Eigen::Vector3d, 8> corners = box.CornersInCamera();
  for (const Eigen::Vector3d& c : corners) {
    const double lateral = scene.road.Lateral(c.x(), c.z());
    min_lateral = std::min(min_lateral, lateral);
    max_lateral = std::max(max_lateral, lateral);
  }
  return min_lateral > scene.road.right_edge + 0.5 || max_lateral < scene.road.left_edge - 0.5;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Visible fractions of synthetic cars in and behind parked rows",
               "synth_visibility"};
  double parked_rows = 0.5;
  double screens = 0.0;
  double angled_parking = 0.0;
  int frames = 200;
  uint64_t seed = 1;
  app.add_option("--parked-rows", parked_rows, "keylift synth --parked-rows")
      ->capture_default_str();
  app.add_option("--screens", screens, "keylift synth --screens")->capture_default_str();
  app.add_option("--angled-parking", angled_parking, "keylift synth --angled-parking")
      ->capture_default_str();
  app.add_option("--frames", frames, "frames")->capture_default_str();
  app.add_option("--seed", seed, "keylift synth --seed")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  const std::vector<keylift::cad::TemplateEntry> templates =
      keylift::cad::LoadTemplates(keylift::cad::DefaultTemplatesPath());
  synth::GeneratorOptions options;
  options.scene.parked_row_probability = parked_rows;
  options.scene.roadside_screen_probability = screens;
  options.scene.angled_parking_probability = angled_parking;
  const synth::DatasetGenerator generator(templates, synth::CarDistribution::Default(),
                                          synth::DefaultSynthCalib(), {}, options);
  const keylift::Camera& camera = generator.camera();
  constexpr int kNumBins = 6;  // f = 0 (no label), (0, .1), [.1, .2), [.2, .4), [.4, .8), [.8, 1]
  const double upper[kNumBins] = {0.0, 0.1, 0.2, 0.4, 0.8, 1.01};
  int cars[kNumCategories] = {}, bins[kNumCategories][kNumBins] = {};
  int levels[kNumCategories][4] = {}, truncated_levels[kNumCategories][4] = {};
  for (int f = 0; f < frames; ++f) {
    synth::SynthFrame frame;
    generator.Generate(seed, f, &frame);
    const synth::Scene& scene = frame.scene;
    const size_t n = scene.cars.size();
    std::vector<int> category(n, kOther);
    for (size_t i = 0; i < n; ++i) {
      if (parked_rows > 0.0 && InRow(scene, scene.cars[i].box)) category[i] = kRow;
    }
    for (size_t i = 0; i < n; ++i) {
      if (category[i] == kRow) continue;
      if (OffRoad(scene, scene.cars[i].box)) {
        category[i] = kOffRoad;
        continue;
      }
      const std::optional<Eigen::Vector4d> a = keylift::ProjectedRectangle(scene.cars[i].box, camera);
      for (size_t j = 0; j < n && a; ++j) {
        if (category[j] != kRow || scene.cars[j].box.location_in_cam.norm() >
                                       scene.cars[i].box.location_in_cam.norm()) {
          continue;
        }
        const std::optional<Eigen::Vector4d> b =
            keylift::ProjectedRectangle(scene.cars[j].box, camera);
        if (b && (*a)[0] < (*b)[2] && (*b)[0] < (*a)[2]) category[i] = kBehindRow;
      }
    }
    std::vector<bool> labelled(n, false);
    for (const synth::CarLabel& label : frame.cars) {
      labelled[label.car_index] = true;
      const int c = category[label.car_index];
      int bin = 1;
      while (bin < kNumBins - 1 && label.visible_fraction >= upper[bin]) ++bin;
      ++bins[c][bin];
      ++levels[c][label.object.occlusion];
      if (label.object.truncation >= 0.01) ++truncated_levels[c][label.object.occlusion];
    }
    for (size_t i = 0; i < n; ++i) {
      ++cars[category[i]];
      if (!labelled[i]) ++bins[category[i]][0];
    }
  }
  const char* names[kNumCategories] = {"row cars", "behind a row car", "off the road",
                                       "other cars"};
  std::printf("| cars | n | f = 0 (no label) | (0, 0.1) | [0.1, 0.2) | [0.2, 0.4) | [0.4, 0.8) | "
              "[0.8, 1] | occlusion 0/1/2/3 | truncated >= 0.01: occlusion 0/1/2/3 |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|\n");
  for (int c = 0; c < kNumCategories; ++c) {
    std::printf("| %s | %d | %d | %d | %d | %d | %d | %d | %d/%d/%d/%d | %d/%d/%d/%d |\n",
                names[c], cars[c], bins[c][0], bins[c][1], bins[c][2], bins[c][3], bins[c][4],
                bins[c][5], levels[c][0], levels[c][1], levels[c][2], levels[c][3],
                truncated_levels[c][0], truncated_levels[c][1], truncated_levels[c][2],
                truncated_levels[c][3]);
  }
  return 0;
}
