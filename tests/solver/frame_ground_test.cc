// ApplyFrameGround on frames of cars standing on a tilted plane, each seen
// with a random scale error along its ray (what wrong dims do): the plane of
// the others must take most of each car's scale error out, with a covariance
// that matches the error that is left, and leave alone what it should.
#include "solver/frame_ground.h"

#include <gtest/gtest.h>
#include <Eigen/Eigenvalues>

#include <cmath>
#include <iostream>
#include <optional>
#include <random>
#include <stdexcept>
#include <vector>

namespace keylift {
namespace {

constexpr double kHeight = 1.65;

struct Frame {
  std::vector<FrameGroundObject> objects;
  std::vector<Eigen::Vector3d> truth;  // bottom centres on the plane
};

// Cars at (x, z) on y = h + a x + b z (+ N(0, ground_noise) of height), observed at s * truth with
// log s ~ N(0, scale_sigma); covariance: scale_sigma |p| along the ray, 0.05 m
// across it, 0.1 rad of yaw.
Frame MakeFrame(std::mt19937* rng, int cars, double a, double b, double scale_sigma, double ground_noise = 0.0) {
  std::uniform_real_distribution<double> x(-8.0, 8.0), z(6.0, 45.0);
  std::normal_distribution<double> n(0.0, 1.0);
  Frame f;
  for (int k = 0; k < cars; ++k) {
    const double xk = x(*rng), zk = z(*rng);
    const Eigen::Vector3d t(xk, kHeight + a * xk + b * zk + ground_noise * n(*rng), zk);
    const Eigen::Vector3d p = t * std::exp(scale_sigma * n(*rng));
    const Eigen::Vector3d u = p.normalized();
    Eigen::Matrix4d c = Eigen::Matrix4d::Zero();
    const double along = scale_sigma * p.norm();
    c.topLeftCorner<3, 3>() = along * along * u * u.transpose() +
                              0.05 * 0.05 * (Eigen::Matrix3d::Identity() - u * u.transpose());
    c(3, 3) = 0.01;
    FrameGroundObject o;
    o.box.location_in_cam = p;
    o.box.dims = Dimensions{1.5, 1.6, 3.9};
    o.covariance = c;
    f.objects.push_back(o);
    f.truth.push_back(t);
  }
  return f;
}

TEST(FrameGround, TakesMostOfTheScaleErrorOutWithACalibratedCovariance) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> tilt(-0.0175, 0.0175);  // +-1 degree
  double before = 0.0, after = 0.0, nees = 0.0;
  int count = 0;
  for (int frame = 0; frame < 300; ++frame) {
    // The ground as rough as FrameGroundOptions::height_sigma_m says.
    const Frame f = MakeFrame(&rng, 5, tilt(rng), tilt(rng), 0.07, 0.05);
    const FrameGroundResult r = ApplyFrameGround(f.objects, FrameGroundOptions());
    for (size_t k = 0; k < f.objects.size(); ++k) {
      ASSERT_TRUE(r.applied[k]);
      const Eigen::Vector3d u = f.truth[k].normalized();
      const double error_before = u.dot(f.objects[k].box.location_in_cam - f.truth[k]);
      const double error_after = u.dot(r.boxes[k].location_in_cam - f.truth[k]);
      before += error_before * error_before;
      after += error_after * error_after;
      nees += error_after * error_after / u.dot(r.covariances[k].topLeftCorner<3, 3>() * u);
      // Location and dims scale together: the image stays the same.
      EXPECT_NEAR(r.boxes[k].dims.h / f.objects[k].box.dims.h, r.scale[k], 1e-12);
      ++count;
    }
  }
  std::cout << "along-ray variance left " << after / before << ", NEES " << nees / count << "\n";
  EXPECT_LT(after, 0.6 * before);  // measured 0.47
  // The updated along-ray variance describes the error left (1 is perfect).
  EXPECT_NEAR(nees / count, 1.0, 0.25);
}

TEST(FrameGround, FitsTheTiltAndResistsAnOutlier) {
  std::mt19937 rng(5);
  Frame f = MakeFrame(&rng, 13, 0.01, -0.012, 0.02);
  // A false positive floating 40 % too far: it must not tilt the others' plane.
  f.objects[0].box.location_in_cam *= 1.4;
  Eigen::Vector2d ab;
  Eigen::Matrix2d covariance;
  ASSERT_TRUE(FitFrameGround(f.objects, FrameGroundOptions(), 0, &ab, &covariance));
  EXPECT_NEAR(ab(0), 0.01, 0.006);   // roll: the cars spread little in x
  EXPECT_NEAR(ab(1), -0.012, 0.002);
  // With it, the Cauchy weights keep the plane where the others put it (an
  // unweighted fit moves b by several times this).
  Eigen::Vector2d with_outlier;
  ASSERT_LT(f.objects[0].box.location_in_cam.norm(), FrameGroundOptions().max_distance_m);
  ASSERT_TRUE(FitFrameGround(f.objects, FrameGroundOptions(), -1, &with_outlier, &covariance));
  EXPECT_NEAR(with_outlier(1), ab(1), 5e-4);
  EXPECT_NEAR(with_outlier(0), ab(0), 2e-3);
  // And the outlier itself is pulled back towards the plane of the others,
  // part of the way: its covariance claims 2 % of scale, about what the
  // plane gives at its distance.
  const FrameGroundResult r = ApplyFrameGround(f.objects, FrameGroundOptions());
  ASSERT_TRUE(r.applied[0]);
  EXPECT_LT(r.scale[0], 0.97);
  EXPECT_GT(r.scale[0], 1.0 / 1.4);
}

TEST(FrameGround, LeavesAloneWhatItCannotCorrect) {
  std::mt19937 rng(9);
  Frame f = MakeFrame(&rng, 3, 0.0, 0.0, 0.07);
  FrameGroundOptions options;
  options.min_others = 3;  // two others each: too few
  FrameGroundResult r = ApplyFrameGround(f.objects, options);
  for (size_t k = 0; k < 3; ++k) {
    EXPECT_FALSE(r.applied[k]);
    EXPECT_EQ(r.boxes[k].location_in_cam, f.objects[k].box.location_in_cam);
    EXPECT_EQ(r.scale[k], 1.0);
  }
  // An unusable covariance (not positive definite, NaN) is neither corrected
  // nor used for the others' plane.
  f.objects[0].covariance(0, 0) = std::nan("");
  f.objects[1].covariance = -Eigen::Matrix4d::Identity();
  r = ApplyFrameGround(f.objects, FrameGroundOptions());
  EXPECT_FALSE(r.applied[0]);
  EXPECT_FALSE(r.applied[1]);
  EXPECT_FALSE(r.applied[2]);  // its only others are the two above
  // Objects marked fit = false take the plane but do not make it: wherever
  // car 3 is, the others come out the same.
  Frame g = MakeFrame(&rng, 4, 0.0, 0.0, 0.07);
  g.objects[3].fit = false;
  const FrameGroundResult before_move = ApplyFrameGround(g.objects, FrameGroundOptions());
  g.objects[3].box.location_in_cam *= 1.5;
  r = ApplyFrameGround(g.objects, FrameGroundOptions());
  for (int k = 0; k < 3; ++k) EXPECT_EQ(r.boxes[k].location_in_cam, before_move.boxes[k].location_in_cam) << k;
  EXPECT_TRUE(r.applied[3]);
  EXPECT_LT(r.scale[3], 0.95);  // part of the way: its covariance claims 7 % of scale
  FrameGroundOptions bad;
  bad.height_sigma_m = 0.0;
  EXPECT_THROW(bad.Check(), std::invalid_argument);
  bad = FrameGroundOptions();
  bad.min_others = 0;
  EXPECT_THROW(ApplyFrameGround(g.objects, bad), std::invalid_argument);
}

// A car exactly on the plane of the others keeps its place; its covariance
// shrinks along the ray only.
TEST(FrameGround, ACarOnThePlaneStaysAndItsCovarianceShrinksAlongTheRay) {
  std::mt19937 rng(3);
  Frame f = MakeFrame(&rng, 6, 0.005, 0.008, 0.0);  // no scale errors
  for (FrameGroundObject& o : f.objects) {
    const Eigen::Vector3d u = o.box.location_in_cam.normalized();
    const double along = 0.07 * o.box.location_in_cam.norm();
    o.covariance.topLeftCorner<3, 3>() += along * along * u * u.transpose();
  }
  const FrameGroundResult r = ApplyFrameGround(f.objects, FrameGroundOptions());
  for (size_t k = 0; k < f.objects.size(); ++k) {
    ASSERT_TRUE(r.applied[k]);
    EXPECT_NEAR(r.scale[k], 1.0, 0.01);
    const Eigen::Vector3d u = f.objects[k].box.location_in_cam.normalized();
    const Eigen::Vector3d across = u.cross(Eigen::Vector3d::UnitY()).normalized();
    const Eigen::Matrix3d before = f.objects[k].covariance.topLeftCorner<3, 3>();
    const Eigen::Matrix3d after = r.covariances[k].topLeftCorner<3, 3>();
    EXPECT_LT(u.dot(after * u), 0.85 * u.dot(before * u));
    EXPECT_NEAR(across.dot(after * across), across.dot(before * across), 1e-9);
  }
}

// FrameGroundObject::reported_covariance: the plane fit and the gain weigh
// the objects' covariance, the result reports the other one through the same
// update, (I - K H) C' (I - K H)' + K R K', affine in C'; an object the
// plane does not correct returns it as given.
TEST(FrameGround, ReportedCovarianceKeepsTheBoxesAndGoesThroughTheSameUpdate) {
  std::mt19937 rng(9);
  Frame f = MakeFrame(&rng, 6, 0.004, -0.006, 0.05);
  FrameGroundObject far = f.objects[0];
  far.box.location_in_cam *= 80.0 / far.box.location_in_cam.norm();  // beyond max_distance_m
  f.objects.push_back(far);
  const FrameGroundResult plain = ApplyFrameGround(f.objects, FrameGroundOptions());
  // The widening along each ray, times 0, 1 and 2.
  std::vector<FrameGroundResult> widened;
  for (const double times : {0.0, 1.0, 2.0}) {
    std::vector<FrameGroundObject> objects = f.objects;
    for (FrameGroundObject& o : objects) {
      const Eigen::Vector3d u = o.box.location_in_cam.normalized();
      Eigen::Matrix4d extra = Eigen::Matrix4d::Zero();
      extra.topLeftCorner<3, 3>() = times * std::pow(0.04 * o.box.location_in_cam.norm(), 2) * u * u.transpose();
      extra(3, 3) = times * 0.02;
      o.reported_covariance = o.covariance + extra;
    }
    widened.push_back(ApplyFrameGround(objects, FrameGroundOptions()));
  }
  const size_t last = f.objects.size() - 1;
  ASSERT_FALSE(plain.applied[last]);
  for (size_t k = 0; k < f.objects.size(); ++k) {
    ASSERT_EQ(plain.applied[k], k != last) << k;
    for (const FrameGroundResult& w : widened) {
      ASSERT_EQ(w.applied[k], plain.applied[k]);
      EXPECT_EQ(w.boxes[k].location_in_cam, plain.boxes[k].location_in_cam) << k;
      EXPECT_EQ(w.scale[k], plain.scale[k]) << k;
    }
    EXPECT_TRUE(widened[0].covariances[k].isApprox(plain.covariances[k], 1e-12)) << k;
    const Eigen::Matrix4d first = widened[1].covariances[k] - widened[0].covariances[k];
    const Eigen::Matrix4d second = widened[2].covariances[k] - widened[1].covariances[k];
    EXPECT_GT(first.norm(), 1e-6) << k;
    EXPECT_LT((second - first).norm(), 1e-9 * first.norm()) << k;
    const Eigen::Vector3d u = f.objects[k].box.location_in_cam.normalized();
    const double added = std::pow(0.04 * f.objects[k].box.location_in_cam.norm(), 2);
    if (k == last) {  // not corrected: the reported covariance as given
      Eigen::Matrix4d expected = f.objects[k].covariance;
      expected.topLeftCorner<3, 3>() += added * u * u.transpose();
      expected(3, 3) += 0.02;
      EXPECT_EQ(widened[1].covariances[k], expected);
    } else {
      // Along the ray the update keeps (1 - k)^2 of the widening, k = H K,
      // with 1 - k = u' C+ u / u' C u at equal measurement sigmas (C+ the
      // plain update's covariance): (I - K H)' u = (1 - k) u.
      const double keep = u.dot(plain.covariances[k].topLeftCorner<3, 3>() * u) /
                          u.dot(f.objects[k].covariance.topLeftCorner<3, 3>() * u);
      ASSERT_GT(keep, 0.0);
      ASSERT_LT(keep, 0.99) << k << ": the plane hardly corrected this car";
      EXPECT_NEAR(u.dot(first.topLeftCorner<3, 3>() * u), keep * keep * added, 1e-9 * added) << k;
    }
  }
}

// FrameGroundOptions::covariance_height_sigma_m: the boxes are those of the
// update with height_sigma_m; the covariance is the Joseph form's, wider along
// the ray the worse the plane is said to be, by a rank-one term (it may then
// exceed the covariance before the ground: the gain trusts the plane more than
// it deserves). With the two sigmas equal it is the plain update's, which the
// other tests check.
TEST(FrameGround, CovarianceHeightSigmaWidensTheCovarianceAndKeepsTheBoxes) {
  std::mt19937 rng(5);
  Frame f = MakeFrame(&rng, 6, 0.005, 0.008, 0.0);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  for (FrameGroundObject& o : f.objects) {
    const Eigen::Vector3d u = o.box.location_in_cam.normalized();
    const double along = 0.07 * o.box.location_in_cam.norm();
    o.covariance.topLeftCorner<3, 3>() += along * along * u * u.transpose();
    // Correlations (lateral with depth, depth with yaw), so that the ray is
    // not an eigenvector of the covariance and K H is not symmetric.
    Eigen::Matrix4d a;
    for (int i = 0; i < 16; ++i) a(i) = 0.15 * uniform(rng);
    o.covariance += a * a.transpose();
  }
  FrameGroundOptions wider;
  wider.covariance_height_sigma_m = 0.2;
  const FrameGroundResult a = ApplyFrameGround(f.objects, FrameGroundOptions());
  const FrameGroundResult c = ApplyFrameGround(f.objects, wider);
  for (size_t k = 0; k < f.objects.size(); ++k) {
    ASSERT_TRUE(a.applied[k] && c.applied[k]);
    EXPECT_EQ(a.boxes[k].location_in_cam, c.boxes[k].location_in_cam);
    EXPECT_EQ(a.boxes[k].dims.h, c.boxes[k].dims.h);
    const Eigen::Vector3d u = f.objects[k].box.location_in_cam.normalized();
    const double narrow = u.dot(a.covariances[k].topLeftCorner<3, 3>() * u);
    const double wide = u.dot(c.covariances[k].topLeftCorner<3, 3>() * u);
    EXPECT_GT(wide, 1.05 * narrow) << k;
    // What the worse plane adds is K K' (R' - R): rank one, positive.
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> added(c.covariances[k] - a.covariances[k]);
    EXPECT_GT(added.eigenvalues()(3), 0.0) << k;
    EXPECT_LT(added.eigenvalues().head<3>().cwiseAbs().maxCoeff(), 1e-9 * added.eigenvalues()(3)) << k;
  }
  FrameGroundOptions middle;
  middle.covariance_height_sigma_m = 0.1;
  const FrameGroundResult m = ApplyFrameGround(f.objects, middle);
  const Eigen::Vector3d u = f.objects[0].box.location_in_cam.normalized();
  const auto along = [&](const FrameGroundResult& r) { return u.dot(r.covariances[0].topLeftCorner<3, 3>() * u); };
  EXPECT_GT(along(m), along(a));
  EXPECT_LT(along(m), along(c));
  FrameGroundOptions bad;
  bad.covariance_height_sigma_m = -0.1;
  EXPECT_THROW(ApplyFrameGround(f.objects, bad), std::invalid_argument);
  bad.covariance_height_sigma_m = std::nan("");
  EXPECT_THROW(ApplyFrameGround(f.objects, bad), std::invalid_argument);
  // With the two sigmas equal the Joseph form is the plain update C - K H C:
  // in information form it adds h h' / r (h = the ray's direction, yaw 0) to
  // C^-1 and nothing else. A Joseph form with K or H misplaced fails this.
  FrameGroundOptions same;
  same.covariance_height_sigma_m = same.height_sigma_m;
  const FrameGroundResult e = ApplyFrameGround(f.objects, same);
  for (size_t k = 0; k < f.objects.size(); ++k) {
    ASSERT_TRUE(e.applied[k]);
    EXPECT_TRUE(e.covariances[k].isApprox(a.covariances[k], 1e-12)) << k;
    Eigen::Vector4d h = Eigen::Vector4d::Zero();
    h.head<3>() = f.objects[k].box.location_in_cam.normalized();
    const Eigen::Matrix4d added = e.covariances[k].inverse() - f.objects[k].covariance.inverse();
    const double along = h.dot(added * h);
    EXPECT_GT(along, 0.0) << k;
    EXPECT_LT((added - along * h * h.transpose()).norm(), 1e-6 * added.norm()) << k;
  }
}

}  // namespace
}  // namespace keylift
