// Tests on the real KITTI labels and a published result set; they skip when
// KEYLIFT_DATA (e.g. /work/shared/data) is not set.
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "kitti/dataset.h"
#include "kitti/evaluation.h"
#include "kitti/evaluation_io.h"
#include "kitti/image_sets.h"
#include "kitti/label.h"
#include "tests/kitti/test_files.h"

namespace keylift::kitti {
namespace {

std::string DataRoot() {
  const char* root = std::getenv("KEYLIFT_DATA");
  return root ? root : "";
}

#define SKIP_WITHOUT_DATA()                                                       \
  if (DataRoot().empty()) {                                                       \
    GTEST_SKIP() << "KEYLIFT_DATA is not set (e.g. KEYLIFT_DATA=/work/shared/data)"; \
  }

TEST(KittiDataTest, GroundTruthAsResultsGivesHundredOnVal) {
  SKIP_WITHOUT_DATA();
  const Dataset kitti(DataRoot() + "/kitti");
  std::vector<std::string> val = ReadImageSet(kitti.ImageSetPath("val"));
  ASSERT_EQ(val.size(), 3769u);
  val.resize(300);
  testing::TempDir dir;
  std::filesystem::create_directories(dir.Path("results"));
  for (const std::string& id : val) {
    std::vector<Object> objects = ReadLabelFile(kitti.LabelPath(id));
    for (Object& o : objects) o.score = 1.0;
    WriteLabelFile(dir.Path("results/" + id + ".txt"), objects);
  }
  // Every val id is in the split but only 300 have results.
  EvalInputOptions in;
  in.ground_truth = DataRoot() + "/kitti";
  in.results = dir.Path("results");
  in.split_file = kitti.ImageSetPath("val");
  in.num_threads = 2;
  const EvalInput input = LoadEvalInput(in);
  EXPECT_EQ(input.frames.size(), 300u);
  EXPECT_EQ(input.num_split_frames, 3769);
  const auto results = EvaluateSets(input.frames,
                                    {OverlapThresholds::Strict(), OverlapThresholds::Loose()}, 2);
  int checked = 0;
  for (const EvaluationResult& r : results) {
    for (int c = 0; c < kNumEvalClasses; ++c) {
      for (int m = 0; m < kNumEvalMetrics; ++m) {
        const MetricResult& mr = r.results[c][m];
        if (!mr.evaluated) continue;
        for (int d = 0; d < kNumDifficulties; ++d) {
          const PrCurve& curve = mr.curves[d];
          if (curve.num_ground_truth < 41) continue;  // the devkit needs >= 41 gt for 100
          EXPECT_NEAR(curve.ApR11(), 100.0, 1e-9) << c << " " << m << " " << d;
          EXPECT_NEAR(curve.ApR40(), 100.0, 1e-9) << c << " " << m << " " << d;
          if (curve.has_aos) {
            EXPECT_NEAR(curve.AosR40(), 100.0, 1e-9);
          }
          ++checked;
        }
      }
    }
  }
  // Car at least: 3 metrics x 3 difficulties x 2 sets.
  EXPECT_GE(checked, 18);
}

TEST(KittiDataTest, PointGnnValMatchesTheOfficialDevkit) {
  SKIP_WITHOUT_DATA();
  // The official evaluate_object_3d_offline.cpp, run on the same 3769 result
  // files (docs/EVALUATION.md, "Validation on real data"), gives for Car at
  // IoU 0.7 (easy / moderate / hard):
  //   3D  R11 87.8823 78.3329 77.3747   R40 90.8385 82.2890 77.7154
  //   BEV R11 89.8241 88.3035 87.1560   R40 93.1997 89.5888 86.9740
  // Point-GNN's published 87.89 / 78.34 / 77.38 (3D R11) are these under the
  // Python evaluators' `height <= MIN_HEIGHT`, which drops six val Cars that
  // are exactly 40 or 25 px tall.
  EvalInputOptions in;
  in.ground_truth = DataRoot() + "/kitti/training/label_2";
  in.results = DataRoot() + "/predictions/pointgnn_val";
  in.split_file = DataRoot() + "/kitti/ImageSets/val.txt";
  in.num_threads = 2;
  const EvalInput input = LoadEvalInput(in);
  ASSERT_EQ(input.frames.size(), 3769u);
  EvaluationOptions options;
  options.num_threads = 2;
  const EvaluationResult r = Evaluate(input.frames, options);
  const double devkit_3d_r11[3] = {87.8823, 78.3329, 77.3747};
  const double devkit_3d_r40[3] = {90.8385, 82.2890, 77.7154};
  const double devkit_bev_r11[3] = {89.8241, 88.3035, 87.1560};
  const double devkit_bev_r40[3] = {93.1997, 89.5888, 86.9740};
  for (int d = 0; d < 3; ++d) {
    const PrCurve& c3d = r.Get(EvalClass::kCar, EvalMetric::k3d).curves[d];
    const PrCurve& bev = r.Get(EvalClass::kCar, EvalMetric::kBev).curves[d];
    EXPECT_NEAR(c3d.ApR11(), devkit_3d_r11[d], 0.001) << d;
    EXPECT_NEAR(c3d.ApR40(), devkit_3d_r40[d], 0.001) << d;
    EXPECT_NEAR(bev.ApR11(), devkit_bev_r11[d], 0.001) << d;
    EXPECT_NEAR(bev.ApR40(), devkit_bev_r40[d], 0.001) << d;
  }
}

}  // namespace
}  // namespace keylift::kitti
