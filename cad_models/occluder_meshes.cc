#include "cad_models/occluder_meshes.h"

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

namespace keylift::cad {
namespace {

// A prism over a convex polygon in the (x, z) plane (listed counter-clockwise
// seen from above, i.e. from -y), from y = y_top to y = y_bottom (y_top <
// y_bottom, y down), appended to `mesh`; faces wound CCW from outside.
void AddPrism(const std::vector<Eigen::Vector2d>& polygon_xz,
              double y_top,
              double y_bottom,
              TriangleMesh* mesh) {
  const int n = static_cast<int>(polygon_xz.size());
  const int base = static_cast<int>(mesh->vertices.size());
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& p : polygon_xz) centre += p / n;
  for (double y : {y_top, y_bottom}) {
    for (const Eigen::Vector2d& p : polygon_xz)
      mesh->vertices.emplace_back(static_cast<float>(p.x()), static_cast<float>(y),
                                  static_cast<float>(p.y()));
  }
  const int top_centre = static_cast<int>(mesh->vertices.size());
  mesh->vertices.emplace_back(centre.x(), y_top, centre.y());
  mesh->vertices.emplace_back(centre.x(), y_bottom, centre.y());
  auto add = [&](int a, int b, int c, const Eigen::Vector3d& outward) {
    const Eigen::Vector3d pa = mesh->vertices[a].cast<double>();
    const Eigen::Vector3d normal =
        (mesh->vertices[b].cast<double>() - pa).cross(mesh->vertices[c].cast<double>() - pa);
    if (normal.dot(outward) < 0.0) std::swap(b, c);
    mesh->faces.emplace_back(a, b, c);
  };
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    const Eigen::Vector2d mid = 0.5 * (polygon_xz[i] + polygon_xz[j]) - centre;
    const Eigen::Vector3d side(mid.x(), 0.0, mid.y());
    add(base + i, base + j, base + n + j, side);
    add(base + i, base + n + j, base + n + i, side);
    add(top_centre, base + i, base + j, Eigen::Vector3d(0, -1, 0));
    add(top_centre + 1, base + n + i, base + n + j, Eigen::Vector3d(0, 1, 0));
  }
}

std::vector<Eigen::Vector2d> Rectangle(double x0, double x1, double z0, double z1) {
  return {{x0, z0}, {x1, z0}, {x1, z1}, {x0, z1}};
}

std::vector<Eigen::Vector2d> Octagon(double x0, double x1, double z0, double z1) {
  std::vector<Eigen::Vector2d> polygon;
  const Eigen::Vector2d centre(0.5 * (x0 + x1), 0.5 * (z0 + z1));
  for (int i = 0; i < 8; ++i) {
    // Edges touch the box sides (vertices at 22.5 + 45 k degrees on the
    // circumscribing ellipse).
    const double t = (i + 0.5) * M_PI / 4.0;
    const double r = 0.5 / std::cos(M_PI / 8.0);
    polygon.emplace_back(centre.x() + r * (x1 - x0) * std::cos(t),
                         centre.y() + r * (z1 - z0) * std::sin(t));
  }
  return polygon;
}

}  // namespace

const TriangleMesh& BoxOccluderMesh() {
  static const TriangleMesh mesh = [] {
    TriangleMesh m;
    AddPrism(Rectangle(-0.5, 0.5, -0.5, 0.5), -1.0, 0.0, &m);
    return m;
  }();
  return mesh;
}

const TriangleMesh& PedestrianOccluderMesh() {
  static const TriangleMesh mesh = [] {
    TriangleMesh m;
    AddPrism(Octagon(-0.5, 0.5, -0.5, 0.5), -1.0, 0.0, &m);
    return m;
  }();
  return mesh;
}

const TriangleMesh& CyclistOccluderMesh() {
  static const TriangleMesh mesh = [] {
    TriangleMesh m;
    AddPrism(Rectangle(-0.5, 0.5, -0.15, 0.15), -0.45, 0.0, &m);   // bicycle
    AddPrism(Octagon(-0.25, 0.25, -0.5, 0.5), -1.0, -0.35, &m);     // rider
    return m;
  }();
  return mesh;
}

const TriangleMesh* OccluderMeshForType(const std::string& type) {
  if (type == "Truck" || type == "Tram" || type == "Misc") return &BoxOccluderMesh();
  if (type == "Pedestrian" || type == "Person_sitting") return &PedestrianOccluderMesh();
  if (type == "Cyclist") return &CyclistOccluderMesh();
  return nullptr;
}

}  // namespace keylift::cad
