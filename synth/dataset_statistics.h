// Image and label statistics of a KITTI-layout folder, the same code for real
// KITTI and for `keylift synth` output, so that the gap between them is
// measured, not guessed (issue 11; bench/synth_stats prints them side by side).
//
// Image statistics (over every pixel of every image read, 8-bit RGB):
//   rgb_std            standard deviation of each channel (R, G, B);
//   gradient_share     share of pixels whose grey-level gradient magnitude
//                      (central differences, grey = 0.299 R + 0.587 G +
//                      0.114 B, interior pixels only) is > 8;
//   clipped_share      share of pixels with any channel >= 250;
//   brightness_thirds  mean grey level of the top, middle and bottom third of
//                      the rows.
// Label statistics (Car boxes only, DontCare and other classes ignored):
//   box_height_median_px, box_height_over_100_share   of y2 - y1;
//   nearest_decile_depth_m   10th percentile of the camera-0 z of the cars;
//   truncated_share          truncation > 0.1;
//   occlusion_share[0..3]    occlusion level 0, 1, 2, 3 (KITTI: 2 = largely
//                            occluded, 3 = unknown);
//   road_axis_share          rotation_y within 20 deg of +-pi/2 (the car's
//                            length along the camera's z, i.e. along the road
//                            the recording car drives on);
//   grid_axis_share          rotation_y within 20 deg of a multiple of pi/2
//                            (along or across the road: cars parked or at a
//                            crossing, aligned with the street grid).
//
// Example:
//   keylift::synth::DatasetStatistics s;
//   keylift::synth::AddImage(cv::imread(path), &s);
//   keylift::synth::AddLabels(keylift::kitti::ReadLabelFile(label_path), &s);
//   keylift::synth::StatisticsSummary summary = keylift::synth::Summarise(s);
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "kitti/label.h"

namespace keylift::synth {

// Running sums; add images and label files, then Summarise.
struct DatasetStatistics {
  int64_t num_images = 0;
  int64_t num_pixels = 0;
  std::array<double, 3> sum_rgb{};     // R, G, B
  std::array<double, 3> sum_sq_rgb{};
  int64_t gradient_pixels = 0;         // interior pixels tested
  int64_t gradient_over = 0;           // of those, |grad| > 8
  int64_t clipped = 0;                 // any channel >= 250
  std::array<double, 3> sum_grey_thirds{};
  std::array<int64_t, 3> pixels_thirds{};
  int64_t num_label_files = 0;
  std::vector<double> car_box_heights_px;
  std::vector<double> car_depths_m;
  int64_t num_cars = 0;
  int64_t truncated = 0;
  std::array<int64_t, 4> occlusion{};
  int64_t road_axis = 0;
  int64_t grid_axis = 0;
};

struct StatisticsSummary {
  int64_t num_images = 0;
  int64_t num_label_files = 0;
  int64_t num_cars = 0;
  std::array<double, 3> rgb_std{};  // R, G, B
  double gradient_share = 0.0;
  double clipped_share = 0.0;
  std::array<double, 3> brightness_thirds{};  // top, middle, bottom
  double box_height_median_px = 0.0;
  double box_height_over_100_share = 0.0;
  double nearest_decile_depth_m = 0.0;
  double truncated_share = 0.0;
  std::array<double, 4> occlusion_share{};
  double road_axis_share = 0.0;
  double grid_axis_share = 0.0;
};

// `image_bgr` as cv::imread returns it (CV_8UC3, BGR). Throws
// std::invalid_argument for an empty image or another type.
void AddImage(const cv::Mat& image_bgr, DatasetStatistics* stats);
void AddLabels(const std::vector<kitti::Object>& objects, DatasetStatistics* stats);
// Shares are in [0, 1]; statistics of nothing are 0.
StatisticsSummary Summarise(const DatasetStatistics& stats);

// Reads up to max_images images of <root>/training/image_2 (sorted ids; all
// when max_images < 0) and the label files of <root>/training/label_2 (all of
// them, or only those of the ids in `label_ids` when it is not empty).
// Throws std::runtime_error for an unreadable image or label file.
DatasetStatistics CollectStatistics(const std::string& kitti_root,
                                    int max_images,
                                    const std::vector<std::string>& label_ids = {});

}  // namespace keylift::synth
