#include "solver/camera.h"

#include <gtest/gtest.h>

namespace keylift {
namespace {

TEST(Camera, BackProjectInvertsProjectWithTranslationColumn) {
  const Camera camera = Camera::KittiDefault();
  const Eigen::Vector3d point_in_cam(3.2, 1.1, 17.5);
  const Eigen::Vector2d uv_in_image = camera.Project(point_in_cam);
  const Eigen::Vector3d back = camera.BackProject(uv_in_image, point_in_cam.z());
  EXPECT_LT((back - point_in_cam).norm(), 1e-12);
  // Dropping the translation column would move the pixel by f * t_x / z.
  const Eigen::Vector3d h = camera.intrinsics() * point_in_cam;
  EXPECT_GT((h.head<2>() / h(2) - uv_in_image).norm(), 2.0);
}

TEST(Camera, RejectsSingularAndNonFinite) {
  Eigen::Matrix<double, 3, 4> p = Camera::KittiDefault().projection();
  p(0, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(Camera{p}, std::invalid_argument);
  p = Eigen::Matrix<double, 3, 4>::Zero();
  p(2, 2) = 1.0;
  EXPECT_THROW(Camera{p}, std::invalid_argument);
}

TEST(Camera, RefusesImplausibleProjectionsInOneLine) {
  const Eigen::Matrix<double, 3, 4> kitti = Camera::KittiDefault().projection();
  auto expect_refused = [](const Eigen::Matrix<double, 3, 4>& p, const std::string& needle) {
    try {
      Camera camera(p);
      ADD_FAILURE() << "accepted " << p;
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(needle), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    }
  };
  Eigen::Matrix<double, 3, 4> p = kitti;
  p(0, 0) = -1e-3;  // a negative focal length flips the axis; its magnitude counts
  expect_refused(p, "focal length fx = -0.001 px is not in +-[1, 100000]");
  p(0, 0) = -kitti(0, 0);
  EXPECT_NO_THROW(Camera{p});
  p = kitti;
  p(0, 3) = 1e300;  // t_x = 1e300 / f
  expect_refused(p, "translation t_x = 1.41433e+297 m is beyond +-100 m");
  p = kitti;
  p(1, 2) = 3e5;
  expect_refused(p, "principal point cy = 300000 px is beyond +-100000 px");
  p = kitti;
  p(1, 1) = 2e5;
  expect_refused(p, "focal length fy = 200000 px");
  p = kitti;
  p(0, 0) = std::numeric_limits<double>::quiet_NaN();
  expect_refused(p, "non-finite");
  // A projective scale is not a focal length: 2 * P is the same camera.
  EXPECT_NO_THROW(Camera(2.0 * kitti));
  EXPECT_DOUBLE_EQ(Camera(2.0 * kitti).translation().x(), Camera(kitti).translation().x());
}

TEST(Camera, CarriesItsImageSize) {
  const Camera kitti = Camera::KittiDefault();
  EXPECT_TRUE(kitti.has_image_size());
  EXPECT_EQ(kitti.image_width(), 1242);
  EXPECT_EQ(kitti.image_height(), 375);
  const Camera bare(kitti.projection());
  EXPECT_FALSE(bare.has_image_size());
  EXPECT_EQ(bare.image_width(), 0);
  const Camera other = bare.WithImageSize(1920, 1080);
  EXPECT_EQ(other.image_width(), 1920);
  EXPECT_EQ(other.image_height(), 1080);
  EXPECT_EQ(other.projection(), kitti.projection());
  try {
    Camera(kitti.projection(), 0, 375);
    ADD_FAILURE() << "no error for width 0";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("0x375"), std::string::npos) << e.what();
  }
  EXPECT_THROW(bare.WithImageSize(100000, 100000), std::invalid_argument);
}

}  // namespace
}  // namespace keylift
