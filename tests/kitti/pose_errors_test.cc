#include "kitti/pose_errors.h"

#include <cmath>

#include <gtest/gtest.h>

#include "tests/kitti/eval_test_util.h"

namespace keylift::kitti {
namespace {

using testing::MakeObject;

TEST(PoseErrorsTest, HandComputedMeans) {
  EvalFrame f;
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
  f.ground_truth.push_back(MakeObject("Car", 300, 100, 50, 5, 20));
  f.ground_truth.push_back(MakeObject("Van", 500, 100, 50, 9, 20));  // not a candidate
  Object a = MakeObject("Car", 102, 100, 50, 0, 20, 0.9);  // matches gt 0
  a.box.dims = Dimensions{1.7, 1.5, 4.5};                  // errors 0.2, 0.1, 0.5
  a.box.yaw = 0.3;
  Object b = MakeObject("Car", 300, 101, 50, 5, 20, 0.8);  // matches gt 1
  b.box.dims = Dimensions{1.4, 1.6, 3.5};                  // errors 0.1, 0.0, 0.5
  b.box.yaw = 3.0;                                         // error 3.0, mod pi 0.1416
  Object c = MakeObject("Car", 500, 100, 50, 9, 20, 0.7);  // on the Van: unmatched
  Object far = MakeObject("Car", 900, 100, 50, 20, 20, 0.6);  // on nothing
  f.detections = {c, b, far, a};
  const PoseErrors e = ComputePoseErrors({f}, {});
  EXPECT_EQ(e.num_detections, 4);
  EXPECT_EQ(e.num_ground_truth, 2);
  EXPECT_EQ(e.num_matched, 2);
  EXPECT_NEAR(e.mean_abs_h, (0.2 + 0.1) / 2, 1e-12);
  EXPECT_NEAR(e.mean_abs_w, (0.1 + 0.0) / 2, 1e-12);
  EXPECT_NEAR(e.mean_abs_l, (0.5 + 0.5) / 2, 1e-12);
  EXPECT_NEAR(e.mean_abs_orientation, (0.3 + 3.0) / 2, 1e-12);
  EXPECT_NEAR(e.mean_abs_orientation_mod_pi, (0.3 + (kPi - 3.0)) / 2, 1e-12);
}

TEST(PoseErrorsTest, GreedyByScoreAndWrappedOrientation) {
  // Two detections on one gt: the higher score takes it, whatever the order.
  EvalFrame f;
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
  f.ground_truth.back().box.yaw = 3.1;
  Object low = MakeObject("Car", 100, 100, 50, 0, 20, 0.1);
  low.box.yaw = 3.1;
  Object high = MakeObject("Car", 101, 100, 50, 0, 20, 0.9);
  high.box.yaw = -3.1;  // 2 pi - 6.2 = 0.0832 away once wrapped
  f.detections = {low, high};
  const PoseErrors e = ComputePoseErrors({f}, {});
  EXPECT_EQ(e.num_matched, 1);
  EXPECT_NEAR(e.mean_abs_orientation, 2 * kPi - 6.2, 1e-12);
  // At min IoU 0.99 the high-score box (IoU 39/41) no longer qualifies and
  // the identical low-score one is matched instead.
  PoseErrorOptions strict;
  strict.min_iou = 0.99;
  const PoseErrors s = ComputePoseErrors({f}, strict);
  EXPECT_EQ(s.num_matched, 1);
  EXPECT_NEAR(s.mean_abs_orientation, 0.0, 1e-12);
  // Nothing above the IoU: nothing matched, means stay 0.
  f.detections = {MakeObject("Car", 130, 100, 50, 0, 20, 0.5)};
  const PoseErrors none = ComputePoseErrors({f}, {});
  EXPECT_EQ(none.num_matched, 0);
  EXPECT_EQ(none.mean_abs_h, 0.0);
  PoseErrorOptions bad;
  bad.min_iou = 0.0;
  EXPECT_THROW(ComputePoseErrors({f}, bad), std::invalid_argument);
}

// A 2D-only row (dims -1, location -1000, yaw -10: a detection whose lift
// failed) is no estimate of size or yaw: it is counted, never matched, and
// the 3D detection under it is matched instead.
TEST(PoseErrorsTest, TwoDOnlyRowsAreNotMatched) {
  EvalFrame f;
  f.ground_truth.push_back(MakeObject("Car", 100, 100, 50, 0, 20));
  Object flat = MakeObject("Car", 100, 100, 50, 0, 20, 0.9);
  flat.box.dims = Dimensions{-1, -1, -1};
  flat.box.location_in_cam = Eigen::Vector3d(-1000, -1000, -1000);
  flat.box.yaw = -10;
  Object real = MakeObject("Car", 102, 100, 50, 0, 20, 0.5);
  real.box.dims = Dimensions{1.7, 1.5, 4.5};
  f.detections = {flat, real};
  const PoseErrors e = ComputePoseErrors({f}, {});
  EXPECT_EQ(e.num_detections, 2);
  EXPECT_EQ(e.num_without_3d, 1);
  EXPECT_EQ(e.num_matched, 1);
  const Dimensions gt = f.ground_truth[0].box.dims;
  EXPECT_NEAR(e.mean_abs_h, std::fabs(1.7 - gt.h), 1e-12);
  EXPECT_NEAR(e.mean_abs_l, std::fabs(4.5 - gt.l), 1e-12);
  EXPECT_FALSE(HasBox3d(flat));
  EXPECT_TRUE(HasBox3d(real));
  Object far = real;
  far.box.location_in_cam.x() = -1000;  // the devkit's "no BEV" marker alone
  EXPECT_FALSE(HasBox3d(far));
}

}  // namespace
}  // namespace keylift::kitti
