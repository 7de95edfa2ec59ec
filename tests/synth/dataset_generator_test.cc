// Whole datasets: determinism across thread counts, the KITTI reader loads
// them, and the official evaluation of the ground truth against itself is
// perfect.
#include "synth/dataset_generator.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>
#include <opencv2/imgcodecs.hpp>

#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/evaluation.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::synth {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;
using testing::Templates;

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// Relative path -> contents of every file under root.
std::map<std::string, std::string> Snapshot(const std::string& root) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(root)) {
    if (entry.is_regular_file()) {
      files[fs::relative(entry.path(), root).string()] = ReadBytes(entry.path().string());
    }
  }
  return files;
}

DatasetGenerator MakeGenerator(GeneratorOptions options = {}) {
  return DatasetGenerator(Templates(), CarDistribution::Default(), DefaultSynthCalib(), {},
                          options);
}

TEST(DatasetGenerator, SameSeedGivesTheSameBytesWhateverTheThreadCount) {
  TempDir one("threads1");
  TempDir three("threads3");
  const DatasetGenerator generator = MakeGenerator();
  generator.WriteDataset(one.path(), 7, 99, 1);
  generator.WriteDataset(three.path(), 7, 99, 3);
  const auto a = Snapshot(one.path());
  const auto b = Snapshot(three.path());
  // 7 frames x 4 files + train.txt + val.txt, no temporary file left over.
  EXPECT_EQ(a.size(), 7u * 4u + 2u);
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [path, bytes] : a) {
    ASSERT_TRUE(b.count(path)) << path;
    EXPECT_TRUE(bytes == b.at(path)) << path << " differs between 1 and 3 threads";
  }
  // Another seed gives other pictures.
  TempDir other("seed2");
  generator.WriteDataset(other.path(), 1, 100, 1);
  EXPECT_NE(ReadBytes(other.path() + "/training/image_2/000000.png"),
            a.at("training/image_2/000000.png"));
}

// Writes 8 small frames with 64 threads under an address space limit just
// above the process's current size, so most thread stacks fail to map; 0
// when the dataset equals `expected` (Snapshot of the same run unlimited).
int WriteWithThreadsThatCannotStart(const std::string& out,
                                    const std::map<std::string, std::string>& expected) {
  GeneratorOptions options;
  options.scene.width = 64;
  options.scene.height = 32;
  const DatasetGenerator generator = MakeGenerator(options);
  long pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t bytes = static_cast<rlim_t>(pages) * sysconf(_SC_PAGESIZE) + (48 << 20);
  rlimit limit;
  limit.rlim_cur = limit.rlim_max = bytes;
  setrlimit(RLIMIT_AS, &limit);
  generator.WriteDataset(out, 8, 3, 64);
  return Snapshot(out) == expected ? 0 : 1;
}

TEST(DatasetGeneratorDeathTest, ThreadsThatCannotStartDoNotAbort) {
  TempDir reference("limit_reference");
  TempDir limited("limit_limited");
  GeneratorOptions options;
  options.scene.width = 64;
  options.scene.height = 32;
  MakeGenerator(options).WriteDataset(reference.path(), 8, 3, 1);
  const auto expected = Snapshot(reference.path());
  EXPECT_EXIT(std::_Exit(WriteWithThreadsThatCannotStart(limited.path(), expected)),
              ::testing::ExitedWithCode(0), "");
}

TEST(DatasetGenerator, FolderLoadsWithTheKittiReaders) {
  TempDir dir("reader");
  GeneratorOptions options;
  options.val_fraction = 0.25;
  const DatasetGenerator generator = MakeGenerator(options);
  generator.WriteDataset(dir.path(), 8, 5, 2);
  const kitti::Dataset dataset(dir.path());
  const std::vector<std::string> train = kitti::ReadImageSet(dataset.ImageSetPath("train"));
  const std::vector<std::string> val = kitti::ReadImageSet(dataset.ImageSetPath("val"));
  EXPECT_EQ(train.size(), 6u);
  EXPECT_EQ(val.size(), 2u);
  std::set<std::string> all(train.begin(), train.end());
  all.insert(val.begin(), val.end());
  EXPECT_EQ(all.size(), 8u);
  EXPECT_EQ(dataset.FrameIds(), std::vector<std::string>(all.begin(), all.end()));
  int num_cars = 0;
  for (const std::string& id : all) {
    const cv::Mat image = cv::imread(dataset.ImagePath(id), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(image.cols, 1242);
    ASSERT_EQ(image.rows, 375);
    ASSERT_EQ(image.type(), CV_8UC3);
    const kitti::Calib calib = kitti::ReadCalibFile(dataset.CalibPath(id));
    EXPECT_TRUE(calib.P2.isApprox(Camera::KittiDefault().projection()));
    for (const kitti::Object& o : kitti::ReadLabelFile(dataset.LabelPath(id))) {
      EXPECT_EQ(o.type, "Car");
      EXPECT_GE(o.box2d[0], 0.0);
      EXPECT_LE(o.box2d[2], 1241.0);
      EXPECT_LE(o.box2d[3], 374.0);
      EXPECT_GE(o.occlusion, 0);
      EXPECT_LE(o.occlusion, 3);
      EXPECT_GE(o.truncation, 0.0);
      EXPECT_LE(o.truncation, 1.0);
      ++num_cars;
    }
  }
  EXPECT_GT(num_cars, 8);
}

TEST(DatasetGenerator, GroundTruthAsResultsGivesAp100) {
  // The devkit samples at most one recall point per valid ground-truth box, so
  // AP R40 reaches 100 only with >= 40 boxes per difficulty: 60 frames give
  // that for easy (occlusion 0, truncation <= 0.15, height > 40 px) too.
  TempDir dir("eval");
  const DatasetGenerator generator = MakeGenerator();
  generator.WriteDataset(dir.path(), 60, 21, 2);
  const kitti::Dataset dataset(dir.path());
  std::vector<kitti::EvalFrame> frames;
  for (const std::string& id : dataset.FrameIds()) {
    kitti::EvalFrame frame;
    frame.id = id;
    frame.ground_truth = kitti::ReadLabelFile(dataset.LabelPath(id));
    frame.detections = frame.ground_truth;
    for (kitti::Object& d : frame.detections) d.score = 1.0;
    frames.push_back(frame);
  }
  const kitti::EvaluationResult result = kitti::Evaluate(frames, {});
  for (kitti::EvalMetric metric :
       {kitti::EvalMetric::kImage, kitti::EvalMetric::kBev, kitti::EvalMetric::k3d}) {
    const kitti::MetricResult& m = result.Get(kitti::EvalClass::kCar, metric);
    ASSERT_TRUE(m.evaluated) << kitti::EvalMetricName(metric);
    for (int d = 0; d < kitti::kNumDifficulties; ++d) {
      ASSERT_GE(m.curves[d].num_ground_truth, 40)
          << kitti::EvalMetricName(metric) << " " << kitti::DifficultyName(
                                                        static_cast<kitti::Difficulty>(d));
      EXPECT_DOUBLE_EQ(m.curves[d].ApR40(), 100.0) << kitti::EvalMetricName(metric);
      EXPECT_DOUBLE_EQ(m.curves[d].ApR11(), 100.0) << kitti::EvalMetricName(metric);
    }
  }
}

TEST(DatasetGenerator, ValSplitIsSpreadEvenly) {
  int val = 0;
  for (int i = 0; i < 100; ++i) val += IsValFrame(i, 0.2);
  EXPECT_EQ(val, 20);
  EXPECT_FALSE(IsValFrame(0, 0.0));
  EXPECT_TRUE(IsValFrame(0, 1.0));
}

TEST(DatasetGenerator, BadInputsAreRejectedWithClearErrors) {
  GeneratorOptions bad;
  bad.png_compression = 12;
  EXPECT_THROW(MakeGenerator(bad), std::invalid_argument);
  EXPECT_THROW(DatasetGenerator({}, CarDistribution::Default(), DefaultSynthCalib(), {}, {}),
               std::invalid_argument);
  try {
    LoadBackgrounds("/nonexistent/photos");
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/photos"), std::string::npos);
  }
  // A folder without images.
  TempDir empty("nophotos");
  EXPECT_THROW(LoadBackgrounds(empty.path()), std::runtime_error);
  // An image that does not decode.
  std::ofstream(empty.path() + "/broken.png") << "not a png";
  try {
    LoadBackgrounds(empty.path());
    FAIL() << "expected an exception";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.png"), std::string::npos) << e.what();
  }
  // Output under a file, not a folder.
  const DatasetGenerator generator = MakeGenerator();
  EXPECT_THROW(generator.WriteDataset(empty.path() + "/broken.png/out", 1, 1, 1),
               std::runtime_error);
}

TEST(DatasetGenerator, BackgroundPhotosAppearInTheSky) {
  TempDir dir("photos");
  cv::Mat photo(300, 400, CV_8UC3, cv::Scalar(0, 0, 255));  // pure red, BGR
  cv::imwrite(dir.path() + "/red.png", photo);
  const std::vector<cv::Mat> photos = LoadBackgrounds(dir.path());
  ASSERT_EQ(photos.size(), 1u);
  GeneratorOptions options;
  options.scene.max_noise_sigma = 0.0;
  options.scene.blur_probability = 0.0;
  const DatasetGenerator generator(Templates(), CarDistribution::Default(), DefaultSynthCalib(),
                                   photos, options);
  int with_photo = 0;
  SynthFrame frame;
  for (int i = 0; i < 6; ++i) {
    generator.Generate(3, i, &frame);
    if (frame.scene.background_index < 0) continue;
    ++with_photo;
    // Top row pixels not covered by geometry are the photo's red.
    for (int x = 0; x < frame.scene.width; ++x) {
      if (frame.render.buffers.instance_id[x] >= 0) continue;
      const cv::Vec3b c = frame.render.image.at<cv::Vec3b>(0, x);
      EXPECT_EQ(c, cv::Vec3b(0, 0, 255)) << "x = " << x;
      break;
    }
  }
  EXPECT_GT(with_photo, 0);
}

}  // namespace
}  // namespace keylift::synth
