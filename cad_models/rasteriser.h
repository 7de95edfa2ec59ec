// Z-buffer rasteriser for triangle meshes under a 3x4 projection (KITTI P2).
// One place renders everything: keypoint visibility for `keylift label` and the
// synthetic scenes of synth/ both call Rasterise().
//
// Pixel convention (OpenCV): pixel (x, y) has its centre at image coordinates
// (x, y) and covers [x - 1/2, x + 1/2) x [y - 1/2, y + 1/2). A pixel is drawn
// when its centre is inside the projected triangle (top-left fill rule).
// Triangles crossing the near plane are clipped in camera space, so meshes
// that extend behind the camera (a ground plane) render correctly.
//
// Example:
//   keylift::cad::RenderBuffers buffers;
//   keylift::cad::Rasterise({instance}, camera, 1242, 375, &buffers);
//   float z = buffers.depth[y * buffers.width + x];  // +inf where empty
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <limits>
#include <vector>

#include "solver/box3d.h"
#include "solver/camera.h"

namespace keylift::cad {

struct TriangleMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<Eigen::Vector3i>
      faces;  // indices into vertices, CCW from outside
};

// vertex_in_cam = rotation * diag(scale) * vertex + translation.
struct MeshInstance {
  const TriangleMesh* mesh = nullptr;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();
  int32_t instance_id = 0;  // written to RenderBuffers::instance_id, >= 0
};

// A mesh normalised like a CAD template (DESIGN §2: origin at the bottom
// centre, x by length, y by height, z by width) placed as `box`: rotation
// R_y(yaw), translation location_in_cam, scale (l, h, w). The instance keeps
// the pointer: `mesh` must outlive it.
MeshInstance InstanceInBox(const TriangleMesh* mesh, const Box3d& box, int32_t instance_id);

struct RenderBuffers {
  int width = 0;
  int height = 0;
  // Row-major, width * height each.
  std::vector<float> depth;  // camera-0 z of the nearest surface, +inf if none
  std::vector<int32_t> instance_id;  // MeshInstance::instance_id, -1 if none
  std::vector<int32_t>
      face_id;  // face index within that instance's mesh, -1 if none

  static constexpr float kEmptyDepth = std::numeric_limits<float>::infinity();
  int index(int x, int y) const { return y * width + x; }
};

struct RasteriserOptions {
  // Threads over horizontal tiles; 0 = std::thread::hardware_concurrency().
  int num_threads = 1;
  // Camera-space near plane (projective depth), metres.
  double near_plane = 0.05;
  // Skip faces seen from behind (faces are CCW from outside, TriangleMesh),
  // for closed meshes only: an open mesh (a plane, a mesh with its windows
  // removed) would show holes. A mirroring instance (det(rotation * scale)
  // < 0) is handled.
  bool cull_back_faces = false;
  void Check() const;
};

// Renders all instances into freshly sized buffers. Throws
// std::invalid_argument for width/height <= 0, a side > 65536 or more than
// INT_MAX pixels, a null mesh, out-of-range face indices or a non-finite
// vertex/pose.
void Rasterise(const std::vector<MeshInstance>& instances,
               const Camera& camera,
               int width,
               int height,
               RenderBuffers* buffers,
               const RasteriserOptions& options = RasteriserOptions());

}  // namespace keylift::cad
