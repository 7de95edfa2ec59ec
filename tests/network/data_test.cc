// network::ReadLabelledFrame, the one reader of a labelled KITTI-layout frame
// (keylift train's KITTI source, keylift calibrate, Validate). No torch here.
#include "network/data.h"

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "kitti/dataset.h"
#include "solver/camera.h"
#include "synth/dataset_generator.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::network {
namespace {

using synth::testing::TempDir;

// Expects `read` to throw a std::runtime_error whose message names `path`
// and contains `what`.
template <typename F>
void ExpectErrorNaming(F read, const std::string& path, const std::string& what) {
  try {
    read();
    ADD_FAILURE() << "no error; expected one naming " << path;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(ReadLabelledFrame, ReadsAFrameAndNamesTheFileOfEveryFault) {
  const TempDir dir("read_labelled_frame");
  synth::GeneratorOptions options;
  options.scene.width = 320;
  options.scene.height = 96;
  options.val_fraction = 0.0;
  const Eigen::Matrix<double, 3, 4> p2 =
      ScaleProjection(Camera::KittiDefault().projection(), 320 / 1242.0, 96 / 375.0);
  const synth::DatasetGenerator generator(synth::testing::Templates(), synth::CarDistribution::Default(),
                                          synth::SynthCalibFromP2(p2), {}, options);
  generator.WriteDataset(dir.path(), 3, 17, 1);
  const kitti::Dataset dataset(dir.path());
  std::vector<std::string> ids = dataset.IdsIn("label_2");
  ASSERT_EQ(ids.size(), 3u);

  // A good frame: everything read, one keypoint line per label.
  std::string id;
  for (const std::string& candidate : ids) {
    if (!ReadLabelledFrame(dataset, candidate, cv::IMREAD_COLOR, true).labels.empty()) id = candidate;
  }
  ASSERT_FALSE(id.empty()) << "no frame with a label: the test checks nothing";
  const LabelledFrame frame = ReadLabelledFrame(dataset, id, cv::IMREAD_UNCHANGED, true);
  EXPECT_EQ(frame.id, id);
  EXPECT_EQ(frame.image.cols, 320);
  EXPECT_EQ(frame.image.rows, 96);
  EXPECT_TRUE(frame.has_keypoints);
  EXPECT_EQ(frame.keypoints.size(), frame.labels.size());
  EXPECT_GT(frame.calib.P2(0, 0), 0.0);

  // A keypoints_2 file one line short.
  const std::string keypoints = dataset.KeypointsPath(id);
  std::vector<std::string> lines;
  {
    std::ifstream in(keypoints);
    for (std::string line; std::getline(in, line);) lines.push_back(line);
  }
  {
    std::ofstream out(keypoints, std::ios::trunc);
    for (size_t i = 0; i + 1 < lines.size(); ++i) out << lines[i] << "\n";
  }
  ExpectErrorNaming([&] { ReadLabelledFrame(dataset, id, cv::IMREAD_COLOR, false); }, keypoints, "lines");

  // No keypoints_2 file: an error when required, else a frame without them.
  std::filesystem::remove(keypoints);
  ExpectErrorNaming([&] { ReadLabelledFrame(dataset, id, cv::IMREAD_COLOR, true); }, keypoints,
                    "no keypoint labels");
  const LabelledFrame without = ReadLabelledFrame(dataset, id, cv::IMREAD_COLOR, false);
  EXPECT_FALSE(without.has_keypoints);
  EXPECT_TRUE(without.keypoints.empty());
  EXPECT_EQ(without.labels.size(), frame.labels.size());

  // An image that is not one.
  const std::string image = dataset.ImagePath(id);
  std::ofstream(image, std::ios::trunc) << "not a png";
  ExpectErrorNaming([&] { ReadLabelledFrame(dataset, id, cv::IMREAD_COLOR, false); }, image, "not a readable image");
}

}  // namespace
}  // namespace keylift::network

namespace keylift::network {
namespace {

TEST(PhotometricAugment, SameSeedSameBytesOtherSeedOtherBytesLabelsKept) {
  TrainingSample sample;
  sample.image = cv::Mat(48, 64, CV_8UC3);
  cv::randu(sample.image, cv::Scalar::all(0), cv::Scalar::all(255));
  sample.cars.emplace_back();
  sample.cars.back().box2d = Eigen::Vector4d(1, 2, 30, 40);
  PhotometricConfig config;
  config.probability = 1.0;
  config.brightness = 20;
  config.contrast = 0.3;
  config.saturation = 0.4;
  config.blur_probability = 1.0;
  config.noise_probability = 1.0;
  config.jpeg_probability = 1.0;
  TrainingSample a = sample, b = sample, c = sample;
  a.image = sample.image.clone();
  b.image = sample.image.clone();
  c.image = sample.image.clone();
  PhotometricAugment(&a, config, 7);
  PhotometricAugment(&b, config, 7);
  PhotometricAugment(&c, config, 8);
  ASSERT_EQ(a.image.type(), CV_8UC3);
  ASSERT_EQ(a.image.size(), sample.image.size());
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0.0);
  EXPECT_GT(cv::norm(a.image, c.image, cv::NORM_L1), 0.0);
  EXPECT_GT(cv::norm(a.image, sample.image, cv::NORM_L1), 0.0);
  EXPECT_EQ(a.cars.at(0).box2d, sample.cars.at(0).box2d);
  // Probability 0 (every model before it): the image is untouched.
  TrainingSample d = sample;
  d.image = sample.image.clone();
  PhotometricAugment(&d, PhotometricConfig(), 7);
  EXPECT_EQ(cv::norm(d.image, sample.image, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace keylift::network
