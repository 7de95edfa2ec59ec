#include "network/ops.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#ifdef KEYLIFT_HAVE_OPENCV_DNN
#include <opencv2/core.hpp>
#include <opencv2/dnn.hpp>
#endif

namespace keylift::network {
namespace {

std::vector<int64_t> ToVector(const torch::Tensor& t) {
  const torch::Tensor c = t.to(torch::kCPU, torch::kLong).contiguous();
  return std::vector<int64_t>(c.data_ptr<int64_t>(),
                              c.data_ptr<int64_t>() + c.numel());
}

torch::Tensor Boxes(const std::vector<std::vector<double>>& rows) {
  torch::Tensor boxes =
      torch::zeros({static_cast<int64_t>(rows.size()), 4}, torch::kDouble);
  for (size_t i = 0; i < rows.size(); ++i) {
    for (int k = 0; k < 4; ++k) boxes[i][k] = rows[i][k];
  }
  return boxes;
}

torch::Tensor Scores(const std::vector<double>& values) {
  return torch::tensor(values, torch::kDouble);
}

// ---------------------------------------------------------------- BoxIou

TEST(BoxIou, KnownValues) {
  const torch::Tensor a = Boxes({{0, 0, 2, 2}, {0, 0, 4, 4}, {5, 5, 4, 6}});
  const torch::Tensor b =
      Boxes({{1, 1, 3, 3}, {0, 0, 2, 2}, {2, 0, 4, 2}, {1, 1, 3, 3}});
  const torch::Tensor iou = BoxIou(a, b);
  ASSERT_EQ(iou.sizes(), torch::IntArrayRef({3, 4}));
  // Overlap 1 x 1, union 4 + 4 - 1.
  EXPECT_NEAR(iou[0][0].item<double>(), 1.0 / 7.0, 1e-12);
  EXPECT_NEAR(iou[0][1].item<double>(), 1.0, 1e-12);  // identical
  EXPECT_NEAR(iou[0][2].item<double>(), 0.0, 1e-12);  // touching edges only
  EXPECT_NEAR(iou[1][3].item<double>(), 4.0 / 16.0, 1e-12);  // contained
  EXPECT_NEAR(iou[1][1].item<double>(), 4.0 / 16.0, 1e-12);
  EXPECT_NEAR(iou[1][2].item<double>(), 4.0 / 16.0, 1e-12);
  // An empty box (x2 < x1) overlaps nothing.
  for (int j = 0; j < 4; ++j) EXPECT_EQ(iou[2][j].item<double>(), 0.0);
  // Symmetric.
  EXPECT_TRUE(torch::allclose(BoxIou(b, a), iou.t()));
}

// ---------------------------------------------------------------- Nms

TEST(Nms, OverlapChainKeepsTheFirstAndTheThird) {
  // A overlaps B (IoU 0.6), B overlaps C (IoU 0.6), A and C by 1/3: at 0.5
  // greedy NMS drops B, so C survives (a dropped box suppresses nothing).
  const torch::Tensor boxes =
      Boxes({{0, 0, 10, 10}, {2.5, 0, 12.5, 10}, {5, 0, 15, 10}});
  const double ab =
      BoxIou(boxes.narrow(0, 0, 1), boxes.narrow(0, 1, 1)).item<double>();
  ASSERT_NEAR(ab, 7.5 / 12.5, 1e-12);
  ASSERT_NEAR(
      BoxIou(boxes.narrow(0, 0, 1), boxes.narrow(0, 2, 1)).item<double>(),
      1.0 / 3.0, 1e-12);
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.9, 0.8, 0.7}), 0.5)),
            (std::vector<int64_t>{0, 2}));
  // A and C overlap by 1/3, so with 0.3 C goes too.
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.9, 0.8, 0.7}), 0.3)),
            (std::vector<int64_t>{0}));
  // The middle one first: it suppresses both neighbours.
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.8, 0.9, 0.7}), 0.5)),
            (std::vector<int64_t>{1}));
  // Output by decreasing score, not by index.
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.1, 0.8, 0.9}), 0.9)),
            (std::vector<int64_t>{2, 1, 0}));
}

TEST(Nms, EqualScoresKeepTheLowerIndexFirst) {
  const torch::Tensor same =
      Boxes({{0, 0, 10, 10}, {20, 0, 30, 10}, {0, 0, 10, 10}});
  EXPECT_EQ(ToVector(Nms(same, Scores({0.5, 0.2, 0.5}), 0.5)),
            (std::vector<int64_t>{0, 1}));
  const torch::Tensor swapped =
      Boxes({{20, 0, 30, 10}, {0, 0, 10, 10}, {0, 0, 10, 10}});
  EXPECT_EQ(ToVector(Nms(swapped, Scores({0.2, 0.5, 0.5}), 0.5)),
            (std::vector<int64_t>{1, 0}));
  // Disjoint boxes with equal scores: index order.
  const torch::Tensor apart =
      Boxes({{0, 0, 1, 1}, {5, 5, 6, 6}, {9, 9, 10, 10}});
  EXPECT_EQ(ToVector(Nms(apart, Scores({0.3, 0.3, 0.3}), 0.5)),
            (std::vector<int64_t>{0, 1, 2}));
}

TEST(Nms, ThresholdIsStrict) {
  // Intersection 2, union 4: IoU exactly 0.5 (exact in binary).
  const torch::Tensor boxes = Boxes({{0, 0, 3, 1}, {1, 0, 4, 1}});
  ASSERT_EQ(BoxIou(boxes.narrow(0, 0, 1), boxes.narrow(0, 1, 1)).item<double>(),
            0.5);
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.9, 0.8}), 0.5)),
            (std::vector<int64_t>{0, 1}));
  EXPECT_EQ(ToVector(Nms(boxes, Scores({0.9, 0.8}), 0.4999)),
            (std::vector<int64_t>{0}));
  // Float input works the same (and an empty input gives an empty output).
  EXPECT_EQ(ToVector(Nms(boxes.to(torch::kFloat),
                         Scores({0.8, 0.9}).to(torch::kFloat), 0.4)),
            (std::vector<int64_t>{1}));
  EXPECT_EQ(Nms(torch::zeros({0, 4}), torch::zeros({0}), 0.5).numel(), 0);
}

#ifdef KEYLIFT_HAVE_OPENCV_DNN
// cv::dnn::NMSBoxes on cv::Rect2d uses jaccardDistance (core/types.hpp):
// area = width * height and the intersection rectangle, i.e. continuous
// coordinates without a +1, the convention of Nms. It rounds the IoU to
// float, so the seed is checked to leave no pair within 1e-6 of a threshold.
TEST(Nms, AgreesWithOpenCvNmsBoxesOnRandomBoxes) {
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> corner(0.0, 200.0);
  std::uniform_real_distribution<double> side(5.0, 60.0);
  std::uniform_real_distribution<float> score(0.01f, 1.0f);
  const int n = 200;
  std::vector<cv::Rect2d> rects;
  std::vector<float> scores;
  torch::Tensor boxes = torch::zeros({n, 4}, torch::kDouble);
  for (int i = 0; i < n; ++i) {
    const double x = corner(rng), y = corner(rng), w = side(rng), h = side(rng);
    rects.emplace_back(x, y, w, h);
    scores.push_back(score(rng));
    boxes[i][0] = x;
    boxes[i][1] = y;
    boxes[i][2] = x + w;
    boxes[i][3] = y + h;
  }
  const torch::Tensor score_tensor = torch::tensor(scores, torch::kFloat);
  const torch::Tensor iou = BoxIou(boxes, boxes);
  for (double threshold : {0.3, 0.5, 0.7}) {
    SCOPED_TRACE(threshold);
    ASSERT_GT((iou - threshold).abs().min().item<double>(), 1e-6);
    std::vector<int> reference;
    cv::dnn::NMSBoxes(rects, scores, /*score_threshold=*/0.0f,
                      static_cast<float>(threshold), reference);
    const std::vector<int64_t> kept =
        ToVector(Nms(boxes, score_tensor, threshold));
    ASSERT_GT(kept.size(), 10u);
    ASSERT_LT(kept.size(), static_cast<size_t>(n));  // something was suppressed
    EXPECT_EQ(kept, std::vector<int64_t>(reference.begin(), reference.end()));
  }
}
#else
TEST(Nms, AgreesWithOpenCvNmsBoxesOnRandomBoxes) {
  GTEST_SKIP() << "OpenCV's dnn module not found at configure time";
}
#endif

TEST(BatchedNms, GroupsAreIndependent) {
  // Boxes 0 and 1 are identical but in different groups: both stay. Box 2 is
  // identical to 0 in the same group: it goes. Large coordinates make sure the
  // per-group shift cannot bring groups into contact.
  const torch::Tensor boxes = Boxes({{1000, 1000, 1100, 1100},
                                     {1000, 1000, 1100, 1100},
                                     {1000, 1000, 1100, 1100},
                                     {0, 0, 50, 50},
                                     {1, 1, 51, 51}});
  const torch::Tensor scores = Scores({0.9, 0.6, 0.8, 0.7, 0.95});
  const torch::Tensor groups =
      torch::tensor(std::vector<int64_t>{0, 1, 0, 1, 0}, torch::kLong);
  EXPECT_EQ(ToVector(BatchedNms(boxes, scores, groups, 0.5)),
            (std::vector<int64_t>{4, 0, 3, 1}));
  // Everything in one group: plain NMS.
  const torch::Tensor one = torch::zeros({5}, torch::kLong);
  EXPECT_EQ(ToVector(BatchedNms(boxes, scores, one, 0.5)),
            ToVector(Nms(boxes, scores, 0.5)));
  EXPECT_EQ(ToVector(BatchedNms(boxes, scores, one, 0.5)),
            (std::vector<int64_t>{4, 0}));
  // Equal to NMS run per group on random boxes.
  torch::manual_seed(3);
  const torch::Tensor xy = torch::rand({60, 2}, torch::kDouble) * 100;
  const torch::Tensor wh = torch::rand({60, 2}, torch::kDouble) * 40 + 5;
  const torch::Tensor random_boxes = torch::cat({xy, xy + wh}, 1);
  const torch::Tensor random_scores = torch::rand({60}, torch::kDouble);
  const torch::Tensor random_groups = torch::randint(0, 3, {60}, torch::kLong);
  std::vector<int64_t> expected;
  for (int64_t g = 0; g < 3; ++g) {
    const torch::Tensor select = (random_groups == g).nonzero().flatten();
    for (int64_t i :
         ToVector(Nms(random_boxes.index_select(0, select),
                      random_scores.index_select(0, select), 0.4))) {
      expected.push_back(select[i].item<int64_t>());
    }
  }
  std::sort(expected.begin(), expected.end(), [&](int64_t a, int64_t b) {
    return random_scores[a].item<double>() > random_scores[b].item<double>();
  });
  EXPECT_EQ(
      ToVector(BatchedNms(random_boxes, random_scores, random_groups, 0.4)),
      expected);
}

// ---------------------------------------------------------------- BoxCoder

TEST(BoxCoder, KnownValueAndRoundTrip) {
  const BoxCoder coder{10.0, 10.0, 5.0, 5.0};
  const torch::Tensor reference = Boxes({{0, 0, 10, 10}});
  const torch::Tensor target = Boxes({{5, 0, 15, 20}});
  const torch::Tensor deltas = coder.Encode(reference, target);
  // Centre moves by (5, 5) on a 10 x 10 box, width same, height doubled.
  EXPECT_NEAR(deltas[0][0].item<double>(), 10.0 * 0.5, 1e-12);
  EXPECT_NEAR(deltas[0][1].item<double>(), 10.0 * 0.5, 1e-12);
  EXPECT_NEAR(deltas[0][2].item<double>(), 0.0, 1e-12);
  EXPECT_NEAR(deltas[0][3].item<double>(), 5.0 * std::log(2.0), 1e-12);

  torch::manual_seed(7);
  for (const BoxCoder& c : {BoxCoder{}, coder}) {
    // Size ratios up to 10, inside Decode's clamp of log(1000 / 16).
    const torch::Tensor xy = torch::rand({100, 2}, torch::kDouble) * 500;
    const torch::Tensor ref = torch::cat(
        {xy, xy + torch::rand({100, 2}, torch::kDouble) * 180 + 20}, 1);
    const torch::Tensor xy2 = xy + torch::randn({100, 2}, torch::kDouble) * 20;
    const torch::Tensor tgt = torch::cat(
        {xy2, xy2 + torch::rand({100, 2}, torch::kDouble) * 180 + 20}, 1);
    const torch::Tensor back = c.Decode(ref, c.Encode(ref, tgt));
    EXPECT_LT((back - tgt).abs().max().item<double>(), 1e-9);
    // And the other way round: Encode(Decode(d)) = d for moderate deltas.
    const torch::Tensor d = torch::randn({100, 4}, torch::kDouble) * 0.5;
    EXPECT_LT((c.Encode(ref, c.Decode(ref, d)) - d).abs().max().item<double>(),
              1e-9);
  }
  // Huge size deltas are clamped at log(1000 / 16) (torchvision's
  // bbox_xform_clip): at most 62.5 times the reference size.
  const torch::Tensor huge = coder.Decode(
      reference,
      torch::tensor(std::vector<double>{0, 0, 100, 100}, torch::kDouble)
          .view({1, 4}));
  EXPECT_NEAR(huge[0][2].item<double>() - huge[0][0].item<double>(), 625.0,
              1e-9);
}

TEST(ClipBoxes, ClampsToTheImage) {
  const torch::Tensor clipped =
      ClipBoxes(Boxes({{-5, -1, 700, 50}, {10, 200, 20, 300}}), 640, 192);
  EXPECT_TRUE(
      torch::equal(clipped, Boxes({{0, 0, 640, 50}, {10, 192, 20, 192}})));
}

// ---------------------------------------------------------------- RoiAlign

// f(x, y) = a + b x + c y at pixel index (x, y) of channel c of image i. In
// the aligned convention pixel index x has its centre at input pixel
// (x + 1/2) / spatial_scale, so bilinear sampling of a linear map is exact and
// a bin's average is the value at the bin centre.
struct LinearMap {
  double a, b, c;
  double operator()(double x, double y) const { return a + b * x + c * y; }
};

torch::Tensor LinearFeatures(const std::vector<std::vector<LinearMap>>& maps,
                             int64_t height,
                             int64_t width) {
  const int64_t batch = maps.size(), channels = maps[0].size();
  torch::Tensor f =
      torch::zeros({batch, channels, height, width}, torch::kDouble);
  auto acc = f.accessor<double, 4>();
  for (int64_t i = 0; i < batch; ++i) {
    for (int64_t c = 0; c < channels; ++c) {
      for (int64_t y = 0; y < height; ++y) {
        for (int64_t x = 0; x < width; ++x) acc[i][c][y][x] = maps[i][c](x, y);
      }
    }
  }
  return f;
}

TEST(RoiAlign, BinAveragesOfALinearMapAreTheBinCentreValues) {
  const std::vector<std::vector<LinearMap>> maps = {
      {{1.0, 0.5, -0.25}, {-2.0, 0.1, 0.3}},
      {{3.0, -0.7, 0.2}, {0.5, 0.05, -0.4}},
  };
  const int64_t height = 20, width = 24;
  const torch::Tensor features = LinearFeatures(maps, height, width);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> start(0.5, 12.0);
  std::uniform_real_distribution<double> size(1.0, 10.0);
  for (double scale : {1.0, 0.5, 0.25}) {
    for (int64_t output_size : {2, 3, 7}) {
      for (int64_t sampling_ratio : {1, 2, 3}) {
        SCOPED_TRACE(::testing::Message()
                     << "scale " << scale << " output " << output_size
                     << " sampling " << sampling_ratio);
        // Boxes in feature-index units inside [0.5, W - 0.5] (no border
        // clamping), converted to input pixels; interleaved batch indices.
        const int64_t k = 6;
        torch::Tensor boxes = torch::zeros({k, 4}, torch::kDouble);
        std::vector<int64_t> batch(k);
        std::vector<std::array<double, 4>> feature_boxes(k);
        for (int64_t i = 0; i < k; ++i) {
          const double x1 = start(rng), y1 = start(rng) * 0.8 + 0.1;
          const double x2 = std::min(x1 + size(rng), width - 0.5);
          const double y2 = std::min(y1 + size(rng), height - 0.5);
          feature_boxes[i] = {x1, y1, x2, y2};
          for (int c = 0; c < 4; ++c) boxes[i][c] = feature_boxes[i][c] / scale;
          batch[i] = (i * 7 + 1) % 2;
        }
        const torch::Tensor out =
            RoiAlign(features, boxes, torch::tensor(batch, torch::kLong), scale,
                     output_size, sampling_ratio);
        ASSERT_EQ(out.sizes(),
                  torch::IntArrayRef({k, 2, output_size, output_size}));
        auto acc = out.accessor<double, 4>();
        for (int64_t i = 0; i < k; ++i) {
          const auto& fb = feature_boxes[i];
          const double bw = (fb[2] - fb[0]) / output_size,
                       bh = (fb[3] - fb[1]) / output_size;
          for (int64_t c = 0; c < 2; ++c) {
            for (int64_t row = 0; row < output_size; ++row) {
              for (int64_t col = 0; col < output_size; ++col) {
                const double x = fb[0] - 0.5 + (col + 0.5) * bw;
                const double y = fb[1] - 0.5 + (row + 0.5) * bh;
                ASSERT_NEAR(acc[i][c][row][col], maps[batch[i]][c](x, y), 1e-5)
                    << "box " << i << " channel " << c << " bin " << row << ","
                    << col;
              }
            }
          }
        }
      }
    }
  }
}

TEST(RoiAlign, HandComputedBinOnAUnitGrid) {
  // One channel, f = x + 10 y. The box [2, 2, 6, 4] at scale 1, one bin:
  // centre (4, 3) in input pixels = index (3.5, 2.5): 3.5 + 25 = 28.5.
  const std::vector<std::vector<LinearMap>> maps = {
      {LinearMap{0.0, 1.0, 10.0}}};
  const torch::Tensor features = LinearFeatures(maps, 8, 8);
  const torch::Tensor out =
      RoiAlign(features, Boxes({{2, 2, 6, 4}}), torch::zeros({1}, torch::kLong),
               1.0, 1, 2);
  EXPECT_NEAR(out.item<double>(), 28.5, 1e-12);
  // Two bins along x: centres at input x 3 and 5 -> index 2.5 and 4.5.
  const torch::Tensor two =
      RoiAlign(features, Boxes({{2, 2, 6, 4}}), torch::zeros({1}, torch::kLong),
               1.0, 2, 2);
  EXPECT_NEAR(two[0][0][0][0].item<double>(), 2.5 + 10 * 2.0,
              1e-12);  // top half: y index 2
  EXPECT_NEAR(two[0][0][0][1].item<double>(), 4.5 + 10 * 2.0, 1e-12);
  EXPECT_NEAR(two[0][0][1][0].item<double>(), 2.5 + 10 * 3.0, 1e-12);
  // No boxes: an empty output of the right shape.
  EXPECT_EQ(RoiAlign(features, torch::zeros({0, 4}, torch::kDouble),
                     torch::zeros({0}, torch::kLong), 1.0, 7, 2)
                .sizes(),
            torch::IntArrayRef({0, 1, 7, 7}));
}

TEST(RoiAlign, GradientWithRespectToTheFeaturesMatchesFiniteDifferences) {
  torch::manual_seed(5);
  const torch::Tensor base = torch::randn({2, 3, 5, 6}, torch::kDouble);
  // One box well inside, one across the border (clamped samples), one on image
  // 0.
  const torch::Tensor boxes = Boxes(
      {{2.0, 1.5, 9.0, 7.0}, {-3.0, 4.0, 6.0, 11.0}, {5.0, 0.0, 12.0, 9.5}});
  const torch::Tensor batch =
      torch::tensor(std::vector<int64_t>{1, 0, 0}, torch::kLong);
  const torch::Tensor weights = torch::randn({3, 3, 3, 3}, torch::kDouble);
  auto loss = [&](const torch::Tensor& f) {
    return (RoiAlign(f, boxes, batch, 0.5, 3, 2) * weights).sum();
  };
  const torch::Tensor features = base.clone().requires_grad_(true);
  loss(features).backward();
  const torch::Tensor analytic = features.grad();
  ASSERT_GT(analytic.abs().max().item<double>(), 1e-3);
  torch::NoGradGuard no_grad;
  torch::Tensor numeric = torch::zeros_like(base);
  const double h = 1e-6;
  auto flat = numeric.view({-1});
  for (int64_t e = 0; e < base.numel(); ++e) {
    torch::Tensor plus = base.clone(), minus = base.clone();
    plus.view({-1})[e] += h;
    minus.view({-1})[e] -= h;
    flat[e] =
        (loss(plus).item<double>() - loss(minus).item<double>()) / (2 * h);
  }
  EXPECT_LT((analytic - numeric).abs().max().item<double>(), 1e-7);
}

TEST(FpnLevels, MaskRcnnEquationOne) {
  // sqrt(area): 10 -> 2 (clamped), 112 -> 3, 223 -> 3, 224 -> 4, 448 -> 5, 2000
  // -> 5.
  const torch::Tensor boxes = Boxes({{0, 0, 10, 10},
                                     {0, 0, 112, 112},
                                     {0, 0, 223, 223},
                                     {0, 0, 224, 224},
                                     {0, 0, 448, 448},
                                     {0, 0, 1000, 4000}});
  EXPECT_EQ(ToVector(FpnLevels(boxes)),
            (std::vector<int64_t>{2, 3, 3, 4, 5, 5}));
}

TEST(MultiLevelRoiAlign, SmallBoxesUseP2AndBigOnesP5) {
  // Each level is constant = its level number, on an input of 512 x 512.
  std::vector<torch::Tensor> features;
  for (int level = 2; level <= 5; ++level) {
    const int64_t size = 512 >> level;
    features.push_back(torch::full({2, 1, size, size},
                                   static_cast<double>(level), torch::kDouble));
  }
  // Image 1 of P3 reads 30: checks the batch index travels with the box.
  features[1][1].fill_(30.0);
  const torch::Tensor boxes =
      Boxes({{300, 300, 448, 448},  // 148: level 3
             {10, 10, 42, 42},      // 32: level 2
             {0, 0, 500, 500},      // 500: level 5
             {100, 100, 324, 324},  // 224: level 4
             {50, 60, 170, 170},    // ~115: level 3, image 1
             {0, 0, 400, 510}});    // ~452: level 5
  const torch::Tensor batch =
      torch::tensor(std::vector<int64_t>{0, 1, 0, 1, 1, 1}, torch::kLong);
  ASSERT_EQ(ToVector(FpnLevels(boxes)),
            (std::vector<int64_t>{3, 2, 5, 4, 3, 5}));
  const torch::Tensor out = MultiLevelRoiAlign(features, boxes, batch, 4, 2);
  ASSERT_EQ(out.sizes(), torch::IntArrayRef({6, 1, 4, 4}));
  const std::vector<double> expected = {3, 2, 5, 4, 30, 5};
  for (int64_t i = 0; i < 6; ++i) {
    EXPECT_NEAR(out[i].min().item<double>(), expected[i], 1e-12) << "box " << i;
    EXPECT_NEAR(out[i].max().item<double>(), expected[i], 1e-12) << "box " << i;
  }
}

// ---------------------------------------------------------------- matching

TEST(MatchBoxes, LabelsByThresholds) {
  const torch::Tensor iou =
      torch::tensor(std::vector<double>{0.9, 0.5, 0.1, 0.2, 0.0,  //
                                        0.1, 0.6, 0.25, 0.65, 0.0},
                    torch::kDouble)
          .view({2, 5});
  const auto [matched, labels] = MatchBoxes(iou, 0.7, 0.3, false);
  EXPECT_EQ(ToVector(labels), (std::vector<int64_t>{1, -1, 0, -1, 0}));
  const std::vector<int64_t> m = ToVector(matched);
  EXPECT_EQ(m[0], 0);
  EXPECT_EQ(m[1], 1);
  EXPECT_EQ(m[2], 1);
  EXPECT_EQ(m[3], 1);
  // Low quality: each ground truth's best candidate (gt 1: candidate 3) too.
  EXPECT_EQ(ToVector(MatchBoxes(iou, 0.7, 0.3, true).second),
            (std::vector<int64_t>{1, -1, 0, 1, 0}));
}

TEST(MatchBoxes, LowQualityTiesAndZeroOverlap) {
  // gt 0's best value 0.4 is shared by candidates 1 and 2: both positive.
  // gt 1 overlaps nothing: its "best" (0) must not make candidate 0 positive.
  const torch::Tensor iou =
      torch::tensor(std::vector<double>{0.0, 0.4, 0.4, 0.1, 0.0, 0.0, 0.0, 0.0},
                    torch::kDouble)
          .view({2, 4});
  EXPECT_EQ(ToVector(MatchBoxes(iou, 0.7, 0.3, true).second),
            (std::vector<int64_t>{0, 1, 1, 0}));
  // No ground truth: every candidate is background.
  EXPECT_EQ(
      ToVector(MatchBoxes(torch::zeros({0, 3}, torch::kDouble), 0.7, 0.3, true)
                   .second),
      (std::vector<int64_t>{0, 0, 0}));
}

TEST(SampleLabels, CountsAndFractions) {
  torch::manual_seed(1);
  // 100 positives, 300 negatives, 50 ignored, shuffled.
  torch::Tensor labels = torch::cat({torch::ones({100}, torch::kLong),
                                     torch::zeros({300}, torch::kLong),
                                     torch::full({50}, -1, torch::kLong)});
  labels = labels.index_select(0, torch::randperm(450, torch::kLong));
  auto check = [&](const torch::Tensor& l, int64_t batch, double fraction,
                   int64_t want_pos, int64_t want_neg) {
    const auto [pos, neg] = SampleLabels(l, batch, fraction);
    EXPECT_EQ(pos.numel(), want_pos);
    EXPECT_EQ(neg.numel(), want_neg);
    EXPECT_TRUE((l.index_select(0, pos) == 1).all().item<bool>());
    EXPECT_TRUE((l.index_select(0, neg) == 0).all().item<bool>());
    const std::vector<int64_t> p = ToVector(pos), n = ToVector(neg);
    EXPECT_EQ(std::set<int64_t>(p.begin(), p.end()).size(), p.size());
    EXPECT_EQ(std::set<int64_t>(n.begin(), n.end()).size(), n.size());
  };
  check(labels, 64, 0.25, 16, 48);
  check(labels, 256, 0.5, 100, 156);   // positives run out: negatives fill
  check(labels, 1000, 0.5, 100, 300);  // everything
  torch::Tensor few = labels.clone();
  few.masked_fill_(few == 0, -1);
  few[0] = 0;
  few[1] = 0;
  check(few, 64, 0.25, 16, 2);  // negatives run out: the batch is not filled
  // Random subsets, reproducible with the global seed.
  torch::manual_seed(9);
  const torch::Tensor a = SampleLabels(labels, 64, 0.25).first;
  torch::manual_seed(9);
  const torch::Tensor b = SampleLabels(labels, 64, 0.25).first;
  torch::manual_seed(10);
  const torch::Tensor c = SampleLabels(labels, 64, 0.25).first;
  EXPECT_TRUE(torch::equal(a, b));
  EXPECT_FALSE(torch::equal(a, c));
}

}  // namespace
}  // namespace keylift::network
