#include "solver/geometry.h"

#include <ceres/jet.h>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "solver/box3d.h"
#include "solver/cad_template.h"

namespace keylift {
namespace {

using Jet4 = ceres::Jet<double, 4>;

TEST(Geometry, RotationYMatchesKittiConvention) {
  // yaw = pi/2: the car's front (+x in the object frame) points to -z
  // (towards the camera) in KITTI's rotation_y convention.
  const Eigen::Vector3d front = RotationY(kPi / 2) * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(front.x(), 0.0, 1e-15);
  EXPECT_NEAR(front.z(), -1.0, 1e-15);
  const Eigen::Matrix3d r = RotationY(0.7);
  EXPECT_LT((r * r.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  EXPECT_NEAR(r.determinant(), 1.0, 1e-15);
}

TEST(Geometry, AlphaAndYawAreInverseAndMatchKittiLabel) {
  // KITTI training/label_2/000001.txt, the Car line: alpha 1.85, location
  // (-16.53, 2.39, 58.49), rotation_y 1.57.
  EXPECT_NEAR(AlphaFromYaw(1.57, -16.53, 58.49), 1.85, 0.005);
  for (double yaw : {-3.1, -1.0, 0.0, 2.0, 3.14159}) {
    const double alpha = AlphaFromYaw(yaw, 4.0, 12.0);
    EXPECT_NEAR(WrapAngle(YawFromAlpha(alpha, 4.0, 12.0) - yaw), 0.0, 1e-12);
    EXPECT_GT(alpha, -kPi);
    EXPECT_LE(alpha, kPi);
  }
}

TEST(Geometry, WrapAngleRange) {
  EXPECT_NEAR(WrapAngle(3 * kPi), kPi, 1e-12);
  EXPECT_NEAR(WrapAngle(-kPi / 2 + 4 * kPi), -kPi / 2, 1e-12);
}

// Every template instantiated with ceres::Jet; its derivative against central
// differences of the double version.
TEST(Geometry, TemplatesInstantiateWithJetAndDifferentiateCorrectly) {
  const Eigen::Matrix<double, 3, 4> p2 = [] {
    Eigen::Matrix<double, 3, 4> p;
    p << 707.0, 0, 604.0, 45.7, 0, 707.0, 180.5, -0.34, 0, 0, 1, 0.005;
    return p;
  }();
  const Eigen::Vector3d k_hat(0.3, -0.8, 0.2);
  const double x0[4] = {2.0, 1.6, 15.0, 0.4};
  auto f = [&](const auto* v) {
    using T = std::remove_cv_t<std::remove_reference_t<decltype(v[0])>>;
    const Eigen::Matrix<T, 3, 1> location(v[0], v[1], v[2]);
    const Eigen::Matrix<T, 3, 1> dims(T(1.5), T(1.6), T(3.9));
    const Eigen::Matrix<T, 3, 1> p = ObjectPointInCamera(location, v[3], dims, k_hat);
    const Eigen::Matrix<T, 2, 1> uv = ProjectPoint(p2, p);
    return Eigen::Matrix<T, 4, 1>(uv(0), uv(1), AlphaFromYaw(v[3], v[0], v[2]),
                                  ProjectiveDepth(p2, p) + WrapAngle(v[3]) +
                                      RotationY(v[3])(0, 2));
  };
  Jet4 xj[4];
  for (int i = 0; i < 4; ++i) xj[i] = Jet4(x0[i], i);
  const Eigen::Matrix<Jet4, 4, 1> out = f(xj);
  const double h = 1e-6;
  for (int i = 0; i < 4; ++i) {
    double xp[4], xm[4];
    std::copy(x0, x0 + 4, xp);
    std::copy(x0, x0 + 4, xm);
    xp[i] += h;
    xm[i] -= h;
    const Eigen::Vector4d numeric = (f(xp) - f(xm)) / (2 * h);
    for (int r = 0; r < 4; ++r) {
      EXPECT_NEAR(out(r).v(i), numeric(r), 1e-5 * std::max(1.0, std::abs(numeric(r))))
          << "output " << r << " parameter " << i;
    }
  }
}

// diag(l, h, w) k_hat with dims stored (h, w, l): x by the length, y by the
// height, z by the width (DESIGN §2), by hand.
TEST(Geometry, KeypointsScaleByLengthHeightWidth) {
  const Dimensions dims{1.5, 2.0, 4.0};  // h, w, l
  const Eigen::Vector3d k_hat(0.25, -0.5, 0.125);
  const Eigen::Vector3d expected(1.0, -0.75, 0.25);  // exact in binary
  EXPECT_EQ(ScaledPointInObject<double>(dims.AsHwl(), k_hat), expected);
  CadTemplate cad;
  cad.keypoints.fill(Eigen::Vector3d::Zero());
  cad.keypoints[kHeadlightL] = k_hat;
  EXPECT_EQ(cad.KeypointInObject(kHeadlightL, dims), expected);
  EXPECT_EQ(cad.KeypointInObject(kWheelFl, dims), Eigen::Vector3d::Zero());
}

TEST(Box3d, ConvertsToAndFromAnIsometry) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(1.0, 1.6, 12.0);
  box.dims = Dimensions{1.5, 1.6, 4.0};
  box.yaw = 2.5;
  const Eigen::Isometry3d cam_from_obj = box.CamFromObj();
  // The same point as PointInCamera (which takes a normalised point).
  const Eigen::Vector3d k_hat(0.3, -0.4, 0.2);
  const Eigen::Vector3d in_obj(box.dims.l * k_hat.x(), box.dims.h * k_hat.y(), box.dims.w * k_hat.z());
  EXPECT_LT((cam_from_obj * in_obj - box.PointInCamera(k_hat)).norm(), 1e-12);
  const Box3d back = Box3d::FromCamFromObj(cam_from_obj, box.dims);
  EXPECT_LT((back.location_in_cam - box.location_in_cam).norm(), 1e-15);
  EXPECT_NEAR(back.yaw, box.yaw, 1e-15);
  Eigen::Isometry3d pitched = cam_from_obj;
  pitched.linear() = pitched.linear() * Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_THROW(Box3d::FromCamFromObj(pitched, box.dims), std::invalid_argument);
}

TEST(Box3d, CornersFollowTheDocumentedOrder) {
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(1.0, 1.65, 10.0);
  box.dims = {1.5, 1.6, 4.0};
  box.yaw = 0.0;
  const auto corners = box.CornersInCamera();
  EXPECT_TRUE(corners[0].isApprox(Eigen::Vector3d(3.0, 1.65, 10.8)));
  EXPECT_TRUE(corners[6].isApprox(Eigen::Vector3d(-1.0, 0.15, 9.2)));
  EXPECT_TRUE(box.CentreInCamera().isApprox(Eigen::Vector3d(1.0, 0.9, 10.0)));
  const Box3d from_alpha = Box3d::FromAlpha(box.location_in_cam, box.dims, box.Alpha());
  EXPECT_NEAR(from_alpha.yaw, box.yaw, 1e-12);
  EXPECT_FALSE((Dimensions{0.0, 1.0, 1.0}).IsValid());
  EXPECT_FALSE((Dimensions{1.0, -1.0, 1.0}).IsValid());
  EXPECT_FALSE((Dimensions{1.0, 1.0, std::nan("")}).IsValid());
}

TEST(Box3d, ProjectedRectangleBoundsTheCornersAndRefusesMirroredOnes) {
  const Camera camera = Camera::KittiDefault();
  Box3d box;
  box.location_in_cam = Eigen::Vector3d(1.0, 1.65, 10.0);
  box.dims = {1.5, 1.6, 4.0};
  box.yaw = 0.4;
  const std::optional<Eigen::Vector4d> rect = ProjectedRectangle(box, camera);
  ASSERT_TRUE(rect.has_value());
  bool touches[4] = {false, false, false, false};
  for (const Eigen::Vector3d& c : box.CornersInCamera()) {
    const Eigen::Vector2d uv = camera.Project(c);
    EXPECT_GE(uv.x(), (*rect)(0));
    EXPECT_GE(uv.y(), (*rect)(1));
    EXPECT_LE(uv.x(), (*rect)(2));
    EXPECT_LE(uv.y(), (*rect)(3));
    touches[0] |= uv.x() == (*rect)(0);
    touches[1] |= uv.y() == (*rect)(1);
    touches[2] |= uv.x() == (*rect)(2);
    touches[3] |= uv.y() == (*rect)(3);
  }
  for (bool t : touches) EXPECT_TRUE(t);
  box.location_in_cam.z() = 1.0;  // the rear corners are behind the camera
  EXPECT_FALSE(ProjectedRectangle(box, camera).has_value());
  box.location_in_cam.z() = 10.0;
  EXPECT_FALSE(ProjectedRectangle(box, camera, 20.0).has_value());
}

}  // namespace
}  // namespace keylift
