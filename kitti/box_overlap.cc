#include "kitti/box_overlap.h"

#include <algorithm>
#include <cmath>

namespace keylift::kitti {

namespace {

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

double SignedArea(const Eigen::Vector2d* p, int n) {
  double twice = 0.0;
  for (int i = 0; i < n; ++i) twice += Cross(p[i], p[(i + 1) % n]);
  return 0.5 * twice;
}

double Ratio(double intersection, double area_a, double area_b, OverlapCriterion criterion) {
  double denominator = 0.0;
  switch (criterion) {
    case OverlapCriterion::kUnion: denominator = area_a + area_b - intersection; break;
    case OverlapCriterion::kFirst: denominator = area_a; break;
    case OverlapCriterion::kSecond: denominator = area_b; break;
  }
  if (!(denominator > 0.0)) return 0.0;
  return intersection / denominator;
}

// Footprint radius bound: boxes farther apart than the sum cannot overlap.
double HalfDiagonal(const Box3d& box) {
  return 0.5 * std::hypot(box.dims.l, box.dims.w);
}

double BevIntersection(const Box3d& a, const Box3d& b) {
  const double dx = a.location_in_cam.x() - b.location_in_cam.x();
  const double dz = a.location_in_cam.z() - b.location_in_cam.z();
  const double reach = HalfDiagonal(a) + HalfDiagonal(b);
  if (dx * dx + dz * dz > reach * reach) return 0.0;
  const auto ca = BevCorners(a);
  const auto cb = BevCorners(b);
  return ConvexIntersectionArea(ca.data(), 4, cb.data(), 4);
}

}  // namespace

double ImageBoxOverlap(const Eigen::Vector4d& a,
                       const Eigen::Vector4d& b,
                       OverlapCriterion criterion) {
  const double w = std::min(a(2), b(2)) - std::max(a(0), b(0));
  const double h = std::min(a(3), b(3)) - std::max(a(1), b(1));
  if (w <= 0.0 || h <= 0.0) return 0.0;
  const double intersection = w * h;
  const double area_a = (a(2) - a(0)) * (a(3) - a(1));
  const double area_b = (b(2) - b(0)) * (b(3) - b(1));
  return Ratio(intersection, area_a, area_b, criterion);
}

std::array<Eigen::Vector2d, 4> BevCorners(const Box3d& box) {
  // R_y maps object (x, z) to camera (c x + s z, −s x + c z).
  const double c = std::cos(box.yaw);
  const double s = std::sin(box.yaw);
  const double hl = 0.5 * box.dims.l;
  const double hw = 0.5 * box.dims.w;
  const double x0 = box.location_in_cam.x();
  const double z0 = box.location_in_cam.z();
  const double obj[4][2] = {{hl, hw}, {hl, -hw}, {-hl, -hw}, {-hl, hw}};
  std::array<Eigen::Vector2d, 4> corners;
  for (int i = 0; i < 4; ++i) {
    corners[i] = Eigen::Vector2d(x0 + c * obj[i][0] + s * obj[i][1],
                                 z0 - s * obj[i][0] + c * obj[i][1]);
  }
  return corners;
}

double ConvexIntersectionArea(const Eigen::Vector2d* a, int num_a,
                              const Eigen::Vector2d* b, int num_b) {
  if (num_a < 3 || num_b < 3) return 0.0;
  // Work on counter-clockwise copies; small fixed buffers (a convex n-gon
  // clipped by an m-gon has at most n + m vertices).
  constexpr int kMax = 32;
  if (num_a + num_b > kMax / 2) return 0.0;
  Eigen::Vector2d subject[kMax], clip[kMax], output[kMax];
  const bool a_ccw = SignedArea(a, num_a) >= 0.0;
  const bool b_ccw = SignedArea(b, num_b) >= 0.0;
  for (int i = 0; i < num_a; ++i) subject[i] = a_ccw ? a[i] : a[num_a - 1 - i];
  for (int i = 0; i < num_b; ++i) clip[i] = b_ccw ? b[i] : b[num_b - 1 - i];
  if (std::fabs(SignedArea(subject, num_a)) <= 0.0 ||
      std::fabs(SignedArea(clip, num_b)) <= 0.0) {
    return 0.0;
  }
  int n = num_a;
  for (int e = 0; e < num_b && n > 0; ++e) {
    const Eigen::Vector2d& p = clip[e];
    const Eigen::Vector2d edge = clip[(e + 1) % num_b] - p;
    int m = 0;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d& cur = subject[i];
      const Eigen::Vector2d& nxt = subject[(i + 1) % n];
      const double side_cur = Cross(edge, cur - p);   // >= 0: inside (left)
      const double side_nxt = Cross(edge, nxt - p);
      if (side_cur >= 0.0) output[m++] = cur;
      if ((side_cur >= 0.0) != (side_nxt >= 0.0)) {
        const double t = side_cur / (side_cur - side_nxt);
        output[m++] = cur + t * (nxt - cur);
      }
    }
    n = m;
    for (int i = 0; i < n; ++i) subject[i] = output[i];
  }
  if (n < 3) return 0.0;
  return std::max(0.0, SignedArea(subject, n));
}

double BevOverlap(const Box3d& a, const Box3d& b, OverlapCriterion criterion) {
  const double intersection = BevIntersection(a, b);
  if (intersection <= 0.0) return 0.0;
  const double area_a = std::fabs(a.dims.l * a.dims.w);
  const double area_b = std::fabs(b.dims.l * b.dims.w);
  return Ratio(intersection, area_a, area_b, criterion);
}

double Box3dOverlap(const Box3d& a, const Box3d& b, OverlapCriterion criterion) {
  // y down, bottom centre: the box spans [y − h, y].
  const double y_bottom = std::min(a.location_in_cam.y(), b.location_in_cam.y());
  const double y_top = std::max(a.location_in_cam.y() - a.dims.h,
                                b.location_in_cam.y() - b.dims.h);
  const double height = y_bottom - y_top;
  if (height <= 0.0) return 0.0;
  const double area = BevIntersection(a, b);
  if (area <= 0.0) return 0.0;
  const double intersection = area * height;
  const double volume_a = std::fabs(a.dims.h * a.dims.w * a.dims.l);
  const double volume_b = std::fabs(b.dims.h * b.dims.w * b.dims.l);
  return Ratio(intersection, volume_a, volume_b, criterion);
}

}  // namespace keylift::kitti
