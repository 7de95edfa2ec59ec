#include "cad_models/rasteriser.h"

#include <Eigen/LU>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "solver/geometry.h"

namespace keylift::cad {

namespace {

// Sub-pixel precision of the snapped vertex coordinates (GPU style): 8 bits.
// Edge functions are then exact int64 arithmetic, so the top-left rule is
// exact and two triangles sharing an edge never both miss (or both take) a
// pixel centre on it.
constexpr int kSubPixelBits = 8;
constexpr int64_t kSubPixel = int64_t{1} << kSubPixelBits;
// Triangles are clipped to the image grown by this margin (pixels) on every
// side, so snapped coordinates stay below 2^22 * 2^8 and edge products below
// 2^61: no int64 overflow whatever the geometry.
constexpr double kGuardBand = 8192.0;
// Rows per tile. Tiles are the unit of work of the threads.
constexpr int kTileRows = 16;
// Largest image side; keeps the snapped coordinates in the range above.
constexpr int kMaxImageSide = 1 << 16;

// Homogeneous image point h = P * [X; 1]: pixel = h.xy / h.z, h.z is the
// projective depth.
using Homogeneous = Eigen::Vector3d;

struct ScreenTriangle {
  int64_t x[3];
  int64_t y[3];
  double inv_w[3];  // 1 / projective depth, affine in screen space
  int32_t instance_id;
  int32_t face_id;
  int min_x, max_x, min_y, max_y;  // pixel bounding box, clamped to the image
};

// Plane a*h.x + b*h.y + c*h.z >= 0 in homogeneous image coordinates.
struct ClipPlane {
  double a, b, c;
  double Distance(const Homogeneous& h) const {
    return a * h.x() + b * h.y() + c * h.z();
  }
};

// Sutherland-Hodgman against one plane; `out` is overwritten.
void ClipPolygon(const std::vector<Homogeneous>& in,
                 const ClipPlane& plane,
                 std::vector<Homogeneous>* out) {
  out->clear();
  const size_t n = in.size();
  for (size_t i = 0; i < n; ++i) {
    const Homogeneous& a = in[i];
    const Homogeneous& b = in[(i + 1) % n];
    const double da = plane.Distance(a);
    const double db = plane.Distance(b);
    if (da >= 0.0) out->push_back(a);
    if ((da >= 0.0) != (db >= 0.0)) {
      const double t = da / (da - db);
      out->push_back(a + t * (b - a));
    }
  }
}

// Round half away from zero, inline (std::llround is a libm call); the
// guard band keeps |v| far below 2^62.
inline int64_t RoundToInt64(double v) {
  return static_cast<int64_t>(v >= 0.0 ? v + 0.5 : v - 0.5);
}

std::string Describe(int instance_index, int32_t instance_id) {
  std::ostringstream s;
  s << "instance " << instance_index << " (id " << instance_id << ")";
  return s.str();
}

class TriangleSetup {
 public:
  TriangleSetup(int width,
                int height,
                double near_plane,
                std::vector<ScreenTriangle>* triangles)
      : width_(width),
        height_(height),
        near_plane_(near_plane),
        // Guard band around the image, as planes through the camera centre.
        planes_{{1.0, 0.0, kGuardBand},
                {-1.0, 0.0, (width - 1) + kGuardBand},
                {0.0, 1.0, kGuardBand},
                {0.0, -1.0, (height - 1) + kGuardBand}},
        triangles_(triangles) {}

  void set_cull_sign(int sign) { cull_sign_ = sign; }

  void AddFace(const Homogeneous& a,
               const Homogeneous& b,
               const Homogeneous& c,
               int32_t instance_id,
               int32_t face_id) {
    const Homogeneous v[3] = {a, b, c};
    bool inside = true;
    for (const Homogeneous& h : v) {
      if (!(h.z() >= near_plane_)) inside = false;
      for (int p = 0; p < 4 && inside; ++p) {
        if (planes_[p].Distance(h) < 0.0) inside = false;
      }
    }
    if (inside) {
      AddTriangle(a, b, c, instance_id, face_id);
      return;
    }
    poly_a_.assign(v, v + 3);
    // Near plane: h.z - near >= 0. It cannot be written as a homogeneous
    // plane through the origin, so it gets its own pass.
    poly_b_.clear();
    for (size_t i = 0; i < poly_a_.size(); ++i) {
      const Homogeneous& p = poly_a_[i];
      const Homogeneous& q = poly_a_[(i + 1) % poly_a_.size()];
      const double dp = p.z() - near_plane_;
      const double dq = q.z() - near_plane_;
      if (dp >= 0.0) poly_b_.push_back(p);
      if ((dp >= 0.0) != (dq >= 0.0)) {
        const double t = dp / (dp - dq);
        poly_b_.push_back(p + t * (q - p));
      }
    }
    for (int p = 0; p < 4 && poly_b_.size() >= 3; ++p) {
      ClipPolygon(poly_b_, planes_[p], &poly_a_);
      poly_b_.swap(poly_a_);
    }
    for (size_t i = 2; i < poly_b_.size(); ++i) {
      AddTriangle(poly_b_[0], poly_b_[i - 1], poly_b_[i], instance_id, face_id);
    }
  }

 private:
  void AddTriangle(const Homogeneous& a,
                   const Homogeneous& b,
                   const Homogeneous& c,
                   int32_t instance_id,
                   int32_t face_id) {
    ScreenTriangle t;
    const Homogeneous* v[3] = {&a, &b, &c};
    for (int i = 0; i < 3; ++i) {
      const double w = v[i]->z();
      t.x[i] = RoundToInt64(v[i]->x() / w * kSubPixel);
      t.y[i] = RoundToInt64(v[i]->y() / w * kSubPixel);
      t.inv_w[i] = 1.0 / w;
    }
    const int64_t area = (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) -
                         (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
    if (area == 0) return;
    // A face CCW from outside that faces the camera has area < 0 here
    // (image y points down); cull_sign_ is +1 to drop area > 0, -1 for a
    // mirroring instance, 0 to keep both sides.
    if (cull_sign_ != 0 && (area > 0) == (cull_sign_ > 0)) return;
    if (area < 0) {  // one orientation for the edge functions
      std::swap(t.x[1], t.x[2]);
      std::swap(t.y[1], t.y[2]);
      std::swap(t.inv_w[1], t.inv_w[2]);
    }
    const int64_t min_x = std::min({t.x[0], t.x[1], t.x[2]});
    const int64_t max_x = std::max({t.x[0], t.x[1], t.x[2]});
    const int64_t min_y = std::min({t.y[0], t.y[1], t.y[2]});
    const int64_t max_y = std::max({t.y[0], t.y[1], t.y[2]});
    // Pixel centres p * kSubPixel inside [min, max] (arithmetic shifts
    // floor towards -inf).
    auto floor_div = [](int64_t v) { return v >> kSubPixelBits; };
    auto ceil_div = [](int64_t v) { return -((-v) >> kSubPixelBits); };
    t.min_x = static_cast<int>(std::max<int64_t>(0, ceil_div(min_x)));
    t.max_x = static_cast<int>(std::min<int64_t>(width_ - 1, floor_div(max_x)));
    t.min_y = static_cast<int>(std::max<int64_t>(0, ceil_div(min_y)));
    t.max_y =
        static_cast<int>(std::min<int64_t>(height_ - 1, floor_div(max_y)));
    if (t.min_x > t.max_x || t.min_y > t.max_y) return;
    t.instance_id = instance_id;
    t.face_id = face_id;
    triangles_->push_back(t);
  }

  int width_;
  int height_;
  double near_plane_;
  int cull_sign_ = 0;
  ClipPlane planes_[4];
  std::vector<ScreenTriangle>* triangles_;
  std::vector<Homogeneous> poly_a_;
  std::vector<Homogeneous> poly_b_;
};

// Draws the part of a triangle that lies in rows [row_begin, row_end).
// Edge function of edge a->b at p: (b.x - a.x)(p.y - a.y) - (b.y - a.y)(p.x -
// a.x), positive inside after the orientation fix. Top-left rule: a centre
// exactly on an edge is drawn only for a left edge (b.y < a.y) or a top edge
// (b.y == a.y, b.x > a.x), image y pointing down.
void DrawTriangle(const ScreenTriangle& t,
                  int row_begin,
                  int row_end,
                  double depth_scale,
                  double depth_offset,
                  RenderBuffers* buffers) {
  const int y0 = std::max(t.min_y, row_begin);
  const int y1 = std::min(t.max_y, row_end - 1);
  if (y0 > y1) return;
  int64_t step_x[3], step_y[3], row_value[3], bias[3];
  const int64_t px0 = int64_t{t.min_x} * kSubPixel;
  const int64_t py0 = int64_t{y0} * kSubPixel;
  for (int e = 0; e < 3; ++e) {
    const int a = (e + 1) % 3;  // edge e is opposite vertex e
    const int b = (e + 2) % 3;
    const int64_t dx = t.x[b] - t.x[a];
    const int64_t dy = t.y[b] - t.y[a];
    const bool top_left = dy < 0 || (dy == 0 && dx > 0);
    step_x[e] = -dy * kSubPixel;
    step_y[e] = dx * kSubPixel;
    bias[e] = top_left ? 0 : 1;
    row_value[e] = dx * (py0 - t.y[a]) - dy * (px0 - t.x[a]) - bias[e];
  }
  // Barycentric weight of vertex e = edge value e / area (edge e opposite e).
  const int64_t area = (t.x[1] - t.x[0]) * (t.y[2] - t.y[0]) -
                       (t.y[1] - t.y[0]) * (t.x[2] - t.x[0]);
  const double inv_area = 1.0 / static_cast<double>(area);
  const int width = buffers->width;
  float* depth = buffers->depth.data();
  int32_t* instance = buffers->instance_id.data();
  int32_t* face = buffers->face_id.data();
  for (int y = y0; y <= y1; ++y) {
    // The span of this row where every edge value is >= 0: e(k) = row +
    // k * step for the k-th pixel from min_x, solved exactly per edge.
    int64_t k_begin = 0, k_end = t.max_x - t.min_x;  // inclusive
    for (int e = 0; e < 3 && k_begin <= k_end; ++e) {
      const int64_t r = row_value[e], s = step_x[e];
      if (s == 0) {
        if (r < 0) k_end = -1;
      } else if (s > 0) {
        if (r < 0) k_begin = std::max(k_begin, (-r + s - 1) / s);
      } else {
        k_end = r < 0 ? -1 : std::min(k_end, r / -s);
      }
    }
    int64_t e0 = row_value[0] + k_begin * step_x[0];
    int64_t e1 = row_value[1] + k_begin * step_x[1];
    int64_t e2 = row_value[2] + k_begin * step_x[2];
    const int row = y * width;
    for (int x = t.min_x + static_cast<int>(k_begin); x <= t.min_x + k_end;
         ++x) {
      if ((e0 | e1 | e2) >= 0) {
        // Edge values with the top-left bias added back are exact
        // barycentric weights times the area.
        const double inv_w = (static_cast<double>(e0 + bias[0]) * t.inv_w[0] +
                              static_cast<double>(e1 + bias[1]) * t.inv_w[1] +
                              static_cast<double>(e2 + bias[2]) * t.inv_w[2]) *
                             inv_area;
        const float z =
            static_cast<float>((1.0 / inv_w - depth_offset) * depth_scale);
        const int i = row + x;
        if (z < depth[i]) {
          depth[i] = z;
          instance[i] = t.instance_id;
          face[i] = t.face_id;
        }
      }
      e0 += step_x[0];
      e1 += step_x[1];
      e2 += step_x[2];
    }
    row_value[0] += step_y[0];
    row_value[1] += step_y[1];
    row_value[2] += step_y[2];
  }
}

}  // namespace

void RasteriserOptions::Check() const {
  if (num_threads < 0) {
    throw std::invalid_argument(
        "RasteriserOptions: num_threads must be >= 0, got " +
        std::to_string(num_threads));
  }
  if (!std::isfinite(near_plane) || !(near_plane > 0.0)) {
    std::ostringstream msg;
    msg << "RasteriserOptions: near_plane must be finite and > 0, got "
        << near_plane;
    throw std::invalid_argument(msg.str());
  }
}

MeshInstance InstanceInBox(const TriangleMesh* mesh, const Box3d& box, int32_t instance_id) {
  MeshInstance instance;
  instance.mesh = mesh;
  instance.rotation = RotationY(box.yaw);
  instance.translation = box.location_in_cam;
  instance.scale = Eigen::Vector3d(box.dims.l, box.dims.h, box.dims.w);
  instance.instance_id = instance_id;
  return instance;
}

void Rasterise(const std::vector<MeshInstance>& instances,
               const Camera& camera,
               int width,
               int height,
               RenderBuffers* buffers,
               const RasteriserOptions& options) {
  options.Check();
  if (buffers == nullptr)
    throw std::invalid_argument("Rasterise: buffers is null");
  if (width <= 0 || height <= 0) {
    std::ostringstream msg;
    msg << "Rasterise: image size must be positive, got " << width << "x"
        << height;
    throw std::invalid_argument(msg.str());
  }
  // Pixel indices are int (RenderBuffers::index, the row offsets here).
  if (width > kMaxImageSide || height > kMaxImageSide ||
      int64_t{width} * height > std::numeric_limits<int>::max()) {
    std::ostringstream msg;
    msg << "Rasterise: image size " << width << "x" << height
        << " is too large";
    throw std::invalid_argument(msg.str());
  }
  const Eigen::Matrix<double, 3, 4>& projection = camera.projection();

  // 1. Transform, clip and set up every face, in instance then face order:
  //    this order is the tie-break for equal depths, whatever the threads.
  std::vector<ScreenTriangle> triangles;
  TriangleSetup setup(width, height, options.near_plane, &triangles);
  std::vector<Homogeneous> vertices_in_image;
  for (size_t k = 0; k < instances.size(); ++k) {
    const MeshInstance& instance = instances[k];
    const int ik = static_cast<int>(k);
    if (instance.mesh == nullptr) {
      throw std::invalid_argument(
          "Rasterise: " + Describe(ik, instance.instance_id) +
          " has a null mesh");
    }
    if (instance.instance_id < 0) {
      throw std::invalid_argument(
          "Rasterise: " + Describe(ik, instance.instance_id) +
          " has a negative instance_id");
    }
    if (!instance.rotation.allFinite() || !instance.translation.allFinite() ||
        !instance.scale.allFinite()) {
      throw std::invalid_argument(
          "Rasterise: " + Describe(ik, instance.instance_id) +
          " has a non-finite rotation, translation or scale");
    }
    const TriangleMesh& mesh = *instance.mesh;
    Eigen::Matrix<double, 3, 4> cam_from_mesh;
    cam_from_mesh.leftCols<3>() =
        instance.rotation * instance.scale.asDiagonal();
    cam_from_mesh.col(3) = instance.translation;
    const Eigen::Matrix3d image_from_mesh =
        projection.leftCols<3>() * cam_from_mesh.leftCols<3>();
    const Eigen::Vector3d image_offset =
        projection.leftCols<3>() * cam_from_mesh.col(3) + projection.col(3);
    if (options.cull_back_faces) {
      setup.set_cull_sign(cam_from_mesh.leftCols<3>().determinant() < 0.0 ? -1
                                                                          : 1);
    }
    vertices_in_image.resize(mesh.vertices.size());
    for (size_t v = 0; v < mesh.vertices.size(); ++v) {
      const Eigen::Vector3f& vertex = mesh.vertices[v];
      if (!vertex.allFinite()) {
        std::ostringstream msg;
        msg << "Rasterise: " << Describe(ik, instance.instance_id)
            << ": vertex " << v << " is not finite (" << vertex.transpose()
            << ")";
        throw std::invalid_argument(msg.str());
      }
      vertices_in_image[v] =
          image_from_mesh * vertex.cast<double>() + image_offset;
      // A finite but huge pose or camera can still overflow here.
      if (!vertices_in_image[v].allFinite()) {
        std::ostringstream msg;
        msg << "Rasterise: " << Describe(ik, instance.instance_id)
            << ": vertex " << v << " (" << vertex.transpose()
            << ") projects to a non-finite point";
        throw std::invalid_argument(msg.str());
      }
    }
    const int num_vertices = static_cast<int>(mesh.vertices.size());
    for (size_t f = 0; f < mesh.faces.size(); ++f) {
      const Eigen::Vector3i& face = mesh.faces[f];
      if (face.minCoeff() < 0 || face.maxCoeff() >= num_vertices) {
        std::ostringstream msg;
        msg << "Rasterise: " << Describe(ik, instance.instance_id) << ": face "
            << f << " (" << face.transpose() << ") indexes outside the "
            << num_vertices << " vertices";
        throw std::invalid_argument(msg.str());
      }
      setup.AddFace(vertices_in_image[face(0)], vertices_in_image[face(1)],
                    vertices_in_image[face(2)], instance.instance_id,
                    static_cast<int32_t>(f));
    }
  }

  // 2. Bin triangles into tiles of kTileRows rows (counting sort keeps the
  //    face order inside every tile).
  const int num_tiles = (height + kTileRows - 1) / kTileRows;
  std::vector<uint32_t> tile_start(num_tiles + 1, 0);
  for (const ScreenTriangle& t : triangles) {
    for (int tile = t.min_y / kTileRows; tile <= t.max_y / kTileRows; ++tile) {
      ++tile_start[tile + 1];
    }
  }
  for (int tile = 0; tile < num_tiles; ++tile)
    tile_start[tile + 1] += tile_start[tile];
  std::vector<uint32_t> tile_triangles(tile_start[num_tiles]);
  {
    std::vector<uint32_t> cursor(tile_start.begin(), tile_start.end() - 1);
    for (size_t i = 0; i < triangles.size(); ++i) {
      const ScreenTriangle& t = triangles[i];
      for (int tile = t.min_y / kTileRows; tile <= t.max_y / kTileRows;
           ++tile) {
        tile_triangles[cursor[tile]++] = static_cast<uint32_t>(i);
      }
    }
  }

  // 3. Draw the tiles; each pixel belongs to exactly one tile, and a tile
  //    draws its triangles in setup order, so the bytes do not depend on the
  //    number of threads.
  buffers->width = width;
  buffers->height = height;
  const size_t num_pixels = static_cast<size_t>(width) * height;
  buffers->depth.assign(num_pixels, RenderBuffers::kEmptyDepth);
  buffers->instance_id.assign(num_pixels, -1);
  buffers->face_id.assign(num_pixels, -1);
  // Camera-0 z from the projective depth w = k z + t (Camera checks the last
  // row of P is [0 0 k t], k > 0).
  const double depth_scale = 1.0 / projection(2, 2);
  const double depth_offset = projection(2, 3);

  std::atomic<int> next_tile{0};
  auto worker = [&]() {
    for (int tile = next_tile++; tile < num_tiles; tile = next_tile++) {
      const int row_begin = tile * kTileRows;
      const int row_end = std::min(height, row_begin + kTileRows);
      for (uint32_t j = tile_start[tile]; j < tile_start[tile + 1]; ++j) {
        DrawTriangle(triangles[tile_triangles[j]], row_begin, row_end,
                     depth_scale, depth_offset, buffers);
      }
    }
  };
  int num_threads = options.num_threads;
  if (num_threads == 0) {
    num_threads = std::max(1u, std::thread::hardware_concurrency());
  }
  num_threads = std::min(num_threads, num_tiles);
  if (num_threads <= 1) {
    worker();
    return;
  }
  std::vector<std::thread> threads;
  threads.reserve(num_threads - 1);
  try {
    for (int i = 1; i < num_threads; ++i) threads.emplace_back(worker);
  } catch (const std::exception&) {  // std::system_error or std::bad_alloc
    // No more threads (resource limits): the started ones and this one
    // draw all tiles; the bytes are the same.
  }
  worker();
  for (std::thread& thread : threads) thread.join();
}

}  // namespace keylift::cad
