// The network can fit a handful of frames (issue: "4 synthetic frames fitted
// until the mean keypoint error is below 2 px and the 2D AP above 90"): the
// whole training path (data loading, RPN, RoI heads, losses, optimiser,
// checkpoint, Detector, evaluation) must work for that to pass. Also the
// determinism and resume contract of keylift train.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "kitti/box_overlap.h"
#include "kitti/calib.h"
#include "kitti/dataset.h"
#include "kitti/label.h"

#include "cad_models/template_library.h"
#include "network/config.h"
#include "network/data.h"
#include "network/detector.h"
#include "network/validation.h"
#include "network/keylift_net.h"
#include "network/model_file.h"
#include "network/roi_heads.h"
#include "network/trainer.h"
#include "solver/geometry.h"
#include "synth/dataset_generator.h"
#include "util/statistics.h"
#include "tests/synth/synth_test_util.h"

namespace keylift::network {
namespace {

using synth::testing::TempDir;
using synth::testing::Templates;

// `frames` synthetic frames rendered directly at width x height (the KITTI
// camera scaled to that size), so the network sees them without resizing.
void WriteFrames(const std::string& dir, int frames, int width, int height, uint64_t seed) {
  const Camera kitti = Camera::KittiDefault();
  const Eigen::Matrix<double, 3, 4> p2 =
      ScaleProjection(kitti.projection(), width / 1242.0, height / 375.0);
  synth::GeneratorOptions options;
  options.scene.width = width;
  options.scene.height = height;
  options.scene.max_cars = 4;
  options.scene.blur_probability = 0.0;
  options.val_fraction = 0.0;
  const synth::DatasetGenerator generator(Templates(), synth::CarDistribution::Default(),
                                          synth::SynthCalibFromP2(p2), {}, options);
  generator.WriteDataset(dir, frames, seed, 1);
}

// 2D AP at `iou` over every labelled car of the frames (all-point
// interpolated area under the precision-recall curve, detections matched
// greedily by score). The official KITTI AP is not usable on 4 frames: its
// 40 recall steps need >= 40 valid ground-truth boxes of a difficulty (with
// N of them it cannot exceed (N - 1) / 40), and only a few synthetic cars
// pass its 25 px minimum height at this resolution. Slivers (boxes narrower
// than 4 px: a car of which two pixel columns show) are ignored as KITTI
// ignores boxes below its minimum size: a detection on one is neither a true
// nor a false positive.
double AllCarsAp2d(const std::string& model, const std::string& root, double iou) {
  DetectorOptions by_class;  // Detect() returns its detections in class-score order
  by_class.score_mode = "class";
  const Detector detector(model, by_class);
  std::vector<std::pair<double, bool>> scored;  // (score, true positive)
  int num_gt = 0;
  for (const std::string& id : kitti::Dataset(root).IdsIn("label_2")) {
    const kitti::Dataset dataset(root);
    const std::vector<kitti::Object> gt = kitti::ReadLabelFile(dataset.LabelPath(id));
    auto sliver = [](const kitti::Object& o) { return o.box2d(2) - o.box2d(0) < 4.0; };
    num_gt += static_cast<int>(std::count_if(gt.begin(), gt.end(), [&](const auto& o) { return !sliver(o); }));
    const cv::Mat image = cv::imread(dataset.ImagePath(id), cv::IMREAD_COLOR);
    const std::vector<Detection> detections =
        detector.Detect(image, kitti::ReadCalibFile(dataset.CalibPath(id)).camera2());
    std::vector<bool> taken(gt.size(), false);
    for (const Detection& d : detections) {  // by decreasing score
      int best = -1;
      double best_iou = iou;
      for (size_t g = 0; g < gt.size(); ++g) {
        if (taken[g]) continue;
        const double o = kitti::ImageBoxOverlap(gt[g].box2d, d.box2d);
        if (o >= best_iou) {
          best_iou = o;
          best = static_cast<int>(g);
        }
      }
      if (best >= 0) taken[best] = true;
      if (best >= 0 && sliver(gt[best])) continue;  // ignored
      scored.emplace_back(d.score, best >= 0);
    }
    for (size_t g = 0; g < gt.size(); ++g) {
      if (!taken[g] && !sliver(gt[g])) std::cout << "missed car " << id << " " << gt[g].box2d.transpose() << "\n";
    }
  }
  std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<double> precision, recall;
  int tp = 0;
  for (size_t i = 0; i < scored.size(); ++i) {
    tp += scored[i].second;
    precision.push_back(static_cast<double>(tp) / (i + 1));
    recall.push_back(static_cast<double>(tp) / std::max(1, num_gt));
  }
  double ap = 0.0, previous_recall = 0.0;
  for (size_t i = 0; i < scored.size(); ++i) {
    const double best_precision = *std::max_element(precision.begin() + i, precision.end());
    ap += (recall[i] - previous_recall) * best_precision;
    previous_recall = recall[i];
  }
  return 100.0 * ap;
}

NetworkConfig TinyConfig(int width, int height) {
  NetworkConfig config;
  config.input_width = width;
  config.input_height = height;
  config.backbone.width = 0.25;
  config.backbone.fpn_channels = 32;
  config.rpn.pre_nms_topk_train = 300;
  config.rpn.post_nms_topk_train = 100;
  config.rpn.batch_size_per_image = 128;
  config.roi.batch_size_per_image = 64;
  config.roi.keypoint_channels = 32;
  config.roi.keypoint_convs = 2;
  config.roi.keypoint_fc = 256;
  config.roi.dims_channels = 32;
  config.roi.dims_fc = 128;
  config.roi.box_fc = 128;
  config.train.images_per_batch = 2;
  config.train.learning_rate = 1e-3;
  config.train.weight_decay = 0.0;
  config.train.flip_probability = 0.0;
  config.train.log_every = 50;
  config.train.checkpoint_every = 100000;
  return config;
}

// The shipped model in the source tree (KEYLIFT_SOURCE_DIR).
std::string ShippedModelPath() {
  const char* source_dir = std::getenv("KEYLIFT_SOURCE_DIR");
  if (source_dir == nullptr) throw std::runtime_error("KEYLIFT_SOURCE_DIR is not set");
  return std::string(source_dir) + "/models/keylift_small.pt";
}

// The smallest predicted sigma of the keypoints a detection's geometry used
// (the detector's min_sigma).
double SmallestUsedSigma(const Detection& d) {
  double smallest = 1e30;
  for (int j = 0; j < kNumKeypoints; ++j) {
    if (d.keypoint_used[j]) smallest = std::min(smallest, d.keypoint_sigma_px[j]);
  }
  return smallest;
}

// loss.consistency_dims_grad scales only what the consistency loss sends into
// the dimension head: same loss value, same keypoint-head gradient, and a
// dims-head gradient of exactly zero at 0 and non-zero at 1.
// The shipped model (its keypoints lift, a random network's do not) and two
// synthetic frames at its input size.
struct ShippedSetup {
  LoadedModel shipped;
  torch::Tensor images;
  std::vector<ImageTargets> targets;
  ShippedSetup() {
    shipped = LoadModelFile(ShippedModelPath());
    const int width = shipped.config.input_width, height = shipped.config.input_height;
    const std::unique_ptr<SampleSource> source = MakeSynthSource(Templates(), 5, 6, width, height);
    std::vector<TrainingSample> samples;
    for (int64_t i = 0; i < source->size() && samples.size() < 2; ++i) {
      TrainingSample s = source->Get(i);
      if (!s.cars.empty()) samples.push_back(std::move(s));
    }
    if (samples.size() != 2) throw std::runtime_error("no two frames with cars");
    const torch::Device cpu(torch::kCPU);
    images = MakeImageBatch(samples, shipped.config.preprocess, cpu);
    for (const TrainingSample& s : samples) targets.push_back(MakeImageTargets(s, cpu));
  }
  // A network with the shipped weights and `config`'s loss settings.
  KeyliftNet Net(const NetworkConfig& config) const {
    KeyliftNet net(config, shipped.templates);
    torch::NoGradGuard no_grad;
    const auto from = shipped.net->named_parameters();
    for (auto& p : net->named_parameters()) p.value().copy_(from[p.key()]);
    const auto buffers = shipped.net->named_buffers();
    for (auto& b : net->named_buffers()) b.value().copy_(buffers[b.key()]);
    net->train();
    return net;
  }
};

// loss.consistency_box_weight scales the box residuals inside the consistency
// loss: a smaller weight gives a smaller loss (same keypoint terms, smaller
// box terms), 0 leaves the box out (the mean is then over the keypoint terms
// alone, another value again), and an explicit LossConfig passed to Losses
// overrides the network's own (the trainer's path).
TEST(KeyliftNetTest, ConsistencyBoxWeightScalesTheBoxTerm) {
  const ShippedSetup setup;
  auto loss = [&](double box_weight) {
    NetworkConfig config = setup.shipped.config;
    config.loss.consistency_box_weight = box_weight;
    KeyliftNet net = setup.Net(config);
    torch::manual_seed(11);
    return net->Losses(setup.images, setup.targets, {"consistency"}).at("consistency").item<double>();
  };
  const double with_box = loss(1.0), half = loss(0.5), without_box = loss(0.0);
  ASSERT_GT(without_box, 0.0);
  EXPECT_LT(half, with_box);
  EXPECT_NE(without_box, with_box);
  EXPECT_NE(without_box, half);
  // An explicit weight overrides the network's own (the trainer's path).
  LossConfig weights = setup.shipped.config.loss;
  weights.consistency_box_weight = 0.0;
  KeyliftNet net = setup.Net(setup.shipped.config);
  torch::manual_seed(11);
  EXPECT_EQ(net->Losses(setup.images, setup.targets, {"consistency"}, weights).at("consistency").item<double>(),
            without_box);
}

// loss.consistency_lift = "fit" scores the lift refitted to every visible
// keypoint: on the shipped model's predictions that pose reprojects closer to
// the ground truth than the one-pair lift (a lower loss), and its gradient
// reaches the keypoint head, finite and different from the pair's.
TEST(KeyliftNetTest, ConsistencyLiftFitScoresTheRefittedPose) {
  const ShippedSetup setup;
  auto run = [&](const std::string& lift, std::vector<torch::Tensor>* keypoint_grads) {
    NetworkConfig config = setup.shipped.config;
    config.loss.consistency_lift = lift;
    KeyliftNet net = setup.Net(config);
    torch::manual_seed(11);
    const torch::Tensor loss = net->Losses(setup.images, setup.targets, {"consistency"}).at("consistency");
    loss.backward();
    for (const auto& p : net->named_parameters()) {
      if (p.key().rfind("keypoint_head.", 0) == 0 && p.value().grad().defined()) {
        keypoint_grads->push_back(p.value().grad().clone());
      }
    }
    return loss.item<double>();
  };
  std::vector<torch::Tensor> pair_grads, fit_grads;
  const double pair = run("pair", &pair_grads), fit = run("fit", &fit_grads);
  ASSERT_GT(pair, 0.0) << "no lifted instance: the test compares nothing";
  EXPECT_TRUE(std::isfinite(fit));
  EXPECT_LT(fit, pair);
  ASSERT_EQ(fit_grads.size(), pair_grads.size());
  ASSERT_FALSE(fit_grads.empty());
  double total = 0.0;
  bool differs = false;
  for (size_t i = 0; i < fit_grads.size(); ++i) {
    ASSERT_TRUE(torch::isfinite(fit_grads[i]).all().item<bool>()) << i;
    total += fit_grads[i].abs().sum().item<double>();
    differs = differs || !torch::allclose(fit_grads[i], pair_grads[i], 1e-3, 1e-8);
  }
  EXPECT_GT(total, 0.0);
  EXPECT_TRUE(differs);
  NetworkConfig bad = setup.shipped.config;
  bad.loss.consistency_lift = "tallest";
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

TEST(KeyliftNetTest, ConsistencyDimsGradScalesOnlyTheDimsHeadGradient) {
  const ShippedSetup setup;
  const LoadedModel& shipped = setup.shipped;
  const torch::Tensor& images = setup.images;
  const std::vector<ImageTargets>& targets = setup.targets;

  struct Outcome {
    double loss = 0.0, dims_grad = 0.0;
    std::vector<torch::Tensor> keypoint_grads;
  };
  auto run = [&](double scale) {
    NetworkConfig config = shipped.config;
    config.loss.consistency_dims_grad = scale;
    KeyliftNet net = setup.Net(config);
    torch::manual_seed(11);  // the same RoI sampling in every run
    const torch::Tensor loss = net->Losses(images, targets, {"consistency"}).at("consistency");
    loss.backward();
    Outcome out;
    out.loss = loss.item<double>();
    for (const auto& p : net->named_parameters()) {
      if (!p.value().grad().defined()) continue;
      if (p.key().rfind("dims_head.", 0) == 0) out.dims_grad += p.value().grad().abs().sum().item<double>();
      if (p.key().rfind("keypoint_head.", 0) == 0) out.keypoint_grads.push_back(p.value().grad().clone());
    }
    return out;
  };
  const Outcome paper = run(1.0), detached = run(0.0), half = run(0.5);
  ASSERT_GT(paper.loss, 0.0) << "no lifted instance: the test compares nothing";
  EXPECT_EQ(detached.loss, paper.loss);
  EXPECT_GT(paper.dims_grad, 0.0);
  EXPECT_EQ(detached.dims_grad, 0.0);
  EXPECT_NEAR(half.dims_grad, 0.5 * paper.dims_grad, 1e-4 * paper.dims_grad);
  ASSERT_EQ(detached.keypoint_grads.size(), paper.keypoint_grads.size());
  ASSERT_FALSE(paper.keypoint_grads.empty());
  for (size_t i = 0; i < paper.keypoint_grads.size(); ++i) {
    EXPECT_TRUE(torch::allclose(detached.keypoint_grads[i], paper.keypoint_grads[i], 1e-5, 1e-8)) << i;
  }
}

// The shipped model (KEYLIFT_SOURCE_DIR) with options a and with options b
// on `frames` full-size synthetic frames of `seed`: (a, b) per frame.
std::vector<std::pair<std::vector<Detection>, std::vector<Detection>>> ShippedModelWithBoth(
    const std::string& name, int frames, uint64_t seed, const DetectorOptions& a, const DetectorOptions& b) {
  const std::string model = ShippedModelPath();
  const TempDir dir(name);
  WriteFrames(dir.path(), frames, 1242, 375, seed);
  const Detector detector_a(model, a), detector_b(model, b);
  const kitti::Dataset dataset(dir.path());
  std::vector<std::pair<std::vector<Detection>, std::vector<Detection>>> out;
  for (const std::string& id : dataset.IdsIn("label_2")) {
    const cv::Mat image = cv::imread(dataset.ImagePath(id), cv::IMREAD_COLOR);
    const Camera camera = kitti::ReadCalibFile(dataset.CalibPath(id)).camera2();
    out.emplace_back(detector_a.Detect(image, camera), detector_b.Detect(image, camera));
  }
  return out;
}

// The test's own statement of the cut-side rule on a 1242x375 image: the
// box's sides within the solver's border margin (2 px) of the border, and
// whether uv lies within margin of the box's width (height) of one of them.
struct CutSides {
  explicit CutSides(const Eigen::Vector4d& box)
      : box(box), left(box(0) <= 2.0), top(box(1) <= 2.0), right(box(2) >= 1242 - 1 - 2.0),
        bottom(box(3) >= 375 - 1 - 2.0) {}
  bool any() const { return left || right || top || bottom; }
  bool Near(const Eigen::Vector2d& uv, double margin) const {
    const double w = box(2) - box(0), h = box(3) - box(1);
    return (left && uv.x() < box(0) + margin * w) || (right && uv.x() > box(2) - margin * w) ||
           (top && uv.y() < box(1) + margin * h) || (bottom && uv.y() > box(3) - margin * h);
  }
  Eigen::Vector4d box;
  bool left, top, right, bottom;
};

// DetectorOptions::cut_side_margin: a box that the image border cuts loses
// the keypoints predicted next to the cut side (and only those) from its lift
// and refinement; a box inside the image keeps the very same 3D box.
TEST(DetectorTest, CutSideMarginLeavesOutTheKeypointsNextToTheBorder) {
  DetectorOptions off;
  off.threads = 1;
  off.refine = true;
  off.cut_side_margin = 0.0;
  DetectorOptions on = off;
  on.cut_side_margin = 0.3;
  int cut_boxes = 0, left_out = 0, inside = 0, moved = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("cut_side", 30, 41, off, on)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].box2d, b[i].box2d);
      EXPECT_EQ(a[i].class_score, b[i].class_score);
      EXPECT_EQ(a[i].cut_side_keypoints, 0);
      const CutSides cut(b[i].box2d);
      int expected = 0;
      for (int j = 0; j < kNumKeypoints; ++j) {
        EXPECT_EQ(a[i].keypoints[j], b[i].keypoints[j]);
        const bool visible = b[i].visibility[j] >= 0.5;
        const bool near_cut = cut.Near(b[i].keypoints[j], 0.3);
        expected += visible && near_cut;
        // Detection::keypoint_used: what the geometry used (the hidden-pair
        // fallback adds a pair, never one next to a cut side).
        if (near_cut) {
          EXPECT_FALSE(b[i].keypoint_used[j]) << i << " " << j;
        }
        if (!b[i].lift_from_hidden_pair) {
          EXPECT_EQ(b[i].keypoint_used[j], visible && !near_cut) << i << " " << j;
        }
        if (!a[i].lift_from_hidden_pair) {
          EXPECT_EQ(a[i].keypoint_used[j], visible) << i << " " << j;
        }
      }
      EXPECT_EQ(b[i].cut_side_keypoints, expected);
      if (!cut.any()) {
        ++inside;
        EXPECT_EQ(a[i].has_box3d, b[i].has_box3d);
        if (a[i].has_box3d) {
          EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
        }
        continue;
      }
      ++cut_boxes;
      left_out += b[i].cut_side_keypoints;
      if (b[i].cut_side_keypoints > 0 && a[i].has_box3d && b[i].has_box3d) {
        moved += a[i].box.location_in_cam != b[i].box.location_in_cam;
      }
    }
  }
  std::cout << "cut side: " << cut_boxes << " cut boxes, " << left_out << " keypoints left out, " << moved
            << " 3D boxes moved; " << inside << " boxes inside\n";
  EXPECT_GT(cut_boxes, 2) << "too few cut boxes: the test compares little";
  EXPECT_GT(left_out, 0);
  EXPECT_GT(moved, 0);
  EXPECT_GT(inside, 20);
  // At a visibility threshold of 0.99 most boxes have no visible vertical
  // pair and take the hidden-pair fallback; on a cut box it must not bring
  // back the points the margin left out.
  DetectorOptions strict = on;
  strict.visibility_threshold = 0.99;
  strict.cut_side_margin = 0.5;
  DetectorOptions strict_off = strict;
  strict_off.cut_side_margin = 0.0;
  int cut_fallbacks = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("cut_side_fallback", 30, 41, strict_off, strict)) {
    for (const Detection& d : b) {
      const CutSides cut(d.box2d);
      if (!d.lift_from_hidden_pair || !cut.any()) continue;
      ++cut_fallbacks;
      for (int j = 0; j < kNumKeypoints; ++j) {
        if (cut.Near(d.keypoints[j], 0.5)) {
          EXPECT_FALSE(d.keypoint_used[j]) << j;
        }
      }
    }
  }
  std::cout << "cut side with the hidden-pair fallback: " << cut_fallbacks << " cut boxes lifted from a pair\n";
  EXPECT_GT(cut_fallbacks, 0) << "no cut box took the fallback: the check above compares nothing";
  DetectorOptions bad;
  bad.cut_side_margin = 0.6;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad.cut_side_margin = std::nan("");
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// DetectorOptions::hidden_pair_fallback: at a visibility threshold of 0.99
// most detections have no visible vertical pair. Without the fallback those
// are 2D-only; with it they are lifted from their most visible pair (and say
// so), while detections that had a visible pair keep the very same lift.
TEST(DetectorTest, HiddenPairFallbackLiftsWhatHasNoVisiblePair) {
  DetectorOptions without;
  without.visibility_threshold = 0.99;
  without.threads = 1;
  without.hidden_pair_fallback = false;
  DetectorOptions with = without;
  with.hidden_pair_fallback = true;
  int fallbacks = 0, total = 0;
  for (const auto& [off, on] : ShippedModelWithBoth("hidden_pair", 3, 21, without, with)) {
    ASSERT_EQ(off.size(), on.size());
    for (size_t i = 0; i < on.size(); ++i) {
      ++total;
      EXPECT_FALSE(off[i].lift_from_hidden_pair);
      if (on[i].lift_from_hidden_pair) {
        ++fallbacks;
        EXPECT_EQ(off[i].lift.status, LiftStatus::kNoVisiblePair);
        EXPECT_FALSE(off[i].has_box3d);
        EXPECT_EQ(on[i].lift.status, LiftStatus::kOk);
      } else {
        EXPECT_EQ(on[i].has_box3d, off[i].has_box3d);
        if (on[i].has_box3d) {
          EXPECT_EQ(on[i].box.location_in_cam, off[i].box.location_in_cam);
        }
      }
    }
  }
  EXPECT_GT(fallbacks, 0) << "of " << total << " detections: the test compares nothing";
}

// Without refinement the default score is the class score times
// 1 / (1 + r), r = sigma_z * hypot(sin(yaw) / l, cos(yaw) / w): the pair
// lift's depth sigma from its pair's keypoint sigmas and the calibrated height
// sigma, along z, in units of the box's extent along its length and width
// axes; the boxes are those of the class score's run.
TEST(DetectorTest, LiftOnlyScoreIsTheClassScoreTimesTheLiftsLocationConfidence) {
  DetectorOptions by_class;
  by_class.threads = 1;
  by_class.score_mode = "class";
  by_class.visibility_threshold = 0.9;  // more hidden-pair fallbacks
  by_class.lift_fit = "pair";           // the paper's lift, whose sigma this states
  DetectorOptions by_default = by_class;
  by_default.score_mode = "auto";
  const double h_sigma = Detector(ShippedModelPath(), by_class).covariance_dims_sigmas()(0);
  ASSERT_GT(h_sigma, 0.0);  // the shipped model is calibrated
  int lifted = 0, reordered = 0, fallbacks = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("lift_score", 4, 51, by_class, by_default)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].score, a[i].class_score);
      EXPECT_EQ(a[i].box2d, b[i].box2d);
      ASSERT_EQ(a[i].has_box3d, b[i].has_box3d);
      if (!b[i].has_box3d) continue;
      ++lifted;
      fallbacks += b[i].lift_from_hidden_pair;
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      // Each point's sigma as the refiner weighs it: at most 1000 times the
      // smallest of the keypoints in use (its confidence floor, 1e-6).
      const double smallest = SmallestUsedSigma(b[i]);
      const VerticalPair& pair = kVerticalPairs[b[i].lift.vertical_pair];
      const double top = std::min(b[i].keypoint_sigma_px[pair.top], 1e3 * smallest);
      const double bottom = std::min(b[i].keypoint_sigma_px[pair.bottom], 1e3 * smallest);
      const double sigma =
          b[i].lift.depth_m * std::hypot(std::hypot(top, bottom) / b[i].lift.pair_height_px, h_sigma);
      EXPECT_NEAR(b[i].lift_depth_sigma_m, sigma, 1e-9 * sigma);
      const Box3d& box = b[i].box;
      const double r = sigma * std::hypot(std::sin(box.yaw) / box.dims.l, std::cos(box.yaw) / box.dims.w);
      EXPECT_NEAR(b[i].score, b[i].class_score / (1.0 + r), 1e-12);
      for (size_t k = 0; k < i; ++k) {
        if (b[k].has_box3d && (a[k].score > a[i].score) != (b[k].score > b[i].score)) ++reordered;
      }
    }
  }
  EXPECT_GT(lifted, 10);
  EXPECT_GT(fallbacks, 0) << "the hidden-pair fallback's sigmas are not tested";
  EXPECT_GT(reordered, 0) << "the geometric confidence never changed the ranking";
}

// DetectorOptions::lift_fit: the fits move the lift only (the same 2D
// boxes and scores by class; with refine the same refined boxes, which start
// from the pair lift), the box fit brings the lifted box's projected
// rectangle onto the 2D box, and the lift's depth sigma is the fit's.
TEST(DetectorTest, LiftFitMovesTheLiftAndLeansOnTheBox) {
  DetectorOptions pair;
  pair.threads = 1;
  pair.score_mode = "class";
  pair.lift_fit = "pair";
  DetectorOptions boxed = pair;
  boxed.lift_fit = "keypoints_box";
  EXPECT_EQ(DetectorOptions().lift_fit, "keypoints_box");
  const double h_sigma = Detector(ShippedModelPath(), pair).covariance_dims_sigmas()(0);
  int lifted = 0, fitted = 0;
  double pair_gap = 0.0, fit_gap = 0.0;
  const Camera camera = Camera::KittiDefault();
  for (const auto& [a, b] : ShippedModelWithBoth("lift_fit", 4, 61, pair, boxed)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].box2d, b[i].box2d);
      EXPECT_EQ(a[i].score, b[i].score);
      ASSERT_EQ(a[i].has_box3d, b[i].has_box3d);
      if (!b[i].has_box3d) continue;
      ++lifted;
      EXPECT_EQ(a[i].lift.keypoints_fitted, 0);
      fitted += b[i].lift.keypoints_fitted > 0;
      // The fit's keypoint part widened by its residuals (lift_residual_scale).
      EXPECT_EQ(a[i].lift_residual_scale, 1.0);
      const double sigma = std::abs(b[i].lift.depth_m) *
                           std::hypot(b[i].lift.relative_depth_sigma * std::sqrt(b[i].lift_residual_scale), h_sigma);
      EXPECT_NEAR(b[i].lift_depth_sigma_m, sigma, 1e-9 * sigma);
      if (b[i].lift.keypoints_fitted > 0) {
        EXPECT_EQ(b[i].lift.depth_m, b[i].box.location_in_cam.z());
      }
      const CutSides cut(b[i].box2d);
      const auto rect_a = ProjectedRectangle(a[i].box, camera), rect_b = ProjectedRectangle(b[i].box, camera);
      if (cut.any() || !rect_a || !rect_b) continue;
      pair_gap += (*rect_a - a[i].box2d).cwiseAbs().sum();
      fit_gap += (*rect_b - b[i].box2d).cwiseAbs().sum();
    }
  }
  EXPECT_GT(lifted, 10);
  EXPECT_GT(fitted, 0.9 * lifted);
  EXPECT_LT(fit_gap, 0.5 * pair_gap) << "the box sides did not pull the fit";
  // With refinement the refined boxes do not depend on the lift's fit.
  pair.refine = boxed.refine = true;
  int refined = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("lift_fit_refined", 3, 61, pair, boxed)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a[i].refined, b[i].refined);
      if (!a[i].refined) continue;
      ++refined;
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      EXPECT_EQ(a[i].box.yaw, b[i].box.yaw);
    }
  }
  EXPECT_GT(refined, 5);
}

// DetectorOptions::orientation_sigma_scale multiplies every orientation
// spread (unset: the model's calibration) and nothing else of the heads'.
TEST(DetectorTest, OrientationSigmaScaleScalesTheSpreadsOnly) {
  DetectorOptions unit;
  unit.threads = 1;
  unit.orientation_sigma_scale = 1.0;
  DetectorOptions half = unit;
  half.orientation_sigma_scale = 0.5;
  const Detector shipped(ShippedModelPath(), DetectorOptions());
  ASSERT_TRUE(shipped.calibration().has_value());
  EXPECT_EQ(shipped.orientation_sigma_scale(), shipped.calibration()->orientation_sigma_scale);
  EXPECT_LT(shipped.orientation_sigma_scale(), 1.0);  // the shipped model's spreads are too wide
  int compared = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("orientation_scale", 2, 71, unit, half)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].orientation.alpha, b[i].orientation.alpha);
      EXPECT_NEAR(b[i].orientation.sigma, 0.5 * a[i].orientation.sigma, 1e-15);
      EXPECT_EQ(a[i].keypoints, b[i].keypoints);
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);  // the lift does not read the spread
      ++compared;
    }
  }
  EXPECT_GT(compared, 3);
  half.orientation_sigma_scale = 0.0;
  EXPECT_THROW(half.Check(), std::invalid_argument);
}

// DetectorOptions::covariance_dims_sigmas / covariance_shift_sigmas change
// the refined covariance only: the same boxes, and no refined detection's
// depth variance shrinks (the nuisances add a positive semi-definite term).
TEST(DetectorTest, CovarianceNuisancesWidenTheCovarianceOnly) {
  DetectorOptions options;
  options.threads = 1;
  options.refine = true;
  options.score_mode = "class";  // the ranking does not move with the covariance
  options.refine_options.covariance.compute = true;
  options.covariance_dims_sigmas = Eigen::Vector3d(0.060, 0.065, 0.099);
  options.covariance_shift_sigmas = Eigen::Vector2d(0.45, 0.21);
  DetectorOptions without = options;
  without.covariance_dims_sigmas = Eigen::Vector3d::Zero();
  without.covariance_shift_sigmas = Eigen::Vector2d::Zero();
  int compared = 0, widened = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("nuisances", 4, 23, options, without)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a[i].refined, b[i].refined);
      if (!a[i].refined) continue;
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      ASSERT_TRUE(a[i].refinement.covariance && b[i].refinement.covariance);
      const double wide = (*a[i].refinement.covariance)(2, 2), plain = (*b[i].refinement.covariance)(2, 2);
      EXPECT_GE(wide, plain * (1.0 - 1e-12));
      widened += wide > 1.05 * plain;
      ++compared;
    }
  }
  EXPECT_GT(compared, 0) << "no refined detection: the test compares nothing";
  // Many grow by well over 5 %; those whose sigma_z is dominated by keypoint
  // noise (tens of metres) barely. Measured with the shipped model on these
  // four frames: 12 of 29. Without the nuisances none would.
  EXPECT_GT(widened, compared / 4) << widened << " of " << compared;
  options.covariance_shift_sigmas = Eigen::Vector2d(0.2, -0.1);
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

// DetectorOptions::flip_average: the boxes and scores are the first pass's,
// the keypoints and the orientation move by a little (the mirrored pass of a
// model trained with flips agrees with the first), and the keypoints get
// closer to the truth. A name swap left out moves keypoints by about a car's
// width, a mirror left out by hundreds of pixels, an orientation bin map left
// out turns alpha into pi - alpha. Measured on these 16 frames (38 cars)
// with the shipped model of 2026-12-22: median keypoint move 2.5 px, mean u
// move -0.38 px, median orientation move 1.5 deg, mean keypoint error 7.71 ->
// 6.87 px (the model before it: 2.9, -0.99, 0.7, 7.32 -> 6.67). The
// mean u move does not settle the mirror's constant (a network pixel is 1.94
// image pixels here): on synth_val_p, u -> W - 1 - u gives the lowest error,
// W - u and W - 2 - u more (docs/NETWORK.md).
TEST(DetectorTest, FlipAverageKeepsTheBoxesAndMovesTheKeypointsTowardsTheTruth) {
  const std::string model = ShippedModelPath();
  const TempDir dir("flip_average");
  WriteFrames(dir.path(), 16, 1242, 375, 29);
  DetectorOptions plain;
  plain.threads = 1;
  plain.flip_average = "off";
  DetectorOptions flip = plain;
  flip.flip_average = "auto";  // the shipped model was trained with flips
  const Detector a(model, plain), b(model, flip);
  ASSERT_FALSE(a.flip_average());
  ASSERT_TRUE(b.flip_average());
  const kitti::Dataset dataset(dir.path());
  std::vector<double> moves, alpha_moves;
  double du_sum = 0.0;
  for (const std::string& id : dataset.IdsIn("label_2")) {
    const cv::Mat image = cv::imread(dataset.ImagePath(id), cv::IMREAD_COLOR);
    const Camera camera = kitti::ReadCalibFile(dataset.CalibPath(id)).camera2();
    const std::vector<Detection> da = a.Detect(image, camera), db = b.Detect(image, camera);
    ASSERT_EQ(da.size(), db.size()) << id;
    for (size_t i = 0; i < da.size(); ++i) {
      EXPECT_EQ(da[i].box2d, db[i].box2d) << id;
      EXPECT_EQ(da[i].class_score, db[i].class_score) << id;
      if (da[i].class_score < 0.5) continue;
      for (int j = 0; j < kNumKeypoints; ++j) {
        moves.push_back((db[i].keypoints[j] - da[i].keypoints[j]).norm());
        du_sum += db[i].keypoints[j].x() - da[i].keypoints[j].x();
      }
      alpha_moves.push_back(std::abs(WrapAngle(db[i].orientation.alpha - da[i].orientation.alpha)) * 180.0 / kPi);
    }
  }
  ASSERT_GT(alpha_moves.size(), 10u) << "too few cars: the test compares little";
  const double median_move = util::Median(moves), mean_du = du_sum / moves.size();
  const double median_alpha_move = util::Median(alpha_moves);
  std::cout << "flip average: " << alpha_moves.size() << " cars, median keypoint move " << median_move
            << " px, mean u move " << mean_du << " px, median orientation move " << median_alpha_move << " deg\n";
  EXPECT_GT(median_move, 0.05);  // the second pass did something
  EXPECT_LT(median_move, 5.0);
  EXPECT_LT(std::abs(mean_du), 2.0);
  EXPECT_LT(median_alpha_move, 6.0);
  const ValidationResult va = Validate(model, dir.path(), "", 0, plain);
  const ValidationResult vb = Validate(model, dir.path(), "", 0, flip);
  std::cout << "flip average: keypoint error " << va.mean_keypoint_error_px << " -> " << vb.mean_keypoint_error_px
            << " px\n";
  EXPECT_LT(vb.mean_keypoint_error_px, va.mean_keypoint_error_px);
  DetectorOptions bad;
  bad.flip_average = "yes";
  EXPECT_THROW(bad.Check(), std::invalid_argument);
}

// DetectorOptions::residual_scale widens each refined covariance by the
// refined fit's reduced chi-square where that is above 1, and moves nothing:
// the same boxes, and covariances that differ by that factor alone.
TEST(DetectorTest, ResidualScaleWidensTheRefinedCovarianceOnly) {
  DetectorOptions off;
  off.threads = 1;
  off.refine = true;
  off.residual_scale = false;
  DetectorOptions on = off;
  on.residual_scale = true;
  EXPECT_TRUE(DetectorOptions().residual_scale);
  int refined = 0, widened = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("residual_scale", 3, 71, off, on)) {
    ASSERT_EQ(a.size(), b.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].class_score, b[i].class_score);
      ASSERT_EQ(a[i].refined, b[i].refined);
      if (!a[i].refined || !a[i].refinement.covariance) continue;
      ++refined;
      EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
      EXPECT_EQ(a[i].refine_residual_scale, 1.0);
      EXPECT_EQ(a[i].refine_chi2, b[i].refine_chi2);
      // 2 per used keypoint with a residual and 1 per uncut box side, less the 4 of the pose.
      int used = 0;
      for (int j = 0; j < kNumKeypoints; ++j) used += b[i].keypoint_used[j];
      const CutSides cut(b[i].box2d);
      const int sides = 4 - cut.left - cut.top - cut.right - cut.bottom;
      EXPECT_EQ(b[i].refine_dof, 2 * used + sides - 4);
      const double scale = b[i].refine_dof > 0 ? std::max(1.0, b[i].refine_chi2 / b[i].refine_dof) : 1.0;
      EXPECT_NEAR(b[i].refine_residual_scale, scale, 1e-12 * scale);
      widened += scale > 1.0;
      const Eigen::Matrix4d expected = scale * *a[i].refinement.covariance;
      EXPECT_LT((*b[i].refinement.covariance - expected).norm(), 1e-12 * expected.norm());
    }
  }
  EXPECT_GT(refined, 5);
  EXPECT_GT(widened, 0) << "no car's residuals widened its covariance: the scale is not tested";
}

// DetectorOptions::frame_ground corrects refined boxes by the plane of the
// frame's other cars: dims and location scale together, the class score does
// not move, and the depth variance does not grow.
TEST(DetectorTest, FrameGroundRescalesRefinedBoxesAndNarrowsTheirDepth) {
  DetectorOptions plain;
  plain.threads = 1;
  plain.refine = true;
  DetectorOptions options = plain;
  options.frame_ground = true;
  // The update weighs the refined covariances before the residual scale:
  // the same corrected boxes without it.
  DetectorOptions unscaled = options;
  unscaled.residual_scale = false;
  const auto without_scale = ShippedModelWithBoth("frame_ground_unscaled", 3, 31, unscaled, unscaled);
  int corrected = 0, moved = 0, frame = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("frame_ground", 3, 31, options, plain)) {
    const std::vector<Detection>& c = without_scale[frame++].first;
    ASSERT_EQ(a.size(), b.size());
    ASSERT_EQ(a.size(), c.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].class_score, b[i].class_score);
      EXPECT_EQ(a[i].box.location_in_cam, c[i].box.location_in_cam);
      if (!a[i].ground_corrected) {
        if (a[i].has_box3d) {
          EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
        }
        continue;
      }
      ++corrected;
      ASSERT_TRUE(b[i].refined);
      EXPECT_NEAR(a[i].box.dims.h, b[i].box.dims.h * a[i].ground_scale, 1e-9);
      EXPECT_NEAR(a[i].box.dims.l, b[i].box.dims.l * a[i].ground_scale, 1e-9);
      EXPECT_LE((*a[i].refinement.covariance)(2, 2), (*b[i].refinement.covariance)(2, 2) * (1 + 1e-9));
      moved += std::abs(a[i].ground_scale - 1.0) > 0.01;
    }
  }
  EXPECT_GT(corrected, 0) << "no detection was corrected: the test compares nothing";
  EXPECT_GT(moved, 0);
  options.refine = false;
  options.lift_fit = "pair";  // no covariance to weigh the cars by
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options.lift_fit = "keypoints";
  EXPECT_NO_THROW(options.Check());
}

// Without refinement the frame ground corrects the fitted lifts, weighed by
// Detection::lift_covariance: the fit's keypoint covariance at the smallest
// keypoint sigma, widened by the fit's reduced chi-square where that is
// above 1 (lift_residual_scale), a scale error of the calibrated height
// sigma along the ray, and the orientation's sigma. The update itself
// weighs the fit at its sigmas: the corrected boxes are those without the
// widening.
TEST(DetectorTest, FrameGroundWithoutRefinementRescalesTheFittedLifts) {
  DetectorOptions plain;
  plain.threads = 1;
  DetectorOptions options = plain;
  options.frame_ground = true;
  DetectorOptions unscaled = options;
  unscaled.residual_scale = false;
  const double h_sigma = Detector(ShippedModelPath(), plain).covariance_dims_sigmas()(0);
  const auto without_scale = ShippedModelWithBoth("frame_ground_unscaled", 3, 31, unscaled, unscaled);
  int corrected = 0, moved = 0, with_covariance = 0, widened = 0, widened_ground = 0, frame = 0;
  for (const auto& [a, b] : ShippedModelWithBoth("frame_ground_lift", 3, 31, options, plain)) {
    const std::vector<Detection>& c = without_scale[frame++].first;
    ASSERT_EQ(a.size(), b.size());
    ASSERT_EQ(a.size(), c.size());
    for (size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(a[i].class_score, b[i].class_score);
      EXPECT_FALSE(b[i].ground_corrected);
      EXPECT_EQ(a[i].box.location_in_cam, c[i].box.location_in_cam);  // the same update
      EXPECT_EQ(c[i].lift_residual_scale, 1.0);
      ASSERT_EQ(b[i].lift_covariance.has_value(), b[i].has_box3d && b[i].lift.keypoints_fitted > 0);
      if (b[i].lift_covariance) {
        ++with_covariance;
        // The chi-square of the fit (LiftResult::chi2), over 2 per keypoint
        // and 1 per box side less the location's 3.
        EXPECT_EQ(b[i].lift_chi2, b[i].lift.chi2);
        EXPECT_EQ(b[i].lift_dof, 2 * b[i].lift.keypoints_fitted + b[i].lift.fit_box_sides - 3);
        const double scale = b[i].lift_dof > 0 ? std::max(1.0, b[i].lift_chi2 / b[i].lift_dof) : 1.0;
        EXPECT_NEAR(b[i].lift_residual_scale, scale, 1e-12 * scale);
        widened += scale > 1.0;
        const Eigen::Vector3d& t = b[i].box.location_in_cam;
        const Eigen::Matrix3d expected = scale * b[i].lift.location_covariance +
                                         h_sigma * h_sigma * t * t.transpose();
        EXPECT_LT((b[i].lift_covariance->topLeftCorner<3, 3>() - expected).norm(), 1e-9 * expected.norm());
        EXPECT_NEAR((*b[i].lift_covariance)(3, 3), std::pow(b[i].orientation.sigma, 2), 1e-15);
        EXPECT_TRUE((b[i].lift_covariance->topRightCorner<3, 1>().isZero(0.0)));
      }
      if (!a[i].ground_corrected) {
        if (a[i].has_box3d) {
          EXPECT_EQ(a[i].box.location_in_cam, b[i].box.location_in_cam);
        }
        continue;
      }
      ++corrected;
      EXPECT_FALSE(a[i].refined);
      EXPECT_EQ(a[i].lift.box.location_in_cam, b[i].box.location_in_cam);  // the lift itself stays
      EXPECT_NEAR(a[i].box.dims.h, b[i].box.dims.h * a[i].ground_scale, 1e-9);
      EXPECT_NEAR(a[i].box.dims.l, b[i].box.dims.l * a[i].ground_scale, 1e-9);
      EXPECT_EQ(*a[i].lift_covariance, *b[i].lift_covariance);  // the lift's own stays
      ASSERT_TRUE(a[i].ground_covariance.has_value());
      // The same update reports the widened covariance: wider than the
      // unwidened run's where the residuals widened the lift's.
      ASSERT_TRUE(c[i].ground_covariance.has_value());
      if (a[i].lift_residual_scale > 1.0 + 1e-6) {
        EXPECT_GT((*a[i].ground_covariance)(2, 2), (*c[i].ground_covariance)(2, 2));
        ++widened_ground;
      } else {
        EXPECT_EQ(*a[i].ground_covariance, *c[i].ground_covariance);
      }
      EXPECT_LE((*a[i].ground_covariance)(2, 2), (*b[i].lift_covariance)(2, 2) * (1 + 1e-9));
      moved += std::abs(a[i].ground_scale - 1.0) > 0.01;
    }
  }
  EXPECT_GT(with_covariance, 10);
  EXPECT_GT(widened, 0) << "no fit's residuals widened its covariance: the scale is not tested";
  EXPECT_GT(widened_ground, 0) << "no widened car was ground-corrected";
  EXPECT_GT(corrected, 0) << "no detection was corrected: the test compares nothing";
  EXPECT_GT(moved, 0);
}

TEST(OverfitTest, FourFramesFitBelowTwoPixelsAndAbove90Ap) {
  const TempDir dir("overfit");
  const int width = 512, height = 160;
  const std::string data = dir.path() + "/data";
  WriteFrames(data, 4, width, height, 3);
  NetworkConfig config = TinyConfig(width, height);
  // 600 iterations at 1e-3, then 150 at 1e-4: the decay (what made the shipped
  // model, models/README.md) is what takes the keypoints below 2 px on the
  // real-proportion templates, whose window corners sit inset from the
  // rendered glass (docs/CAD_TEMPLATES.md); 700 at 1e-3 reached 2.72 px.
  const std::vector<std::string> losses = {"rpn", "box", "keypoint", "orientation", "dims"};
  config.train.stages = {{"all", 600, losses}, {"fine", 150, losses, 1e-4}};
  TrainOptions options;
  options.out_dir = dir.path() + "/run";
  options.data_dirs = {data};
  options.val_dir = data;  // the final validation calibrates model.pt when enough cars match
  options.threads = 2;
  options.quiet = true;
  const TrainSummary summary = Train(config, options);
  ASSERT_EQ(summary.iterations, 750);
  ASSERT_TRUE(std::filesystem::exists(summary.model_path));
  DetectorOptions detector_options;
  const ValidationResult v = Validate(summary.model_path, data, "", 0, detector_options);
  const double ap = AllCarsAp2d(summary.model_path, data, 0.7);
  std::cout << "overfit: " << summary.seconds << " s, " << summary.images_per_second
            << " img/s, AP2D (IoU 0.7, every car) " << ap << ", keypoint error "
            << v.mean_keypoint_error_px << " px\n";
  EXPECT_EQ(v.frames, 4);
  EXPECT_GT(ap, 90.0);
  EXPECT_LT(v.mean_keypoint_error_px, 2.0);
  EXPECT_GT(v.mean_keypoint_error_px, 0.0);  // a matched car was measured
  // model.pt carries the calibration of the trainer's last validation (the
  // same frames and detections as v), or none when that found too few cars.
  const Detector trained(summary.model_path);
  EXPECT_FALSE(trained.flip_average()) << "trained without flips: flip_average auto must be off";
  std::cout << "calibration: " << (v.calibration ? "measured" : v.calibration_error) << "\n";
  ASSERT_EQ(trained.calibration().has_value(), v.calibration.has_value());
  if (v.calibration) {
    EXPECT_EQ(trained.calibration()->dims_sigmas, v.calibration->dims_sigmas);
    EXPECT_EQ(trained.calibration()->shift_sigmas, v.calibration->shift_sigmas);
  }
}

TEST(TrainerTest, SameSeedSameLossCurveAndResumeContinuesIt) {
  const TempDir dir("determinism");
  const int width = 256, height = 96;
  const std::string data = dir.path() + "/data";
  WriteFrames(data, 3, width, height, 5);
  NetworkConfig config = TinyConfig(width, height);
  config.train.flip_probability = 0.5;
  config.train.checkpoint_every = 2;
  config.train.stages = {{"a", 2, {"rpn", "box"}},
                         {"b", 2, {"rpn", "box", "keypoint", "orientation", "dims", "consistency"}}};
  TrainOptions options;
  options.data_dirs = {data};
  options.threads = 1;
  options.quiet = true;
  options.out_dir = dir.path() + "/first";
  const TrainSummary first = Train(config, options);
  options.out_dir = dir.path() + "/second";
  const TrainSummary second = Train(config, options);
  ASSERT_EQ(first.total_losses.size(), 4u);
  EXPECT_EQ(first.total_losses, second.total_losses);  // bit for bit

  // Stop after 2 iterations, resume to the end: the same curve.
  options.out_dir = dir.path() + "/resumed";
  options.max_iterations = 2;
  const TrainSummary head = Train(config, options);
  options.max_iterations = -1;
  options.resume = true;
  const TrainSummary tail = Train(config, options);
  ASSERT_EQ(head.total_losses.size(), 2u);
  ASSERT_EQ(tail.total_losses.size(), 2u);
  EXPECT_EQ(head.total_losses[0], first.total_losses[0]);
  EXPECT_EQ(head.total_losses[1], first.total_losses[1]);
  EXPECT_NEAR(tail.total_losses[0], first.total_losses[2], 1e-4 * std::abs(first.total_losses[2]));
  EXPECT_NEAR(tail.total_losses[1], first.total_losses[3], 1e-4 * std::abs(first.total_losses[3]));
  EXPECT_EQ(tail.iterations, 4);
}

// TrainOptions::init_model: a new run starts from a model file's weights
// (with iteration 0 and a fresh optimizer); a file of another network is a
// clear error naming the flag and the file.
TEST(TrainerTest, InitModelStartsFromItsWeights) {
  const TempDir dir("init_model");
  const int width = 256, height = 96;
  const std::string data = dir.path() + "/data";
  WriteFrames(data, 2, width, height, 9);
  NetworkConfig config = TinyConfig(width, height);
  config.train.stages = {{"a", 2, {"rpn", "box", "keypoint", "orientation", "dims"}}};
  TrainOptions options;
  options.data_dirs = {data};
  options.threads = 1;
  options.quiet = true;
  options.out_dir = dir.path() + "/base";
  const TrainSummary base = Train(config, options);
  ASSERT_EQ(base.iterations, 2);

  options.max_iterations = 0;  // write the starting weights as they are
  options.out_dir = dir.path() + "/init";
  options.init_model = base.model_path;
  const TrainSummary init = Train(config, options);
  options.out_dir = dir.path() + "/scratch";
  options.init_model.clear();
  const TrainSummary scratch = Train(config, options);
  const LoadedModel a = LoadModelFile(base.model_path), b = LoadModelFile(init.model_path),
                    c = LoadModelFile(scratch.model_path);
  EXPECT_EQ(b.iteration, 0);
  const auto pa = a.net->named_parameters(), pb = b.net->named_parameters(), pc = c.net->named_parameters();
  ASSERT_EQ(pa.size(), pb.size());
  int differ_from_scratch = 0;
  for (const auto& p : pa) {
    EXPECT_TRUE(torch::equal(p.value(), pb[p.key()])) << p.key();
    differ_from_scratch += !torch::equal(p.value(), pc[p.key()]);
  }
  EXPECT_GT(differ_from_scratch, 0) << "two iterations moved no weight: the test compares nothing";

  NetworkConfig other = config;
  other.backbone.fpn_channels *= 2;
  options.init_model = base.model_path;
  options.out_dir = dir.path() + "/other";
  try {
    Train(other, options);
    ADD_FAILURE() << "--init-model of another network was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--init-model"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(base.model_path), std::string::npos) << e.what();
  }
  // A config that extends the network (roi.dims_geometry) starts from its
  // weights; only the new module is new.
  NetworkConfig extended = config;
  extended.roi.dims_geometry = true;
  options.out_dir = dir.path() + "/extended";
  const LoadedModel e = LoadModelFile(Train(extended, options).model_path);
  EXPECT_TRUE(e.config.roi.dims_geometry);
  int added = 0;
  for (const auto& p : e.net->named_parameters()) {
    if (pa.find(p.key()) == nullptr) {
      EXPECT_EQ(p.key().rfind("dims_head.geometry.", 0), 0u) << p.key();
      ++added;
    } else {
      EXPECT_TRUE(torch::equal(p.value(), pa[p.key()])) << p.key();
    }
  }
  EXPECT_EQ(added, 4);  // two linear layers
  // Another input size: the same weights, the new size in the model file;
  // a run that resumes at another size is refused.
  NetworkConfig larger = config;
  larger.input_width = width + 64;
  larger.input_height = height + 32;
  options.out_dir = dir.path() + "/larger";
  const LoadedModel l = LoadModelFile(Train(larger, options).model_path);
  EXPECT_EQ(l.config.input_width, width + 64);
  EXPECT_EQ(l.config.input_height, height + 32);
  for (const auto& p : l.net->named_parameters()) EXPECT_TRUE(torch::equal(p.value(), pa[p.key()])) << p.key();
  options.init_model.clear();
  options.resume = true;
  options.out_dir = dir.path() + "/base";
  try {
    Train(larger, options);
    ADD_FAILURE() << "--resume at another input size was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--resume"), std::string::npos) << e.what();
  }
  options.resume = false;
  options.init_model = base.model_path;
  options.init_backbone = dir.path() + "/resnet.pth";
  EXPECT_THROW(Train(config, options), std::invalid_argument);
}

TEST(KeyliftNetTest, RoiGeometryIsTheBoxInTheCamera) {
  const torch::Tensor boxes = torch::tensor({100.0, 50.0, 200.0, 100.0}).view({1, 4});
  const torch::Tensor intrinsics = torch::tensor({500.0, 400.0, 320.0, 96.0}).view({1, 4});
  const torch::Tensor g = RoiGeometry(boxes, intrinsics);
  ASSERT_EQ(g.size(0), 1);
  ASSERT_EQ(g.size(1), kRoiGeometrySize);
  const std::vector<double> expected = {std::log(2.0), std::log(50.0 / 400.0) + 2.5, 5.0 * 4.0 / 400.0,
                                        5.0 * -46.0 / 400.0, -170.0 / 500.0};
  for (int i = 0; i < kRoiGeometrySize; ++i) EXPECT_NEAR(g[0][i].item<double>(), expected[i], 1e-6) << i;
}

// A network with roi.dims_geometry and the shipped weights detects exactly as
// the shipped network (the geometry branch starts at zero), refuses to run
// without the cameras, and its dims loss trains the new branch.
TEST(KeyliftNetTest, DimsGeometryStartsAsTheNetworkWithoutIt) {
  const ShippedSetup setup;
  // The shipped weights without the geometry input (whether or not the
  // shipped model has it), then the same network with it.
  NetworkConfig plain = setup.shipped.config;
  plain.roi.dims_geometry = false;
  KeyliftNet shipped = setup.Net(plain);
  NetworkConfig config = plain;
  config.roi.dims_geometry = true;
  KeyliftNet net(config, setup.shipped.templates);
  const std::vector<std::string> added = CopyMatchingTensors(*shipped, net.get(), "shipped");
  ASSERT_EQ(added.size(), 4u);
  for (const std::string& name : added) EXPECT_EQ(name.rfind("dims_head.geometry.", 0), 0u) << name;

  net->eval();
  shipped->eval();
  std::vector<Eigen::Matrix<double, 3, 4>> projections;
  for (const ImageTargets& t : setup.targets) projections.push_back(t.projection);
  const std::vector<NetworkDetections> a = shipped->Detect(setup.images);
  const std::vector<NetworkDetections> b = net->Detect(setup.images, projections);
  ASSERT_EQ(a.size(), b.size());
  int64_t compared = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_TRUE(torch::equal(a[i].boxes, b[i].boxes));
    EXPECT_TRUE(torch::allclose(a[i].dims_per_class, b[i].dims_per_class, 1e-5, 1e-6));
    EXPECT_TRUE(torch::allclose(a[i].class_probs, b[i].class_probs, 1e-5, 1e-6));
    compared += a[i].boxes.size(0);
  }
  EXPECT_GT(compared, 0);
  EXPECT_THROW(net->Detect(setup.images), std::invalid_argument);

  net->train();
  torch::manual_seed(11);
  net->Losses(setup.images, setup.targets, {"dims"}).at("dims").backward();
  double geometry_grad = 0.0;
  for (const auto& p : net->named_parameters()) {
    if (p.key().rfind("dims_head.geometry.", 0) == 0 && p.value().grad().defined()) {
      geometry_grad += p.value().grad().abs().sum().item<double>();
    }
  }
  EXPECT_GT(geometry_grad, 0.0);

  NetworkConfig other = config;
  other.roi.dims_fc *= 2;
  KeyliftNet wider(other, setup.shipped.templates);
  try {
    CopyMatchingTensors(*shipped, wider.get(), "shipped.pt");
    ADD_FAILURE() << "a network of another shape was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("shipped.pt"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("dims_head.fc"), std::string::npos) << e.what();
  }
}

TEST(TrainerTest, BadOptionsAreClearErrors) {
  NetworkConfig config = TinyConfig(256, 96);
  TrainOptions options;
  options.out_dir = "/tmp/keylift_never_written";
  EXPECT_THROW(Train(config, options), std::invalid_argument);  // no data
  options.data_dirs = {"/nonexistent/kitti"};
  try {
    Train(config, options);
    FAIL() << "expected an error";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/kitti"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace keylift::network
