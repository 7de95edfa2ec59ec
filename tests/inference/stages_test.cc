// Each inference stage alone, on heads made from known boxes
// (heads_test_util.h): no network, no model file.
#include "inference/stages.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "heads_test_util.h"

namespace keylift::inference {
namespace {

using testing::HeadsTemplates;
using testing::MakeBox;
using testing::MakeHeads;
using testing::NearestKeypoints;

std::vector<int> All() {
  std::vector<int> all(kNumKeypoints);
  for (int j = 0; j < kNumKeypoints; ++j) all[j] = j;
  return all;
}

class StagesTest : public ::testing::Test {
 protected:
  const Camera camera_ = Camera::KittiDefault();
  const std::vector<CadTemplate> templates_ = HeadsTemplates();
  const Box3d truth_ = MakeBox(-2.0, 16.0, 0.7);
  std::mt19937 rng_{7};
};

TEST_F(StagesTest, SelectKeypointsUsesTheVisibleOnesAtTheirSigmas) {
  const std::vector<int> visible = NearestKeypoints(truth_, templates_[0], 9);
  const DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, visible, 1.5);
  InferenceOptions options;
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  EXPECT_EQ(s.template_id, 0);
  EXPECT_EQ(s.cut_side_keypoints, 0);
  EXPECT_EQ(s.min_sigma_px, 1.5);
  for (int j = 0; j < kNumKeypoints; ++j) {
    const bool is_visible = std::find(visible.begin(), visible.end(), j) != visible.end();
    EXPECT_EQ(s.used[j], is_visible) << j;
    EXPECT_EQ(s.observation.sigma_px[j], is_visible ? 1.5 : 0.0) << j;
    EXPECT_EQ(s.observation.uv_in_image[j], heads.keypoints[j]);
  }
  EXPECT_EQ(*s.observation.box2d, heads.box2d);
  // The mixture of the classes' dims (geometric, 0.8 / 0.2), or the argmax class's.
  EXPECT_NEAR(s.observation.dims.l, truth_.dims.l * std::pow(1.1, 0.2), 1e-12);
  options.dims_mode = DimsMode::kArgmax;
  EXPECT_EQ(SelectKeypoints(heads, camera_, options).observation.dims.l, truth_.dims.l);
  // The orientation: the bins' circular mean at the true alpha, its spread scaled.
  EXPECT_NEAR(std::abs(WrapAngle(s.observation.orientation->alpha - truth_.Alpha())), 0.0, 1e-9);
  options.orientation_sigma_scale = 2.0;
  EXPECT_DOUBLE_EQ(SelectKeypoints(heads, camera_, options).observation.orientation->sigma,
                   2.0 * s.observation.orientation->sigma);
  // The visibility threshold is inclusive.
  options.visibility_threshold = 0.9;
  EXPECT_EQ(SelectKeypoints(heads, camera_, options).used, s.used);
  options.visibility_threshold = 0.95;
  EXPECT_EQ(SelectKeypoints(heads, camera_, options).observation.NumVisible(), 0);
}

TEST_F(StagesTest, SelectKeypointsCapsASigmaAtAThousandTimesTheSmallest) {
  DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, All(), 1.5);
  heads.keypoint_sigma_px[kHeadlightL] = 1e4;
  heads.keypoint_sigma_px[kWheelFl] = 2.0;
  const SelectedObservation s = SelectKeypoints(heads, camera_, InferenceOptions());
  EXPECT_EQ(s.observation.sigma_px[kHeadlightL], 1500.0);
  EXPECT_EQ(s.observation.sigma_px[kWheelFl], 2.0);
}

TEST_F(StagesTest, SelectKeypointsLeavesOutKeypointsNextToACutSide) {
  DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, All(), 1.5);
  // The left side on the image border (cut), the right one placed so that
  // the margin's line (0.3 of the width) falls at the median keypoint.
  std::vector<double> u;
  for (const Eigen::Vector2d& uv : heads.keypoints) u.push_back(uv.x());
  std::nth_element(u.begin(), u.begin() + kNumKeypoints / 2, u.end());
  heads.box2d(0) = 1.0;
  heads.box2d(2) = 1.0 + (u[kNumKeypoints / 2] - 1.0) / 0.3 + 1e-6;
  const double cut_at = heads.box2d(0) + 0.3 * (heads.box2d(2) - heads.box2d(0));
  InferenceOptions options;
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  int expected = 0;
  for (int j = 0; j < kNumKeypoints; ++j) {
    const bool near = heads.keypoints[j].x() < cut_at;
    expected += near;
    EXPECT_EQ(s.near_cut_side[j], near) << j;
    EXPECT_EQ(s.used[j], !near) << j;
  }
  ASSERT_GT(expected, 0);
  EXPECT_EQ(s.cut_side_keypoints, expected);
  options.cut_side_margin = 0.0;
  EXPECT_EQ(SelectKeypoints(heads, camera_, options).cut_side_keypoints, 0);
}

TEST_F(StagesTest, LiftObjectIsExactNoiseFreeAndReportsItsFit) {
  const DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, All(), 1.5);
  InferenceOptions options;
  options.dims_mode = DimsMode::kArgmax;
  options.covariance_dims_sigmas = Eigen::Vector3d(0.05, 0.05, 0.05);
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  const LiftedObject lifted = LiftObject(s, heads, templates_[0], camera_, options);
  ASSERT_TRUE(lifted.has_box3d) << lifted.lift.message;
  EXPECT_FALSE(lifted.from_hidden_pair);
  EXPECT_LT((lifted.lift.box.location_in_cam - truth_.location_in_cam).norm(), 1e-6);
  EXPECT_EQ(lifted.lift.keypoints_fitted, kNumKeypoints);
  EXPECT_EQ(lifted.dof, 2 * kNumKeypoints + lifted.lift.fit_box_sides - 3);
  EXPECT_LT(lifted.chi2, 1e-9);
  EXPECT_EQ(lifted.residual_scale, 1.0);
  ASSERT_TRUE(lifted.covariance && lifted.ground_weight);
  EXPECT_EQ(*lifted.covariance, *lifted.ground_weight);
  const Eigen::Vector3d& t = lifted.lift.box.location_in_cam;
  EXPECT_LT((lifted.covariance->topLeftCorner<3, 3>() - lifted.lift.location_covariance - 0.0025 * t * t.transpose())
                .norm(),
            1e-12);
  EXPECT_NEAR((*lifted.covariance)(3, 3), std::pow(s.observation.orientation->sigma, 2), 1e-15);
  EXPECT_NEAR(lifted.depth_sigma_m, std::abs(lifted.lift.depth_m) * std::hypot(lifted.lift.relative_depth_sigma, 0.05),
              1e-12);
  // The pair lift: no fit, no covariance, still the depth sigma.
  options.lift_fit = LiftFit::kPair;
  const LiftedObject pair = LiftObject(s, heads, templates_[0], camera_, options);
  ASSERT_TRUE(pair.has_box3d);
  EXPECT_EQ(pair.lift.keypoints_fitted, 0);
  EXPECT_FALSE(pair.covariance);
  EXPECT_GT(pair.depth_sigma_m, 0.0);
}

TEST_F(StagesTest, LiftObjectWidensTheFitByItsResiduals) {
  // 3 px noise at a stated sigma of 1 px: chi2 / dof ~ 9.
  const DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, All(), 1.0, 3.0, &rng_);
  InferenceOptions options;
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  const LiftedObject lifted = LiftObject(s, heads, templates_[0], camera_, options);
  ASSERT_TRUE(lifted.has_box3d);
  EXPECT_GT(lifted.residual_scale, 3.0);
  EXPECT_EQ(lifted.residual_scale, lifted.lift.residual_scale);
  EXPECT_LT((lifted.covariance->topLeftCorner<3, 3>() - lifted.ground_weight->topLeftCorner<3, 3>() -
             (lifted.residual_scale - 1.0) * lifted.lift.location_covariance)
                .norm(),
            1e-12 * lifted.covariance->norm());
  options.residual_scale = false;
  const LiftedObject plain = LiftObject(s, heads, templates_[0], camera_, options);
  EXPECT_EQ(plain.residual_scale, 1.0);
  EXPECT_EQ(plain.chi2, lifted.chi2);
  EXPECT_EQ(*plain.covariance, *plain.ground_weight);
  EXPECT_LT(plain.depth_sigma_m, lifted.depth_sigma_m);
}

TEST_F(StagesTest, LiftObjectFallsBackToTheMostVisibleHiddenPair) {
  // Wheels and headlights visible, no vertical pair.
  const std::vector<int> visible = {kWheelFl, kWheelFr, kWheelRl, kWheelRr, kHeadlightL, kHeadlightR};
  DetectionHeads heads = MakeHeads(truth_, templates_[0], camera_, visible, 1.5);
  const VerticalPair& surest = kVerticalPairs[2];
  heads.visibility[surest.top] = heads.visibility[surest.bottom] = 0.4;
  heads.keypoint_sigma_px[surest.top] = 1.0;  // surer than every keypoint in use
  InferenceOptions options;
  options.dims_mode = DimsMode::kArgmax;
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  const LiftedObject lifted = LiftObject(s, heads, templates_[0], camera_, options);
  ASSERT_TRUE(lifted.has_box3d) << lifted.lift.message;
  EXPECT_TRUE(lifted.from_hidden_pair);
  EXPECT_EQ(lifted.lift.vertical_pair, 2);
  EXPECT_TRUE(lifted.used[surest.top] && lifted.used[surest.bottom]);
  EXPECT_FALSE(s.used[surest.top]);  // the selection is not edited
  EXPECT_EQ(s.observation.sigma_px[surest.top], 0.0);
  EXPECT_EQ(lifted.observation.sigma_px[surest.top], 1.0);
  EXPECT_EQ(lifted.observation.sigma_px[kWheelFl], 1.5);
  EXPECT_LT((lifted.lift.box.location_in_cam - truth_.location_in_cam).norm(), 1e-6);
  options.hidden_pair_fallback = false;
  const LiftedObject none = LiftObject(s, heads, templates_[0], camera_, options);
  EXPECT_FALSE(none.has_box3d);
  EXPECT_EQ(none.lift.status, LiftStatus::kNoVisiblePair);
}

TEST_F(StagesTest, RefineObjectReportsTheSolversFitAndWidensItsCovariance) {
  const DetectionHeads heads =
      MakeHeads(truth_, templates_[0], camera_, NearestKeypoints(truth_, templates_[0], 10), 1.0, 2.0, &rng_);
  InferenceOptions options;
  options.refine = true;
  options.dims_mode = DimsMode::kArgmax;
  options.refine_options.covariance.compute = true;
  options.covariance_shift_sigmas = Eigen::Vector2d(0.5, 0.5);
  const SelectedObservation s = SelectKeypoints(heads, camera_, options);
  const LiftedObject lifted = LiftObject(s, heads, templates_[0], camera_, options);
  ASSERT_TRUE(lifted.has_box3d);
  const RefinedObject r = RefineObject(lifted, heads, templates_[0], camera_, options);
  ASSERT_TRUE(r.refined) << r.refinement.summary.message;
  EXPECT_LT((r.refinement.box.location_in_cam - truth_.location_in_cam).norm(), 0.5);
  EXPECT_EQ(r.chi2, r.refinement.summary.chi2);
  EXPECT_EQ(r.dof, r.refinement.summary.dof);
  EXPECT_GT(r.residual_scale, 1.5);  // 2 px noise at a stated 1 px
  ASSERT_TRUE(r.covariance && r.ground_weight);
  EXPECT_EQ(*r.ground_weight, *r.refinement.covariance);
  EXPECT_EQ(*r.covariance, *r.refinement.covariance * r.residual_scale);
  // The shift nuisance (0.5 of the median sigma, 1 px) widens the covariance.
  InferenceOptions no_shift = options;
  no_shift.covariance_shift_sigmas.setZero();
  const RefinedObject narrow = RefineObject(lifted, heads, templates_[0], camera_, no_shift);
  ASSERT_TRUE(narrow.covariance);
  EXPECT_GT((*r.ground_weight)(2, 2), (*narrow.ground_weight)(2, 2));
  EXPECT_EQ(narrow.refinement.box.location_in_cam, r.refinement.box.location_in_cam);
}

TEST_F(StagesTest, GroundFrameRescalesTheCarThatIsOffThePlane) {
  InferenceOptions options;
  options.dims_mode = DimsMode::kArgmax;
  options.covariance_dims_sigmas = Eigen::Vector3d(0.06, 0.06, 0.06);
  std::vector<GroundInput> cars;
  std::vector<Box3d> truths;
  for (int k = 0; k < 5; ++k) {
    const Box3d truth = MakeBox(-6.0 + 3.0 * k, 12.0 + 4.0 * k, 0.3 * k);
    DetectionHeads heads = MakeHeads(truth, templates_[0], camera_, All(), 1.0);
    if (k == 2) heads.dims = Dimensions{1.1 * truth.dims.h, 1.1 * truth.dims.w, 1.1 * truth.dims.l};
    const LiftedObject lifted =
        LiftObject(SelectKeypoints(heads, camera_, options), heads, templates_[0], camera_, options);
    ASSERT_TRUE(lifted.covariance);
    cars.push_back({lifted.lift.box, *lifted.covariance, lifted.ground_weight, true});
    truths.push_back(truth);
  }
  const std::vector<std::optional<GroundCorrection>> corrections = GroundFrame(cars, options.frame_ground_options);
  ASSERT_EQ(corrections.size(), cars.size());
  ASSERT_TRUE(corrections[2]);
  EXPECT_LT(corrections[2]->scale, 0.97);
  const double before = (cars[2].box.location_in_cam - truths[2].location_in_cam).norm();
  const double after = (corrections[2]->box.location_in_cam - truths[2].location_in_cam).norm();
  EXPECT_LT(after, 0.5 * before);
  for (int k : {0, 1, 3, 4}) {
    if (corrections[k]) {
      EXPECT_NEAR(corrections[k]->scale, 1.0, 0.02) << k;
    }
  }
}

TEST(Scores, ClassGeometricOrTheirProductAndTheFramesLowestForNone) {
  const std::vector<double> class_scores = {0.9, 0.6, 0.8};
  const std::vector<double> geometric = {0.5, 0.0, 0.25};
  EXPECT_EQ(Scores(class_scores, geometric, ScoreMode::kClass), class_scores);
  const std::vector<double> product = Scores(class_scores, geometric, ScoreMode::kClassGeometric);
  EXPECT_DOUBLE_EQ(product[0], 0.45);
  EXPECT_DOUBLE_EQ(product[1], 0.25 * 0.6);  // the frame's lowest geometric confidence
  EXPECT_DOUBLE_EQ(product[2], 0.2);
  const std::vector<double> alone = Scores(class_scores, geometric, ScoreMode::kGeometric);
  EXPECT_DOUBLE_EQ(alone[0], 0.5);
  EXPECT_DOUBLE_EQ(alone[1], 0.25 * 0.6);
  EXPECT_DOUBLE_EQ(alone[2], 0.25);
  EXPECT_DOUBLE_EQ(Scores({0.7}, {0.0}, ScoreMode::kClassGeometric)[0], 0.7);
  EXPECT_THROW(Scores({0.7}, {}, ScoreMode::kClass), std::invalid_argument);
}

TEST(GeometricConfidence, DepthAndExtentModes) {
  Box3d car = MakeBox(0.0, 20.0, 0.0, Dimensions{1.5, 1.6, 4.0});
  Eigen::Matrix2d c = Eigen::Matrix2d::Zero();
  c(1, 1) = 1.0;  // 1 m along z, the box's width axis at yaw 0
  EXPECT_DOUBLE_EQ(GeometricConfidence(c, car, GeometricConfidenceMode::kDepth), 0.5);
  EXPECT_DOUBLE_EQ(GeometricConfidence(c, car, GeometricConfidenceMode::kExtent), 1.0 / (1.0 + 1.0 / 1.6));
  Eigen::Matrix4d c4 = Eigen::Matrix4d::Zero();
  c4(2, 2) = 1.0;
  EXPECT_DOUBLE_EQ(GeometricConfidence(c4, car, GeometricConfidenceMode::kExtent), 1.0 / (1.0 + 1.0 / 1.6));
  c(0, 0) = std::nan("");
  EXPECT_EQ(GeometricConfidence(c, car, GeometricConfidenceMode::kDepth), 0.0);
}

TEST(InferenceOptions, EnumNamesRoundTripAndBadValuesAreRefused) {
  for (LiftFit v : {LiftFit::kPair, LiftFit::kKeypoints, LiftFit::kKeypointsBox}) {
    LiftFit back = LiftFit::kPair;
    ASSERT_TRUE(StringToLiftFit(LiftFitToString(v), &back));
    EXPECT_EQ(back, v);
  }
  for (ScoreMode v : {ScoreMode::kClass, ScoreMode::kGeometric, ScoreMode::kClassGeometric}) {
    ScoreMode back = ScoreMode::kClass;
    ASSERT_TRUE(StringToScoreMode(ScoreModeToString(v), &back));
    EXPECT_EQ(back, v);
  }
  DimsMode dims = DimsMode::kArgmax;
  EXPECT_TRUE(StringToDimsMode("mixture", &dims));
  EXPECT_EQ(dims, DimsMode::kMixture);
  EXPECT_FALSE(StringToDimsMode("auto", &dims));
  EXPECT_EQ(dims, DimsMode::kMixture);
  GeometricConfidenceMode mode = GeometricConfidenceMode::kExtent;
  EXPECT_TRUE(StringToGeometricConfidenceMode("depth", &mode));
  EXPECT_STREQ(GeometricConfidenceModeToString(mode), "depth");
  InferenceOptions options;
  EXPECT_NO_THROW(options.Check());
  options.cut_side_margin = 0.6;
  EXPECT_THROW(options.Check(), std::invalid_argument);
  options = InferenceOptions();
  options.frame_ground = true;
  options.lift_fit = LiftFit::kPair;
  EXPECT_THROW(options.Check(), std::invalid_argument);
}

}  // namespace
}  // namespace keylift::inference
