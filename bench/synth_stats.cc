// synth_stats: the image and label statistics of synth/dataset_statistics.h
// for a real KITTI root and a synthetic one (`keylift synth --out`), side by
// side, so that the gap between them is measured (issue 11).
//
//   ./build/bench/synth_stats --real /work/shared/data/kitti --synth /tmp/synth --json s.json
//
// Image statistics use every image of each root's training/image_2 (up to
// --max-images); label statistics use every label_2 file of the root, or only
// the frames of --real-split for the real root.
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "kitti/image_sets.h"
#include "synth/dataset_statistics.h"
#include "util/file_io.h"

namespace {

using keylift::synth::StatisticsSummary;

nlohmann::json ToJson(const StatisticsSummary& s) {
  nlohmann::json j;
  j["num_images"] = s.num_images;
  j["num_label_files"] = s.num_label_files;
  j["num_cars"] = s.num_cars;
  j["rgb_std"] = s.rgb_std;
  j["gradient_over_8_share"] = s.gradient_share;
  j["clipped_share"] = s.clipped_share;
  j["brightness_top_middle_bottom"] = s.brightness_thirds;
  j["car_box_height_median_px"] = s.box_height_median_px;
  j["car_box_height_over_100_share"] = s.box_height_over_100_share;
  j["nearest_decile_depth_m"] = s.nearest_decile_depth_m;
  j["truncated_over_0_1_share"] = s.truncated_share;
  j["occlusion_level_share"] = s.occlusion_share;
  j["yaw_within_20deg_of_road_axis_share"] = s.road_axis_share;
  j["yaw_within_20deg_of_road_or_cross_axis_share"] = s.grid_axis_share;
  return j;
}

std::string Fmt(const char* format, double a, double b = 0, double c = 0, double d = 0) {
  char buffer[128];
  std::snprintf(buffer, sizeof(buffer), format, a, b, c, d);
  return buffer;
}

std::vector<std::pair<std::string, std::string>> Rows(const StatisticsSummary& s) {
  return {
      {"images / label files / cars",
       Fmt("%.0f / %.0f / %.0f", s.num_images, s.num_label_files, s.num_cars)},
      {"std of RGB", Fmt("%.0f / %.0f / %.0f", s.rgb_std[0], s.rgb_std[1], s.rgb_std[2])},
      {"pixels with gradient > 8", Fmt("%.1f %%", 100 * s.gradient_share)},
      {"pixels >= 250 (any channel)", Fmt("%.1f %%", 100 * s.clipped_share)},
      {"mean brightness top / middle / bottom",
       Fmt("%.0f / %.0f / %.0f", s.brightness_thirds[0], s.brightness_thirds[1],
           s.brightness_thirds[2])},
      {"median car box height; share > 100 px",
       Fmt("%.0f px; %.0f %%", s.box_height_median_px, 100 * s.box_height_over_100_share)},
      {"nearest 10 % of cars (10th pct z)", Fmt("%.1f m", s.nearest_decile_depth_m)},
      {"truncated > 0.1 / occlusion 2 / occlusion 3",
       Fmt("%.0f %% / %.0f %% / %.0f %%", 100 * s.truncated_share, 100 * s.occlusion_share[2],
           100 * s.occlusion_share[3])},
      {"yaw within 20 deg of the road axis; of road or cross axis",
       Fmt("%.0f %%; %.0f %%", 100 * s.road_axis_share, 100 * s.grid_axis_share)},
  };
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Image and label statistics of a real and a synthetic KITTI root", "synth_stats"};
  std::string real_root, synth_root, real_split, json_path;
  int max_images = -1;
  app.add_option("--real", real_root, "real KITTI root")->required();
  app.add_option("--synth", synth_root, "synthetic KITTI root (keylift synth --out)");
  app.add_option("--real-split", real_split,
                 "ImageSets file: label statistics of the real root over these frames only");
  app.add_option("--max-images", max_images, "images per root (-1 = all)");
  app.add_option("--json", json_path, "also write the figures as JSON (atomic)");
  CLI11_PARSE(app, argc, argv);
  try {
    std::vector<std::string> ids;
    if (!real_split.empty()) ids = keylift::kitti::ReadImageSet(real_split);
    const StatisticsSummary real =
        keylift::synth::Summarise(keylift::synth::CollectStatistics(real_root, max_images, ids));
    StatisticsSummary synth;
    if (!synth_root.empty())
      synth = keylift::synth::Summarise(keylift::synth::CollectStatistics(synth_root, max_images));
    const auto real_rows = Rows(real);
    const auto synth_rows = Rows(synth);
    std::printf("| statistic | real (%s) | synthetic (%s) |\n|---|---|---|\n", real_root.c_str(),
                synth_root.empty() ? "-" : synth_root.c_str());
    for (size_t r = 0; r < real_rows.size(); ++r) {
      std::printf("| %s | %s | %s |\n", real_rows[r].first.c_str(), real_rows[r].second.c_str(),
                  synth_root.empty() ? "-" : synth_rows[r].second.c_str());
    }
    nlohmann::json json;
    json["real"] = ToJson(real);
    json["real"]["root"] = real_root;
    if (!synth_root.empty()) {
      json["synth"] = ToJson(synth);
      json["synth"]["root"] = synth_root;
    }
    if (!json_path.empty()) {
      keylift::util::WriteFileAtomically(json_path, json.dump(2) + "\n");
      std::printf("\nwrote %s\n", json_path.c_str());
    }
  } catch (const std::exception& e) {
    std::cerr << "synth_stats: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
