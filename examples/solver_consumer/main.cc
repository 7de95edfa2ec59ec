// Links keylift::solver from an installed keylift and projects a KITTI box.
#include <iostream>

#include <keylift/solver/box3d.h>
#include <keylift/solver/camera.h>

int main() {
  const keylift::Camera camera = keylift::Camera::KittiDefault();
  keylift::Box3d box;
  box.location_in_cam = Eigen::Vector3d(1.0, 1.6, 15.0);
  box.dims = {1.5, 1.6, 3.9};
  box.yaw = 0.3;
  for (const Eigen::Vector3d& c : box.CornersInCamera()) {
    std::cout << camera.Project(c).transpose() << "\n";
  }
  return 0;
}
