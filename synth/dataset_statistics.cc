#include "synth/dataset_statistics.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>

#include "kitti/dataset.h"
#include "solver/geometry.h"

namespace keylift::synth {
namespace {

constexpr double kGradientThreshold = 8.0;
constexpr int kClipLevel = 250;
constexpr double kRoadAxisDeg = 20.0;

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  // Linear interpolation between order statistics (numpy's default).
  const double position = q * static_cast<double>(values.size() - 1);
  const size_t below = static_cast<size_t>(std::floor(position));
  const size_t above = std::min(below + 1, values.size() - 1);
  const double t = position - static_cast<double>(below);
  return values[below] + t * (values[above] - values[below]);
}

double Share(int64_t part, int64_t whole) {
  return whole > 0 ? static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

}  // namespace

void AddImage(const cv::Mat& image_bgr, DatasetStatistics* stats) {
  if (image_bgr.empty() || image_bgr.type() != CV_8UC3)
    throw std::invalid_argument("AddImage: needs a non-empty 8-bit 3-channel image");
  const int rows = image_bgr.rows, cols = image_bgr.cols;
  cv::Mat grey(rows, cols, CV_32F);
  for (int y = 0; y < rows; ++y) {
    const cv::Vec3b* row = image_bgr.ptr<cv::Vec3b>(y);
    float* g = grey.ptr<float>(y);
    const int third = std::min(2, 3 * y / rows);
    double grey_sum = 0.0;
    for (int x = 0; x < cols; ++x) {
      const double b = row[x][0], gr = row[x][1], r = row[x][2];
      stats->sum_rgb[0] += r;
      stats->sum_rgb[1] += gr;
      stats->sum_rgb[2] += b;
      stats->sum_sq_rgb[0] += r * r;
      stats->sum_sq_rgb[1] += gr * gr;
      stats->sum_sq_rgb[2] += b * b;
      if (row[x][0] >= kClipLevel || row[x][1] >= kClipLevel || row[x][2] >= kClipLevel)
        ++stats->clipped;
      g[x] = static_cast<float>(0.299 * r + 0.587 * gr + 0.114 * b);
      grey_sum += g[x];
    }
    stats->sum_grey_thirds[third] += grey_sum;
    stats->pixels_thirds[third] += cols;
  }
  for (int y = 1; y + 1 < rows; ++y) {
    const float* up = grey.ptr<float>(y - 1);
    const float* mid = grey.ptr<float>(y);
    const float* down = grey.ptr<float>(y + 1);
    for (int x = 1; x + 1 < cols; ++x) {
      const double gx = 0.5 * (mid[x + 1] - mid[x - 1]);
      const double gy = 0.5 * (down[x] - up[x]);
      if (gx * gx + gy * gy > kGradientThreshold * kGradientThreshold) ++stats->gradient_over;
      ++stats->gradient_pixels;
    }
  }
  stats->num_pixels += static_cast<int64_t>(rows) * cols;
  ++stats->num_images;
}

void AddLabels(const std::vector<kitti::Object>& objects, DatasetStatistics* stats) {
  ++stats->num_label_files;
  for (const kitti::Object& o : objects) {
    if (o.type != "Car") continue;
    ++stats->num_cars;
    stats->car_box_heights_px.push_back(o.box2d[3] - o.box2d[1]);
    stats->car_depths_m.push_back(o.box.location_in_cam.z());
    if (o.truncation > 0.1) ++stats->truncated;
    if (o.occlusion >= 0 && o.occlusion <= 3) ++stats->occlusion[o.occlusion];
    // Distance of the yaw from the nearest of +-pi/2 (the length along z).
    const double off_axis =
        std::abs(std::remainder(o.box.yaw - 0.5 * kPi, kPi));
    if (off_axis <= kRoadAxisDeg * kPi / 180.0) ++stats->road_axis;
    const double off_grid = std::abs(std::remainder(o.box.yaw, 0.5 * kPi));
    if (off_grid <= kRoadAxisDeg * kPi / 180.0) ++stats->grid_axis;
  }
}

StatisticsSummary Summarise(const DatasetStatistics& s) {
  StatisticsSummary out;
  out.num_images = s.num_images;
  out.num_label_files = s.num_label_files;
  out.num_cars = s.num_cars;
  if (s.num_pixels > 0) {
    const double n = static_cast<double>(s.num_pixels);
    for (int c = 0; c < 3; ++c) {
      const double mean = s.sum_rgb[c] / n;
      out.rgb_std[c] = std::sqrt(std::max(0.0, s.sum_sq_rgb[c] / n - mean * mean));
    }
  }
  out.gradient_share = Share(s.gradient_over, s.gradient_pixels);
  out.clipped_share = Share(s.clipped, s.num_pixels);
  for (int t = 0; t < 3; ++t) {
    out.brightness_thirds[t] =
        s.pixels_thirds[t] > 0 ? s.sum_grey_thirds[t] / static_cast<double>(s.pixels_thirds[t]) : 0.0;
  }
  out.box_height_median_px = Quantile(s.car_box_heights_px, 0.5);
  out.box_height_over_100_share =
      Share(std::count_if(s.car_box_heights_px.begin(), s.car_box_heights_px.end(),
                          [](double h) { return h > 100.0; }),
            s.num_cars);
  out.nearest_decile_depth_m = Quantile(s.car_depths_m, 0.1);
  out.truncated_share = Share(s.truncated, s.num_cars);
  for (int k = 0; k < 4; ++k) out.occlusion_share[k] = Share(s.occlusion[k], s.num_cars);
  out.road_axis_share = Share(s.road_axis, s.num_cars);
  out.grid_axis_share = Share(s.grid_axis, s.num_cars);
  return out;
}

DatasetStatistics CollectStatistics(const std::string& kitti_root,
                                    int max_images,
                                    const std::vector<std::string>& label_ids) {
  const kitti::Dataset dataset(kitti_root);
  DatasetStatistics stats;
  const std::vector<std::string> images = dataset.IdsIn("image_2");
  for (size_t i = 0; i < images.size() && (max_images < 0 || static_cast<int>(i) < max_images); ++i) {
    const std::string path = dataset.ImagePath(images[i]);
    const cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
    if (image.empty()) throw std::runtime_error(path + ": cannot read the image");
    AddImage(image, &stats);
  }
  const std::vector<std::string> ids = label_ids.empty() ? dataset.IdsIn("label_2") : label_ids;
  for (const std::string& id : ids) AddLabels(kitti::ReadLabelFile(dataset.LabelPath(id)), &stats);
  return stats;
}

}  // namespace keylift::synth
