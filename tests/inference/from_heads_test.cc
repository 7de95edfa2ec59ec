// FromHeads: the stages of inference/stages.h in order, on heads made from
// known boxes (no network).
#include "inference/from_heads.h"

#include <random>

#include <gtest/gtest.h>

#include "heads_test_util.h"

namespace keylift::inference {
namespace {

using testing::HeadsTemplates;
using testing::MakeBox;
using testing::MakeHeads;
using testing::NearestKeypoints;

// A frame of five cars with 1 px noise; car 2 with dims 10 % too large,
// car 4 below the default score threshold.
std::vector<DetectionHeads> Frame(const Camera& camera, const std::vector<CadTemplate>& templates) {
  std::mt19937 rng(3);
  std::vector<DetectionHeads> heads;
  for (int k = 0; k < 5; ++k) {
    const Box3d truth = MakeBox(-6.0 + 3.0 * k, 12.0 + 4.0 * k, 0.4 * k);
    heads.push_back(MakeHeads(truth, templates[0], camera, NearestKeypoints(truth, templates[0], 9), 1.0, 1.0, &rng));
    if (k == 2) {
      for (Dimensions& d : heads.back().dims_per_class) d = Dimensions{1.1 * d.h, 1.1 * d.w, 1.1 * d.l};
    }
  }
  heads[4].class_score = 0.01;
  return heads;
}

TEST(FromHeads, RunsTheStagesInOrder) {
  const Camera camera = Camera::KittiDefault();
  const std::vector<CadTemplate> templates = HeadsTemplates();
  const std::vector<DetectionHeads> heads = Frame(camera, templates);
  for (const bool refine : {false, true}) {
    SCOPED_TRACE(refine ? "refine" : "lift only");
    InferenceOptions options;
    options.refine = refine;
    options.frame_ground = true;
    options.covariance_dims_sigmas = Eigen::Vector3d(0.06, 0.06, 0.06);
    InferenceTimings timings;
    const std::vector<DetectedObject> objects = FromHeads(heads, templates, camera, options, &timings);
    ASSERT_EQ(objects.size(), 4u);  // car 4 is below the score threshold
    EXPECT_GT(timings.lift_ms, 0.0);
    // The same stages by hand.
    std::vector<GroundInput> cars;
    std::vector<double> class_scores, geometric;
    for (size_t k = 0; k < objects.size(); ++k) {
      const DetectedObject& o = objects[k];
      const SelectedObservation s = SelectKeypoints(heads[k], camera, options);
      EXPECT_EQ(o.selected.used, s.used);
      const LiftedObject lifted = LiftObject(s, heads[k], templates[s.template_id], camera, options);
      ASSERT_TRUE(o.has_box3d());
      EXPECT_EQ(o.lifted.lift.box.location_in_cam, lifted.lift.box.location_in_cam);
      ASSERT_EQ(o.refined.has_value(), refine);
      if (refine) {
        const RefinedObject r = RefineObject(lifted, heads[k], templates[s.template_id], camera, options);
        ASSERT_TRUE(o.is_refined());
        EXPECT_EQ(o.refined->refinement.box.location_in_cam, r.refinement.box.location_in_cam);
        EXPECT_EQ(*o.refined->covariance, *r.covariance);
        cars.push_back({r.refinement.box, *r.covariance, r.ground_weight, true});
      } else {
        cars.push_back({lifted.lift.box, *lifted.covariance, lifted.ground_weight, true});
      }
    }
    const std::vector<std::optional<GroundCorrection>> ground = GroundFrame(cars, options.frame_ground_options);
    for (size_t k = 0; k < objects.size(); ++k) {
      const DetectedObject& o = objects[k];
      ASSERT_EQ(o.ground.has_value(), ground[k].has_value()) << k;
      const Box3d& expected = ground[k] ? ground[k]->box : cars[k].box;
      EXPECT_EQ(o.box().location_in_cam, expected.location_in_cam) << k;
      const Eigen::Matrix4d covariance = ground[k] ? ground[k]->covariance : cars[k].covariance;
      EXPECT_EQ(o.geometric_confidence, GeometricConfidence(covariance, expected, options.geometric_confidence));
      class_scores.push_back(heads[k].class_score);
      geometric.push_back(o.geometric_confidence);
    }
    ASSERT_TRUE(objects[2].ground);
    EXPECT_LT(objects[2].ground->scale, 0.97);  // the car with the wrong dims
    const std::vector<double> scores = Scores(class_scores, geometric, options.score_mode);
    for (size_t k = 0; k < objects.size(); ++k) EXPECT_EQ(objects[k].score, scores[k]);
  }
}

TEST(FromHeads, APairLiftScoresByItsDepthSigma) {
  const Camera camera = Camera::KittiDefault();
  const std::vector<CadTemplate> templates = HeadsTemplates();
  InferenceOptions options;
  options.lift_fit = LiftFit::kPair;
  const std::vector<DetectedObject> objects = FromHeads(Frame(camera, templates), templates, camera, options);
  ASSERT_FALSE(objects.empty());
  for (const DetectedObject& o : objects) {
    ASSERT_TRUE(o.has_box3d());
    EXPECT_FALSE(o.covariance(options));
    const double s = o.lifted.depth_sigma_m;
    EXPECT_EQ(o.geometric_confidence,
              GeometricConfidence(Eigen::Matrix2d(Eigen::Vector2d(0.0, s * s).asDiagonal()), o.box(),
                                  options.geometric_confidence));
    EXPECT_GT(o.geometric_confidence, 0.0);
  }
}

TEST(FromHeads, RefusesWhatItCannotUse) {
  const Camera camera = Camera::KittiDefault();
  const std::vector<CadTemplate> templates = HeadsTemplates();
  std::vector<DetectionHeads> heads = Frame(camera, templates);
  EXPECT_THROW(FromHeads(heads, templates, Camera(camera.projection()), InferenceOptions()), std::invalid_argument);
  EXPECT_THROW(FromHeads(heads, {templates[0]}, camera, InferenceOptions()), std::invalid_argument);
  InferenceOptions bad;
  bad.visibility_threshold = 1.0;
  EXPECT_THROW(FromHeads(heads, templates, camera, bad), std::invalid_argument);
  InferenceOptions all;
  all.score_threshold = 0.0;
  EXPECT_EQ(FromHeads(heads, templates, camera, all).size(), heads.size());
  EXPECT_TRUE(FromHeads({}, templates, camera, InferenceOptions()).empty());
}

}  // namespace
}  // namespace keylift::inference
