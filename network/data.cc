#include "network/data.h"

#include <cmath>
#include <random>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/image_sets.h"
#include "solver/geometry.h"
#include "synth/dataset_generator.h"

namespace keylift::network {

Eigen::Matrix<double, 3, 4> ScaleProjection(const Eigen::Matrix<double, 3, 4>& projection,
                                            double sx,
                                            double sy) {
  Eigen::Matrix<double, 3, 4> p = projection;
  p.row(0) = sx * projection.row(0) + 0.5 * (sx - 1.0) * projection.row(2);
  p.row(1) = sy * projection.row(1) + 0.5 * (sy - 1.0) * projection.row(2);
  return p;
}

Eigen::Vector2d ScalePixel(const Eigen::Vector2d& uv, double sx, double sy) {
  return Eigen::Vector2d((uv.x() + 0.5) * sx - 0.5, (uv.y() + 0.5) * sy - 0.5);
}

TrainingSample MakeSample(const std::string& id,
                          const cv::Mat& image,
                          const Eigen::Matrix<double, 3, 4>& projection,
                          const std::vector<kitti::Object>& labels,
                          const std::vector<kitti::KeypointLabel>& keypoints,
                          int width,
                          int height,
                          double min_box_height) {
  if (image.empty()) throw std::invalid_argument(id + ": empty image");
  if (labels.size() != keypoints.size()) {
    throw std::invalid_argument(id + ": " + std::to_string(labels.size()) + " labels but " +
                                std::to_string(keypoints.size()) + " keypoint lines");
  }
  TrainingSample sample;
  sample.id = id;
  sample.original_width = image.cols;
  sample.original_height = image.rows;
  sample.original_projection = projection;
  sample.labels = labels;
  const double sx = static_cast<double>(width) / image.cols;
  const double sy = static_cast<double>(height) / image.rows;
  cv::resize(image, sample.image, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  sample.projection = ScaleProjection(projection, sx, sy);
  for (size_t i = 0; i < labels.size(); ++i) {
    const kitti::Object& o = labels[i];
    const kitti::KeypointLabel& k = keypoints[i];
    if (o.type != "Car" || !k.labelled()) continue;
    TrainingObject car;
    const Eigen::Vector2d a = ScalePixel(o.box2d.head<2>(), sx, sy);
    const Eigen::Vector2d b = ScalePixel(o.box2d.tail<2>(), sx, sy);
    car.box2d << a.x(), a.y(), b.x(), b.y();
    if (car.box2d(3) - car.box2d(1) < min_box_height || car.box2d(2) <= car.box2d(0)) continue;
    for (int j = 0; j < kNumKeypoints; ++j) {
      car.visible[j] = k.visible[j];
      car.uv_in_image[j] = k.visible[j] ? ScalePixel(k.uv_in_image[j], sx, sy) : Eigen::Vector2d(-1, -1);
    }
    car.dims = o.box.dims;
    car.alpha = o.alpha;
    car.template_id = k.template_id;
    car.box = o.box;
    sample.cars.push_back(car);
  }
  return sample;
}

LabelledFrame ReadLabelledFrame(const kitti::Dataset& dataset,
                                const std::string& id,
                                int imread_flags,
                                bool require_keypoints) {
  LabelledFrame frame;
  frame.id = id;
  const std::string image_path = dataset.ImagePath(id);
  frame.image = cv::imread(image_path, imread_flags);
  if (frame.image.empty()) throw std::runtime_error(image_path + ": missing or not a readable image");
  frame.calib = kitti::ReadCalibFile(dataset.CalibPath(id));
  frame.labels = kitti::ReadLabelFile(dataset.LabelPath(id));
  frame.has_keypoints = dataset.HasKeypoints(id);
  if (!frame.has_keypoints) {
    if (require_keypoints) {
      throw std::runtime_error(dataset.KeypointsPath(id) + ": no keypoint labels (keylift label writes them)");
    }
    return frame;
  }
  frame.keypoints = kitti::ReadKeypointFile(dataset.KeypointsPath(id));
  if (frame.keypoints.size() != frame.labels.size()) {
    throw std::runtime_error(dataset.KeypointsPath(id) + ": " + std::to_string(frame.keypoints.size()) +
                             " lines for the " + std::to_string(frame.labels.size()) + " of " +
                             dataset.LabelPath(id));
  }
  return frame;
}

Eigen::Matrix<double, 3, 4> MirrorProjection(const Eigen::Matrix<double, 3, 4>& projection, int width) {
  Eigen::Matrix3d f;
  f << -1, 0, width - 1, 0, 1, 0, 0, 0, 1;
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m(0, 0) = -1;
  return f * projection * m;
}

void PhotometricAugment(TrainingSample* sample, const PhotometricConfig& config, uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto uniform = [&](double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng); };
  auto chance = [&](double p) { return uniform(0.0, 1.0) < p; };
  if (!chance(config.probability) || sample->image.empty()) return;
  cv::Mat image;
  sample->image.convertTo(image, CV_32FC3);
  const double offset = uniform(-config.brightness, config.brightness);
  const double contrast = uniform(1.0 - config.contrast, 1.0 + config.contrast);
  const double saturation = uniform(1.0 - config.saturation, 1.0 + config.saturation);
  cv::Mat grey;
  cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  cv::Mat grey3;
  cv::cvtColor(grey, grey3, cv::COLOR_GRAY2BGR);
  cv::addWeighted(image, saturation, grey3, 1.0 - saturation, 0.0, image);  // about the grey value
  const double mean = cv::mean(grey)[0];
  image.convertTo(image, -1, contrast, (1.0 - contrast) * mean + offset);  // contrast about the mean
  if (chance(config.blur_probability)) {
    const double sigma = uniform(0.3, std::max(0.3, config.blur_sigma));
    cv::GaussianBlur(image, image, cv::Size(0, 0), sigma);
  }
  if (chance(config.noise_probability)) {
    cv::Mat noise(image.size(), image.type());
    cv::RNG noise_rng(rng());
    noise_rng.fill(noise, cv::RNG::NORMAL, cv::Scalar::all(0.0), cv::Scalar::all(uniform(0.0, config.noise_sigma)));
    image += noise;
  }
  image.convertTo(sample->image, CV_8UC3);  // saturates to [0, 255]
  if (chance(config.jpeg_probability)) {
    const int quality = static_cast<int>(std::lround(uniform(config.jpeg_quality_min, 95)));
    std::vector<uchar> bytes;
    cv::imencode(".jpg", sample->image, bytes, {cv::IMWRITE_JPEG_QUALITY, quality});
    sample->image = cv::imdecode(bytes, cv::IMREAD_COLOR);
  }
}

void FlipSample(TrainingSample* sample) {
  const int w = sample->image.cols;
  cv::flip(sample->image, sample->image, 1);
  sample->projection = MirrorProjection(sample->projection, w);
  for (TrainingObject& car : sample->cars) {
    const double x1 = car.box2d(0);
    car.box2d(0) = w - 1 - car.box2d(2);
    car.box2d(2) = w - 1 - x1;
    std::array<Eigen::Vector2d, kNumKeypoints> uv;
    std::array<bool, kNumKeypoints> visible{};
    for (int j = 0; j < kNumKeypoints; ++j) {
      uv[kMirroredKeypoint[j]] = car.visible[j]
                                     ? Eigen::Vector2d(w - 1 - car.uv_in_image[j].x(), car.uv_in_image[j].y())
                                     : car.uv_in_image[j];
      visible[kMirroredKeypoint[j]] = car.visible[j];
    }
    car.uv_in_image = uv;
    car.visible = visible;
    car.alpha = WrapAngle(kPi - car.alpha);
    car.box.location_in_cam.x() = -car.box.location_in_cam.x();
    car.box.yaw = WrapAngle(kPi - car.box.yaw);
  }
  sample->labels.clear();  // no longer those of the original image
}

namespace {

class KittiSource : public SampleSource {
 public:
  KittiSource(const std::string& root, const std::string& split, int width, int height)
      : dataset_(root), width_(width), height_(height) {
    std::vector<std::string> ids =
        split.empty() ? dataset_.IdsIn("keypoints_2") : kitti::ReadImageSet(dataset_.ImageSetPath(split));
    for (const std::string& id : ids) {
      if (dataset_.HasImage(id) && dataset_.HasLabel(id) && dataset_.HasCalib(id) &&
          dataset_.HasKeypoints(id)) {
        ids_.push_back(id);
      }
    }
    if (ids_.empty()) {
      throw std::runtime_error(root + ": no frame with image_2, label_2, calib and keypoints_2" +
                               (split.empty() ? std::string() : " in ImageSets/" + split + ".txt") +
                               " (run keylift label for real KITTI)");
    }
  }
  int64_t size() const override { return static_cast<int64_t>(ids_.size()); }
  TrainingSample Get(int64_t index) const override {
    const LabelledFrame frame = ReadLabelledFrame(dataset_, ids_.at(index), cv::IMREAD_COLOR, true);
    return MakeSample(frame.id, frame.image, frame.calib.P2, frame.labels, frame.keypoints, width_, height_);
  }
  std::string Describe() const override {
    return dataset_.root() + " (" + std::to_string(ids_.size()) + " frames)";
  }

 private:
  kitti::Dataset dataset_;
  std::vector<std::string> ids_;
  int width_, height_;
};

class SynthSource : public SampleSource {
 public:
  SynthSource(const std::vector<cad::TemplateEntry>& templates, uint64_t seed, int64_t count,
              int width, int height)
      : generator_(templates, synth::CarDistribution::Default(), synth::DefaultSynthCalib(), {},
                   synth::GeneratorOptions()),
        seed_(seed),
        count_(count),
        width_(width),
        height_(height) {}
  int64_t size() const override { return count_; }
  TrainingSample Get(int64_t index) const override {
    synth::SynthFrame frame;
    generator_.Generate(seed_, static_cast<int>(index), &frame);
    return MakeSample("synth-" + std::to_string(seed_) + "-" + std::to_string(index),
                      frame.render.image, generator_.calib().P2, frame.labels, frame.keypoints,
                      width_, height_);
  }
  std::string Describe() const override {
    return "synth on the fly (seed " + std::to_string(seed_) + ", " + std::to_string(count_) +
           " frames)";
  }

 private:
  synth::DatasetGenerator generator_;
  uint64_t seed_;
  int64_t count_;
  int width_, height_;
};

class ConcatSource : public SampleSource {
 public:
  explicit ConcatSource(std::vector<std::unique_ptr<SampleSource>> sources)
      : sources_(std::move(sources)) {}
  int64_t size() const override {
    int64_t total = 0;
    for (const auto& s : sources_) total += s->size();
    return total;
  }
  TrainingSample Get(int64_t index) const override {
    for (const auto& s : sources_) {
      if (index < s->size()) return s->Get(index);
      index -= s->size();
    }
    throw std::out_of_range("sample index past the end");
  }
  std::string Describe() const override {
    std::string d;
    for (const auto& s : sources_) d += (d.empty() ? "" : " + ") + s->Describe();
    return d;
  }

 private:
  std::vector<std::unique_ptr<SampleSource>> sources_;
};

}  // namespace

std::unique_ptr<SampleSource> MakeKittiSource(const std::string& root,
                                              const std::string& split,
                                              int width,
                                              int height) {
  return std::make_unique<KittiSource>(root, split, width, height);
}

std::unique_ptr<SampleSource> MakeSynthSource(const std::vector<cad::TemplateEntry>& templates,
                                              uint64_t seed,
                                              int64_t count,
                                              int width,
                                              int height) {
  return std::make_unique<SynthSource>(templates, seed, count, width, height);
}

std::unique_ptr<SampleSource> ConcatSources(std::vector<std::unique_ptr<SampleSource>> sources) {
  if (sources.size() == 1) return std::move(sources[0]);
  return std::make_unique<ConcatSource>(std::move(sources));
}

}  // namespace keylift::network
