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

}  // namespace
}  // namespace keylift
