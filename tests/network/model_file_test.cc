#include "network/model_file.h"

#include <gtest/gtest.h>
#include <torch/torch.h>
#include <unistd.h>

#include <filesystem>
#include <iostream>
#include <fstream>
#include <iterator>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "cad_models/template_library.h"
#include "network/config.h"
#include "network/detector.h"
#include "network/keylift_net.h"

namespace keylift::network {
namespace {

std::vector<CadTemplate> Templates() {
  std::vector<CadTemplate> templates;
  for (const cad::TemplateEntry& entry :
       cad::LoadTemplates(cad::DefaultTemplatesPath())) {
    templates.push_back(entry.cad);
  }
  return templates;
}

// A network small enough to build, save and run in well under a second.
NetworkConfig TinyConfig(int num_classes) {
  NetworkConfig c;
  c.input_width = 64;
  c.input_height = 64;
  c.num_geo_classes = num_classes;
  c.backbone.depth = 18;
  c.backbone.width = 0.125;
  c.backbone.fpn_channels = 16;
  c.rpn.pre_nms_topk_test = 50;
  c.rpn.post_nms_topk_test = 20;
  c.roi.box_pool = 4;
  c.roi.box_fc = 16;
  c.roi.head_pool = 4;
  c.roi.keypoint_convs = 1;
  c.roi.keypoint_channels = 8;
  c.roi.keypoint_fc = 16;
  c.roi.dims_convs = 1;
  c.roi.dims_channels = 8;
  c.roi.dims_fc = 16;
  c.roi.score_threshold = 0.0;  // an untrained net: keep every box
  c.roi.detections_per_image = 10;
  return c;
}

class ModelFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = std::filesystem::temp_directory_path() /
           ("keylift_model_file_" + std::to_string(::getpid()) + "_" +
            info->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    templates_ = Templates();
    config_ = TinyConfig(static_cast<int>(templates_.size()));
    torch::manual_seed(0);
    net_ = KeyliftNet(config_, templates_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string Path(const std::string& name) const {
    return (dir_ / name).string();
  }

  // LoadModelFile(path) must throw a std::runtime_error containing every
  // needle.
  void ExpectLoadError(const std::string& path,
                       const std::vector<std::string>& needles) {
    try {
      LoadModelFile(path);
      ADD_FAILURE() << "no error loading " << path;
    } catch (const std::runtime_error& e) {
      for (const std::string& needle : needles) {
        EXPECT_NE(std::string(e.what()).find(needle), std::string::npos)
            << "message '" << e.what() << "' lacks '" << needle << "'";
      }
    }
  }

  std::filesystem::path dir_;
  std::vector<CadTemplate> templates_;
  NetworkConfig config_;
  KeyliftNet net_{nullptr};
};

void ExpectSameTensors(
    const torch::OrderedDict<std::string, torch::Tensor>& a,
    const torch::OrderedDict<std::string, torch::Tensor>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (const auto& item : a) {
    const torch::Tensor* other = b.find(item.key());
    ASSERT_NE(other, nullptr) << item.key();
    EXPECT_TRUE(torch::equal(item.value(), *other)) << item.key();
  }
}

TEST_F(ModelFileTest, SaveThenLoadGivesTheSameNetwork) {
  const std::string path = Path("tiny.pt");
  SaveModelFile(path, net_, 42);
  EXPECT_FALSE(
      std::filesystem::exists(path + ".tmp." + std::to_string(::getpid())));
  torch::manual_seed(123);  // the loaded net's fresh initialisation differs
  LoadedModel loaded = LoadModelFile(path);
  EXPECT_EQ(loaded.iteration, 42);
  EXPECT_EQ(ConfigToJson(loaded.config), ConfigToJson(config_));
  ASSERT_EQ(loaded.templates.size(), templates_.size());
  for (size_t i = 0; i < templates_.size(); ++i) {
    EXPECT_EQ(loaded.templates[i].name, templates_[i].name);
    EXPECT_EQ(loaded.templates[i].mean_dims.AsHwl(),
              templates_[i].mean_dims.AsHwl());
    for (int k = 0; k < kNumKeypoints; ++k) {
      EXPECT_EQ(loaded.templates[i].keypoints[k], templates_[i].keypoints[k]);
    }
  }
  ExpectSameTensors(net_->named_parameters(), loaded.net->named_parameters());
  ExpectSameTensors(net_->named_buffers(), loaded.net->named_buffers());
  // A network initialised from another seed is different: the comparison
  // above is not vacuous.
  torch::manual_seed(1);
  KeyliftNet other(config_, templates_);
  EXPECT_FALSE(torch::equal(other->named_parameters()[0].value(),
                            net_->named_parameters()[0].value()));

  // Same outputs on a random image.
  net_->eval();
  loaded.net->eval();
  torch::manual_seed(2);
  const torch::Tensor image = torch::randn({1, 3, 64, 64});
  {
    torch::NoGradGuard no_grad;
    const std::vector<torch::Tensor> a = net_->backbone()->forward(image);
    const std::vector<torch::Tensor> b = loaded.net->backbone()->forward(image);
    ASSERT_EQ(a.size(), 5u);
    for (size_t i = 0; i < a.size(); ++i)
      EXPECT_TRUE(torch::equal(a[i], b[i])) << "P" << i + 2;
  }
  const std::vector<NetworkDetections> a = net_->Detect(image);
  const std::vector<NetworkDetections> b = loaded.net->Detect(image);
  ASSERT_EQ(a.size(), 1u);
  ASSERT_EQ(b.size(), 1u);
  ASSERT_GT(a[0].boxes.size(0), 0);
  EXPECT_TRUE(torch::equal(a[0].boxes, b[0].boxes));
  EXPECT_TRUE(torch::equal(a[0].scores, b[0].scores));
  EXPECT_TRUE(torch::equal(a[0].keypoints, b[0].keypoints));
  EXPECT_TRUE(torch::equal(a[0].visibility, b[0].visibility));
  EXPECT_TRUE(torch::equal(a[0].keypoint_sigma, b[0].keypoint_sigma));
  EXPECT_TRUE(torch::equal(a[0].orientation, b[0].orientation));
  EXPECT_TRUE(torch::equal(a[0].class_probs, b[0].class_probs));
  EXPECT_TRUE(torch::equal(a[0].dims, b[0].dims));
}

TEST_F(ModelFileTest, CheckpointKeepsTheOptimizerState) {
  torch::optim::Adam adam(net_->parameters(), torch::optim::AdamOptions(1e-3));
  // One step so that Adam has moments to save.
  torch::Tensor sum = torch::zeros({});
  for (const torch::Tensor& p : net_->parameters()) sum = sum + p.sum();
  sum.backward();
  adam.step();
  SaveModelFile(Path("checkpoint.pt"), net_, 7, &adam);
  SaveModelFile(Path("model.pt"), net_, 7);
  torch::optim::Adam restored(net_->parameters(),
                              torch::optim::AdamOptions(1e-3));
  EXPECT_TRUE(LoadOptimizerState(Path("checkpoint.pt"), &restored));
  EXPECT_FALSE(LoadOptimizerState(Path("model.pt"), &restored));
  EXPECT_EQ(LoadModelFile(Path("checkpoint.pt")).iteration, 7);
}

TEST_F(ModelFileTest, TruncatedAndGarbageFilesAreClearErrors) {
  const std::string good = Path("good.pt");
  SaveModelFile(good, net_, 0);
  std::ifstream in(good, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)),
                          std::istreambuf_iterator<char>());
  ASSERT_GT(bytes.size(), 1000u);
  const std::string half = Path("half.pt");
  std::ofstream(half, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  ExpectLoadError(half, {half});

  const std::string garbage = Path("garbage.pt");
  {
    std::mt19937 rng(1);
    std::string random(bytes.size(), '\0');
    for (char& c : random) c = static_cast<char>(rng() & 0xff);
    std::ofstream(garbage, std::ios::binary) << random;
  }
  ExpectLoadError(garbage, {garbage});

  const std::string empty = Path("empty.pt");
  std::ofstream(empty, std::ios::binary).close();
  ExpectLoadError(empty, {empty});

  const std::string missing = Path("does_not_exist.pt");
  ExpectLoadError(missing, {missing, "does not exist"});
  ExpectLoadError(dir_.string(), {dir_.string()});  // a folder
}

TEST_F(ModelFileTest, AnotherFormatVersionIsRejectedNamingBoth) {
  const std::string path = Path("old.pt");
  {
    torch::serialize::OutputArchive archive;
    archive.write("format", c10::IValue(std::string("keylift-model-0")));
    archive.write("config", c10::IValue(ConfigToJson(config_)));
    archive.write("templates", c10::IValue(TemplatesToJson(templates_)));
    archive.write("iteration", c10::IValue(int64_t{3}));
    torch::serialize::OutputArchive weights;
    net_->save(weights);
    archive.write("model", weights);
    archive.save_to(path);
  }
  ExpectLoadError(path, {path, "keylift-model-0", kModelFormat});

  // A torch archive without the keylift entries.
  const std::string foreign = Path("foreign.pt");
  {
    torch::serialize::OutputArchive archive;
    archive.write("weights", torch::ones({3}));
    archive.save_to(foreign);
  }
  ExpectLoadError(foreign, {foreign, "format"});
  // The right version without a config.
  const std::string no_config = Path("no_config.pt");
  {
    torch::serialize::OutputArchive archive;
    archive.write("format", c10::IValue(std::string(kModelFormat)));
    archive.save_to(no_config);
  }
  ExpectLoadError(no_config, {no_config, "config"});
}

// The calibration travels in the model file: none until written, the same
// network with it, and the Detector uses it unless the options say otherwise.
TEST_F(ModelFileTest, CalibrationIsStoredAndTheDetectorUsesIt) {
  const std::string plain = Path("plain.pt"), calibrated = Path("calibrated.pt");
  SaveModelFile(plain, net_, 11);
  EXPECT_FALSE(LoadModelFile(plain).calibration.has_value());
  {
    const Detector detector(plain);
    EXPECT_FALSE(detector.calibration().has_value());
    EXPECT_EQ(detector.covariance_dims_sigmas(), Eigen::Vector3d::Zero());
    EXPECT_EQ(detector.covariance_shift_sigmas(), Eigen::Vector2d::Zero());
  }
  CovarianceCalibration c;
  c.dims_sigmas = Eigen::Vector3d(0.06, 0.07, 0.1);
  c.shift_sigmas = Eigen::Vector2d(0.4, 0.2);
  c.source = "test";
  c.frames = 3;
  WriteCalibratedModel(plain, c, calibrated);
  const LoadedModel loaded = LoadModelFile(calibrated);
  ASSERT_TRUE(loaded.calibration.has_value());
  EXPECT_EQ(loaded.calibration->dims_sigmas, c.dims_sigmas);
  EXPECT_EQ(loaded.calibration->shift_sigmas, c.shift_sigmas);
  EXPECT_EQ(loaded.calibration->source, "test");
  EXPECT_EQ(loaded.iteration, 11);
  ExpectSameTensors(net_->named_parameters(), loaded.net->named_parameters());
  {
    const Detector detector(calibrated);
    EXPECT_EQ(detector.covariance_dims_sigmas(), c.dims_sigmas);
    EXPECT_EQ(detector.covariance_shift_sigmas(), c.shift_sigmas);
    DetectorOptions options;
    options.covariance_shift_sigmas = Eigen::Vector2d::Zero();
    const Detector overridden(calibrated, options);
    EXPECT_EQ(overridden.covariance_dims_sigmas(), c.dims_sigmas);
    EXPECT_EQ(overridden.covariance_shift_sigmas(), Eigen::Vector2d::Zero());
  }
  // Rewriting in place replaces the calibration.
  c.dims_sigmas(0) = 0.2;
  WriteCalibratedModel(calibrated, c, calibrated);
  EXPECT_EQ(LoadModelFile(calibrated).calibration->dims_sigmas(0), 0.2);
  // A malformed calibration entry is an error naming the file.
  const std::string bad = Path("bad_calibration.pt");
  {
    torch::serialize::OutputArchive archive;
    archive.write("format", c10::IValue(std::string(kModelFormat)));
    archive.write("config", c10::IValue(ConfigToJson(config_)));
    archive.write("templates", c10::IValue(TemplatesToJson(templates_)));
    archive.write("calibration", c10::IValue(std::string("{\"dims_sigmas\": [0.1]}")));
    torch::serialize::OutputArchive weights;
    net_->save(weights);
    archive.write("model", weights);
    archive.save_to(bad);
  }
  ExpectLoadError(bad, {bad, "bad covariance calibration", "dims_sigmas"});
  c.shift_sigmas(1) = std::nan("");
  EXPECT_THROW(SaveModelFile(Path("nan.pt"), net_, 0, nullptr, &c), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(Path("nan.pt")));
}

// fuzz/fuzz_model_file's findings, two 6.9 KB mutations of a real model file.
// On the first, libtorch's unpickler throws std::out_of_range ("Argument
// passed to at() was not in the map"), which escaped LoadModelFile (it caught
// only c10::Error) and ended the process. On the second, libtorch's
// TorchScript type parser dies of SIGSEGV. Both now fail the zip CRC check
// before libtorch parses anything, with an error naming the file and the entry.
TEST(ModelFileFuzzFindings, CorruptedFilesThatCrashedLibtorchAreClearErrors) {
  for (const char* name : {"unpickler_out_of_range.pt", "type_parser_segv.pt"}) {
    const std::string path = std::string(KEYLIFT_TEST_SOURCE_DIR) + "/tests/data/model/" + name;
    ASSERT_TRUE(std::filesystem::exists(path)) << path;
    try {
      LoadModelFile(path);
      ADD_FAILURE() << "loaded " << path;
    } catch (const std::runtime_error& e) {
      const std::string message = e.what();
      EXPECT_NE(message.find(path), std::string::npos) << message;
      EXPECT_NE(message.find("not a readable model file"), std::string::npos) << message;
      std::cout << message << "\n";
    }
  }
}

TEST(TemplatesJson, RoundTripAndErrors) {
  const std::vector<CadTemplate> templates = Templates();
  const std::vector<CadTemplate> back =
      TemplatesFromJson(TemplatesToJson(templates), "t.json");
  ASSERT_EQ(back.size(), templates.size());
  for (size_t i = 0; i < templates.size(); ++i) {
    EXPECT_EQ(back[i].name, templates[i].name);
    for (int k = 0; k < kNumKeypoints; ++k)
      EXPECT_EQ(back[i].keypoints[k], templates[i].keypoints[k]);
  }
  for (
      const std::string& bad :
      {std::string("not json"), std::string(R"([{"name": "x"}])"),
       std::string(
           R"([{"name": "x", "mean_dims_hwl": [1, 1, 1], "keypoints": [[0, 0, 0]]}])")}) {
    try {
      TemplatesFromJson(bad, "t.json");
      ADD_FAILURE() << "no error for " << bad;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("t.json"), std::string::npos)
          << e.what();
    }
  }
}

}  // namespace
}  // namespace keylift::network
