// rasteriser_bench: cad::Rasterise on KITTI-sized synthetic scenes (issue 3,
// docs/PERFORMANCE.md "Rasteriser"), against a peer measured in the same run:
// cv::fillConvexPoly of the same projected, near-clipped-away triangles into
// a colour image (2D fill only, no depth test), the cheapest OpenCV way to
// draw the same triangles.
//
// Scenes (seeded): --cars cars with the 5 CAD templates at KITTI-like poses
// (x in [-12, 12] m, z in [5, 60] m, on the ground 1.65 m below the camera),
// a 200 m x 200 m ground quad that crosses the near plane, and 5 box
// distractors; image 1242 x 375, KITTI P2. Every frame is timed on its own
// (steady_clock); the table gives medians over --frames frames for 1 and 2
// rasteriser threads, plus ComputeKeypointLabels (3 renders + keypoint tests)
// for the cars of each frame.
//
//   ./build/bench/rasteriser_bench --frames 200 --json rasteriser_bench.json
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <vector>

#include "cad_models/rasteriser.h"
#include "cad_models/template_library.h"
#include "kitti/keypoint_label.h"
#include "labelling/keypoint_labels.h"
#include "solver/geometry.h"
#include "util/statistics.h"

namespace keylift {
namespace {

using keylift::util::Median;

constexpr int kWidth = 1242;
constexpr int kHeight = 375;

cad::TriangleMesh Cuboid() {
  cad::TriangleMesh box;
  for (int i = 0; i < 8; ++i) {
    box.vertices.emplace_back((i & 1) ? 0.5f : -0.5f, (i & 2) ? 0.0f : -1.0f,
                              (i & 4) ? 0.5f : -0.5f);
  }
  // CCW from outside.
  const int quads[6][4] = {{2, 3, 1, 0}, {5, 7, 6, 4}, {1, 5, 4, 0},
                           {6, 7, 3, 2}, {4, 6, 2, 0}, {3, 7, 5, 1}};
  for (const auto& q : quads) {
    box.faces.emplace_back(q[0], q[1], q[2]);
    box.faces.emplace_back(q[0], q[2], q[3]);
  }
  return box;
}

struct Scene {
  std::vector<cad::MeshInstance> instances;
  std::vector<kitti::Object> cars;
};

}  // namespace
}  // namespace keylift

int main(int argc, char** argv) {
  using namespace keylift;
  CLI::App app{"cad::Rasterise on KITTI-sized scenes vs cv::fillConvexPoly"};
  int frames = 200, num_cars = 10;
  unsigned seed = 1;
  std::string json_path, templates_path = cad::DefaultTemplatesPath();
  app.add_option("--frames", frames)->capture_default_str();
  app.add_option("--cars", num_cars)->capture_default_str();
  app.add_option("--seed", seed)->capture_default_str();
  app.add_option("--templates", templates_path)->capture_default_str();
  app.add_option("--json", json_path, "write the results here");
  CLI11_PARSE(app, argc, argv);

  const std::vector<cad::TemplateEntry> templates =
      cad::LoadTemplates(templates_path);
  const Camera camera = Camera::KittiDefault();
  cad::TriangleMesh ground;
  ground.vertices = {
      {-100, 0, -100}, {100, 0, -100}, {100, 0, 100}, {-100, 0, 100}};
  ground.faces = {{0, 1, 2}, {0, 2, 3}};
  const cad::TriangleMesh cuboid = Cuboid();

  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> x(-12, 12), z(5, 60), yaw(-kPi, kPi),
      u(0, 1);
  std::vector<Scene> scenes(frames);
  for (Scene& scene : scenes) {
    cad::MeshInstance g;
    g.mesh = &ground;
    g.translation = Eigen::Vector3d(0, 1.65, 0);
    g.instance_id = 0;
    scene.instances.push_back(g);
    for (int c = 0; c < num_cars; ++c) {
      const cad::TemplateEntry& t = templates[c % templates.size()];
      kitti::Object car;
      car.type = "Car";
      car.box.dims = t.cad.mean_dims;
      car.box.location_in_cam = Eigen::Vector3d(x(rng), 1.65, z(rng));
      car.box.yaw = yaw(rng);
      scene.cars.push_back(car);
      scene.instances.push_back(cad::InstanceInBox(&t.mesh, car.box, 1 + c));
    }
    for (int d = 0; d < 5; ++d) {
      cad::MeshInstance m;
      m.mesh = &cuboid;
      m.rotation = RotationY(yaw(rng));
      m.translation = Eigen::Vector3d(x(rng) * 1.5, 1.65, z(rng));
      m.scale =
          Eigen::Vector3d(0.5 + 2 * u(rng), 0.5 + 3 * u(rng), 0.5 + 2 * u(rng));
      m.instance_id = 1 + num_cars + d;
      scene.instances.push_back(m);
    }
  }
  size_t triangles = 0;
  for (const auto& m : scenes[0].instances) triangles += m.mesh->faces.size();

  // Peer: fillConvexPoly of every triangle whose 3 vertices are in front of
  // the near plane (projection excluded from its time, included in ours).
  std::vector<double> peer_ms;
  cv::Mat canvas(kHeight, kWidth, CV_8UC3);
  for (const Scene& scene : scenes) {
    std::vector<std::array<cv::Point, 3>> polys;
    for (const auto& m : scene.instances) {
      for (const auto& f : m.mesh->faces) {
        std::array<cv::Point, 3> p;
        bool ok = true;
        for (int v = 0; v < 3; ++v) {
          const Eigen::Vector3d q = m.rotation * m.scale.asDiagonal() *
                                        m.mesh->vertices[f(v)].cast<double>() +
                                    m.translation;
          if (camera.ProjectiveDepth(q) < 0.05) {
            ok = false;
            break;
          }
          const Eigen::Vector2d uv = camera.Project(q);
          p[v] =
              cv::Point(static_cast<int>(std::clamp(uv.x(), -1e5, 1e5) * 256),
                        static_cast<int>(std::clamp(uv.y(), -1e5, 1e5) * 256));
        }
        if (ok) polys.push_back(p);
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    canvas.setTo(cv::Scalar(0, 0, 0));
    int colour = 0;
    for (const auto& p : polys) {
      cv::fillConvexPoly(canvas, p.data(), 3, cv::Scalar(colour & 255, 128, 64),
                         cv::LINE_8, 8);
      ++colour;
    }
    peer_ms.push_back(std::chrono::duration<double, std::milli>(
                          std::chrono::steady_clock::now() - t0)
                          .count());
  }

  nlohmann::json results = nlohmann::json::array();
  std::printf(
      "rasteriser_bench: %d frames %dx%d, %d cars + ground + 5 boxes (%zu "
      "triangles), "
      "medians\n",
      frames, kWidth, kHeight, num_cars, triangles);
  std::printf("%-44s %10s %10s %12s\n", "method", "ms/frame", "frames/s",
              "vs peer");
  const double peer = Median(peer_ms);
  auto row = [&](const std::string& name, const std::vector<double>& ms) {
    const double m = Median(ms);
    std::printf("%-44s %10.3f %10.1f %11.2fx\n", name.c_str(), m, 1000.0 / m,
                m / peer);
    results.push_back({{"method", name},
                       {"median_ms", m},
                       {"frames_per_s", 1000.0 / m},
                       {"ratio_to_peer", m / peer}});
  };
  row("cv::fillConvexPoly (peer, 2D fill, no depth)", peer_ms);
  for (int threads : {1, 2}) {
    cad::RasteriserOptions options;
    options.num_threads = threads;
    std::vector<double> ms;
    cad::RenderBuffers buffers;
    for (const Scene& scene : scenes) {
      const auto t0 = std::chrono::steady_clock::now();
      cad::Rasterise(scene.instances, camera, kWidth, kHeight, &buffers,
                     options);
      ms.push_back(std::chrono::duration<double, std::milli>(
                       std::chrono::steady_clock::now() - t0)
                       .count());
    }
    row("cad::Rasterise, " + std::to_string(threads) + " thread(s)", ms);
  }
  {
    // Back-face culling: only for closed meshes, which every mesh here is
    // (the ground is one-sided, seen from above); the bench counts the
    // pixels whose depth differs from the unculled render.
    cad::RasteriserOptions options;
    options.cull_back_faces = true;
    std::vector<double> ms;
    cad::RenderBuffers buffers, reference;
    size_t differing = 0;
    for (const Scene& scene : scenes) {
      const auto t0 = std::chrono::steady_clock::now();
      cad::Rasterise(scene.instances, camera, kWidth, kHeight, &buffers,
                     options);
      ms.push_back(std::chrono::duration<double, std::milli>(
                       std::chrono::steady_clock::now() - t0)
                       .count());
      cad::Rasterise(scene.instances, camera, kWidth, kHeight, &reference);
      for (size_t i = 0; i < buffers.depth.size(); ++i) {
        differing += buffers.depth[i] != reference.depth[i];
      }
    }
    row("cad::Rasterise, 1 thread, cull_back_faces", ms);
    std::printf("  (culled renders: %zu pixels of %zu differ from unculled)\n",
                differing, static_cast<size_t>(kWidth) * kHeight * frames);
    results.back()["pixels_differing_from_unculled"] = differing;
  }
  {
    std::vector<double> ms;
    labelling::KeypointLabelOptions options;
    for (const Scene& scene : scenes) {
      const auto t0 = std::chrono::steady_clock::now();
      labelling::ComputeKeypointLabels(scene.cars, camera.WithImageSize(kWidth, kHeight),
                                       templates, options);
      ms.push_back(std::chrono::duration<double, std::milli>(
                       std::chrono::steady_clock::now() - t0)
                       .count());
    }
    row("labelling::ComputeKeypointLabels (cars), 1 thread", ms);
  }
  if (!json_path.empty()) {
    nlohmann::json root = {{"bench", "rasteriser_bench"},
                           {"frames", frames},
                           {"cars", num_cars},
                           {"triangles", triangles},
                           {"width", kWidth},
                           {"height", kHeight},
                           {"seed", seed},
                           {"results", results}};
    std::ofstream(json_path) << root.dump(2) << "\n";
    std::cerr << "rasteriser_bench: wrote " << json_path << "\n";
  }
  return 0;
}
