#include "network/config.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace keylift::network {
namespace {

std::string SourceDir() {
  const char* dir = std::getenv("KEYLIFT_SOURCE_DIR");
  return dir ? dir : KEYLIFT_TEST_SOURCE_DIR;
}

// Expects ParseConfigJson(text) to throw a std::runtime_error whose message
// contains every needle (the key, and the path).
void ExpectError(const std::string& text,
                 const std::vector<std::string>& needles) {
  try {
    ParseConfigJson(text, "tiny.json");
    ADD_FAILURE() << "no error for " << text;
  } catch (const std::runtime_error& e) {
    const std::string message = e.what();
    for (const std::string& needle : needles) {
      EXPECT_NE(message.find(needle), std::string::npos)
          << "message '" << message << "' lacks '" << needle << "' (input "
          << text << ")";
    }
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a std::runtime_error: " << e.what() << " (input "
                  << text << ")";
  }
}

// Every field away from its default, so that a field the parser skipped or
// wrote under another name shows up in the round trip.
NetworkConfig NonDefaultConfig() {
  NetworkConfig c;
  c.input_width = 320;
  c.input_height = 96;
  c.num_geo_classes = 3;
  c.backbone = {34, 0.75, "batch", 4, 32};
  c.rpn.anchor_sizes = {8, 24, 48, 96, 192};
  c.rpn.aspect_ratios = {0.25, 1.5};
  c.rpn.head_channels = 16;
  c.rpn.pre_nms_topk_train = 111;
  c.rpn.post_nms_topk_train = 55;
  c.rpn.pre_nms_topk_test = 77;
  c.rpn.post_nms_topk_test = 33;
  c.rpn.nms_threshold = 0.65;
  c.rpn.min_box_size = 3.5;
  c.rpn.batch_size_per_image = 128;
  c.rpn.positive_fraction = 0.4;
  c.rpn.fg_iou = 0.6;
  c.rpn.bg_iou = 0.2;
  c.roi.batch_size_per_image = 64;
  c.roi.positive_fraction = 0.3;
  c.roi.fg_iou = 0.55;
  c.roi.box_pool = 5;
  c.roi.box_fc = 100;
  c.roi.head_pool = 10;
  c.roi.sampling_ratio = 3;
  c.roi.keypoint_convs = 2;
  c.roi.keypoint_channels = 24;
  c.roi.keypoint_fc = 200;
  c.roi.dims_convs = 1;
  c.roi.dims_channels = 12;
  c.roi.dims_fc = 90;
  c.roi.dims_geometry = true;
  c.roi.max_head_rois_per_image = 9;
  c.roi.score_threshold = 0.2;
  c.roi.nms_threshold = 0.45;
  c.roi.detections_per_image = 21;
  c.loss = {0.1, 0.2, 0.3, 0.4, 0.5, 0.011, 0.6, 0.7, 0.8, 0.9, 1.1, 1.2, 1.3, 0.25, 0.75, "fit"};
  c.train.images_per_batch = 3;
  c.train.learning_rate = 3e-4;
  c.train.weight_decay = 0.0;
  c.train.grad_clip_norm = 5.5;
  c.train.seed = 12345678901234ull;
  c.train.stages = {{"only", 17, {"rpn", "consistency"}, 2.5e-5, 0.5, 0.0}, {"empty", 0, {}}};
  c.train.micro_batches = 3;
  c.train.log_every = 3;
  c.train.checkpoint_every = 4;
  c.train.val_every = 5;
  c.train.val_frames = 0;
  c.train.synth_seed = 77;
  c.train.flip_probability = 0.25;
  return c;
}

TEST(NetworkConfig, JsonRoundTrip) {
  const NetworkConfig original = NonDefaultConfig();
  original.Check();
  const std::string json = ConfigToJson(original);
  const NetworkConfig parsed = ParseConfigJson(json, "round_trip.json");
  EXPECT_EQ(ConfigToJson(parsed), json);
  // The JSON differs from the default's, and spot checks of what came back.
  EXPECT_NE(json, ConfigToJson(NetworkConfig()));
  EXPECT_EQ(parsed.backbone.depth, 34);
  EXPECT_EQ(parsed.backbone.norm, "batch");
  EXPECT_TRUE(parsed.roi.dims_geometry);
  EXPECT_EQ(parsed.rpn.aspect_ratios, (std::vector<double>{0.25, 1.5}));
  EXPECT_EQ(parsed.loss.keypoint_beta, 0.011);
  EXPECT_EQ(parsed.loss.consistency_beta, 1.3);
  EXPECT_EQ(parsed.loss.consistency_dims_grad, 0.25);
  EXPECT_EQ(parsed.train.stages.at(0).consistency_dims_grad, 0.5);
  EXPECT_EQ(parsed.train.stages.at(1).consistency_dims_grad, -1.0);
  EXPECT_EQ(parsed.loss.consistency_box_weight, 0.75);
  EXPECT_EQ(parsed.loss.consistency_lift, "fit");
  EXPECT_EQ(parsed.train.stages.at(0).consistency_box_weight, 0.0);
  EXPECT_EQ(parsed.train.stages.at(1).consistency_box_weight, -1.0);
  EXPECT_EQ(parsed.train.seed, 12345678901234ull);
  ASSERT_EQ(parsed.train.stages.size(), 2u);
  EXPECT_EQ(parsed.train.stages[0].name, "only");
  EXPECT_EQ(parsed.train.stages[0].iterations, 17);
  EXPECT_EQ(parsed.train.stages[0].losses,
            (std::vector<std::string>{"rpn", "consistency"}));
  EXPECT_TRUE(parsed.train.stages[1].losses.empty());
  EXPECT_EQ(parsed.train.stages[0].learning_rate, 2.5e-5);
  EXPECT_EQ(parsed.train.stages[1].learning_rate, 0.0);  // train.learning_rate
  EXPECT_EQ(parsed.train.micro_batches, 3);
  EXPECT_EQ(parsed.train.TotalIterations(), 17);
  // The default config round-trips too.
  EXPECT_EQ(
      ConfigToJson(ParseConfigJson(ConfigToJson(NetworkConfig()), "d.json")),
      ConfigToJson(NetworkConfig()));
}

TEST(NetworkConfig, FileRoundTrip) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() /
      ("keylift_network_config_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "config.json").string();
  WriteConfigFile(path, NonDefaultConfig());
  EXPECT_EQ(ConfigToJson(ReadConfigFile(path)),
            ConfigToJson(NonDefaultConfig()));
  std::filesystem::remove_all(dir);
  try {
    ReadConfigFile(path);
    ADD_FAILURE() << "no error for a missing file";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("config.json"), std::string::npos)
        << e.what();
  }
}

TEST(NetworkConfig, MissingKeysKeepTheirDefaults) {
  const NetworkConfig empty = ParseConfigJson("{}", "empty.json");
  EXPECT_EQ(ConfigToJson(empty), ConfigToJson(NetworkConfig()));
  const NetworkConfig partial = ParseConfigJson(
      R"({"backbone": {"depth": 34}, "roi": {"box_pool": 5}, "train": {"stages": [{"name": "a", "iterations": 5}]}})",
      "partial.json");
  NetworkConfig expected;
  expected.backbone.depth = 34;
  expected.roi.box_pool = 5;
  expected.train.stages = {{"a", 5, {}}};
  EXPECT_EQ(ConfigToJson(partial), ConfigToJson(expected));
  EXPECT_EQ(partial.backbone.width, BackboneConfig().width);
  EXPECT_EQ(partial.input_width, NetworkConfig().input_width);
}

TEST(NetworkConfig, BadInputNamesTheKey) {
  ExpectError(R"({"backbone": {"dept": 18}})",
              {"tiny.json", "backbone.dept", "unknown"});
  ExpectError(R"({"colour": 1})", {"tiny.json", "colour"});
  ExpectError(R"({"train": {"stages": [{"name": "a", "iteration": 5}]}})",
              {"tiny.json", "train.stages[0].iteration"});
  ExpectError(R"({"input_width": "640"})", {"tiny.json", "input_width"});
  ExpectError(R"({"input_width": 640.5})", {"tiny.json", "input_width"});
  ExpectError(R"({"backbone": {"width": "wide"}})",
              {"tiny.json", "backbone.width"});
  ExpectError(R"({"backbone": 18})", {"tiny.json", "backbone"});
  ExpectError(R"({"rpn": {"anchor_sizes": [16, "32", 64, 128, 256]}})",
              {"tiny.json", "rpn.anchor_sizes"});
  ExpectError(R"({"train": {"seed": -1}})", {"tiny.json", "train.seed"});
  ExpectError(R"({"input_width": 100})", {"tiny.json", "input_width", "100"});
  ExpectError(R"({"backbone": {"depth": 19}})",
              {"tiny.json", "backbone.depth", "19"});
  ExpectError(R"({"backbone": {"norm": "layer"}})",
              {"tiny.json", "backbone.norm", "layer"});
  ExpectError(R"({"rpn": {"anchor_sizes": [16, 32]}})",
              {"tiny.json", "rpn.anchor_sizes"});
  ExpectError(
      R"({"train": {"stages": [{"name": "warm", "iterations": 5, "losses": ["rpn", "colour"]}]}})",
      {"tiny.json", "train.stages[warm].losses", "colour"});
  ExpectError(R"({"train": {"stages": [{"name": "fine", "iterations": 5, "losses": [], "learning_rate": -1}]}})",
              {"tiny.json", "train.stages[fine].learning_rate", "-1"});
  ExpectError(R"({"train": {"micro_batches": 0}})", {"tiny.json", "train.micro_batches", "0"});
  ExpectError(R"({"train": {"stages": [{"name": "dims", "iterations": 5, "losses": [], "consistency_dims_grad": 2}]}})",
              {"tiny.json", "train.stages[dims].consistency_dims_grad", "2"});
  ExpectError(R"({"loss": {"consistency_box_weight": -0.5}})", {"tiny.json", "loss.consistency_box_weight", "-0.5"});
  ExpectError(R"({"loss": {"consistency_dims_grad": 1.5}})", {"tiny.json", "loss.consistency_dims_grad", "1.5"});
  ExpectError(R"({"roi": {"dims_geometry": 1}})", {"tiny.json", "roi.dims_geometry", "true or false"});
  ExpectError(R"({"input_width": 640,)", {"tiny.json", "JSON"});
  ExpectError("[1, 2]", {"tiny.json"});
}

// 70,000 levels of nesting (issue 12's crash in the other JSON readers):
// one clear error, no stack overflow.
TEST(NetworkConfig, DeepNestingIsAnErrorNotACrash) {
  const std::string deep = "{\"input_width\": " + std::string(70000, '[') + std::string(70000, ']') + "}";
  ExpectError(deep, {"tiny.json", "nested deeper than 64"});
}

TEST(NetworkConfig, ShippedSmallConfigParses) {
  const std::string path = SourceDir() + "/models/keylift_small.json";
  if (!std::filesystem::exists(path))
    GTEST_SKIP() << path << " is not in this tree";
  const NetworkConfig config = ReadConfigFile(path);
  EXPECT_NO_THROW(config.Check());
  EXPECT_GT(config.train.TotalIterations(), 0);
  EXPECT_EQ(config.input_width % 32, 0);
}

}  // namespace
}  // namespace keylift::network

namespace keylift::network {
namespace {

// The ImageNet backbone's settings: read, written, and refused when wrong.
TEST(NetworkConfig, BackboneImportAndPreprocessSettings) {
  const NetworkConfig parsed = ParseConfigJson(
      R"({"preprocess": {"channel_order": "bgr", "divisor": 1, "mean": [103.939, 116.779, 123.68], "std": [1, 1, 1]},
          "backbone": {"depth": 50, "width": 1, "norm": "frozen_batch", "norm_eps": 0.001, "variant": "msra",
                       "freeze_at": 4, "last_stage": 4},
          "train": {"photometric": {"probability": 0.8, "jpeg_quality_min": 40}}})",
      "r50.json");
  parsed.Check();
  EXPECT_EQ(parsed.preprocess.channel_order, "bgr");
  EXPECT_EQ(parsed.preprocess.mean, (std::vector<double>{103.939, 116.779, 123.68}));
  EXPECT_EQ(parsed.backbone.variant, "msra");
  EXPECT_EQ(parsed.backbone.freeze_at, 4);
  EXPECT_EQ(parsed.backbone.last_stage, 4);
  EXPECT_EQ(parsed.backbone.norm_eps, 0.001);
  EXPECT_EQ(parsed.train.photometric.probability, 0.8);
  EXPECT_EQ(ConfigToJson(ParseConfigJson(ConfigToJson(parsed), "again.json")), ConfigToJson(parsed));
  // A model file written before these settings existed reads as torchvision's convention.
  const NetworkConfig old = ParseConfigJson(R"({"backbone": {"depth": 18}})", "old.json");
  EXPECT_EQ(old.preprocess.channel_order, "rgb");
  EXPECT_EQ(old.preprocess.divisor, 255.0);
  EXPECT_EQ(old.backbone.variant, "torchvision");
  EXPECT_EQ(old.backbone.last_stage, 5);
  EXPECT_EQ(old.train.photometric.probability, 0.0);
  ExpectError(R"({"preprocess": {"channel_order": "grb"}})", {"tiny.json", "preprocess.channel_order", "grb"});
  ExpectError(R"({"preprocess": {"mean": [1, 2]}})", {"tiny.json", "preprocess.mean"});
  ExpectError(R"({"preprocess": {"std": [1, 0, 1]}})", {"tiny.json", "preprocess.std[] = 0.000000"});
  ExpectError(R"({"preprocess": {"divisor": 0}})", {"tiny.json", "preprocess.divisor = 0.000000"});
  ExpectError(R"({"backbone": {"variant": "caffe"}})", {"tiny.json", "backbone.variant", "caffe"});
  ExpectError(R"({"backbone": {"last_stage": 3}})", {"tiny.json", "backbone.last_stage", "3"});
  ExpectError(R"({"backbone": {"last_stage": 4, "freeze_at": 5}})", {"tiny.json", "backbone.freeze_at", "5"});
  ExpectError(R"({"backbone": {"norm_eps": 0}})", {"tiny.json", "backbone.norm_eps = 0.000000"});
  ExpectError(R"({"backbone": {"norm": "batch", "freeze_at": 2}})",
              {"tiny.json", "backbone.freeze_at = 2 with backbone.norm = batch"});
  ExpectError(R"({"backbone": {"depth": 18, "variant": "msra"}})", {"tiny.json", "msra", "depth 18"});
  ExpectError(R"({"train": {"photometric": {"blur_probability": 1.5}}})",
              {"tiny.json", "train.photometric.blur_probability", "1.5"});
  ExpectError(R"({"train": {"photometric": {"jpeg_quality_min": 0}}})",
              {"tiny.json", "train.photometric.jpeg_quality_min", "0"});
}

}  // namespace
}  // namespace keylift::network
