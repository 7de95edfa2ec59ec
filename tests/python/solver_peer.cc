// The C++ peer of the Python module's tests and benchmark: reads cars from a
// text file that the Python side wrote (every double with 17 significant
// digits, so both sides see the same bits), runs the solver on them and
// writes every result field with 17 significant digits; with --repeat it
// times the same calls instead (the benchmark's C++ column).
//
//   solver_peer IN OUT                       results of LiftAndRefine per car
//   solver_peer IN OUT --refine-from-lift    Lift, then Refine from its box
//   solver_peer IN TIMING.json --repeat R    R rounds of one LiftAndRefine per
//                                            car and of LiftAndRefineBatch
//                                            (1 thread); median seconds a round
//
// IN (whitespace separated):
//   keylift-peer-1
//   P(12 row-major) image_width image_height
//   template: keypoints(14 x 3) mean_dims(h w l) vertical_pairs(4 x 2)
//   options: covariance ground refine_dims fit_keypoints box_fit (0/1 each)
//   N, then per car: uv(14 x 2) sigma_px(14) dims(3)
//     has_orientation alpha sigma has_box x1 y1 x2 y2
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "solver/camera.h"
#include "solver/cad_template.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"
#include "solver/pose_refiner.h"

namespace {

using namespace keylift;

struct Input {
  Eigen::Matrix<double, 3, 4> projection;
  int width = 0, height = 0;
  CadTemplate cad;
  RefineOptions options;
  std::vector<ObjectObservation> cars;
};

template <typename T>
T Read(std::istream& in, const char* what) {
  T value;
  if (!(in >> value)) throw std::runtime_error(std::string("solver_peer: cannot read ") + what);
  return value;
}

Input ReadInput(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("solver_peer: cannot open " + path);
  if (Read<std::string>(in, "format") != "keylift-peer-1") throw std::runtime_error("solver_peer: bad format");
  Input input;
  for (int i = 0; i < 12; ++i) input.projection(i / 4, i % 4) = Read<double>(in, "P");
  input.width = Read<int>(in, "width");
  input.height = Read<int>(in, "height");
  input.cad.name = "peer";
  for (int k = 0; k < kNumKeypoints; ++k) {
    for (int j = 0; j < 3; ++j) input.cad.keypoints[k][j] = Read<double>(in, "keypoint");
  }
  input.cad.mean_dims.h = Read<double>(in, "h");
  input.cad.mean_dims.w = Read<double>(in, "w");
  input.cad.mean_dims.l = Read<double>(in, "l");
  for (VerticalPair& p : input.cad.vertical_pairs) {
    p.top = Read<int>(in, "pair");
    p.bottom = Read<int>(in, "pair");
  }
  input.options.covariance.compute = Read<int>(in, "covariance") != 0;
  input.options.priors.use_ground_plane = Read<int>(in, "ground") != 0;
  input.options.priors.refine_dimensions = Read<int>(in, "refine_dims") != 0;
  input.options.lift.fit_keypoints = Read<int>(in, "fit_keypoints") != 0;
  input.options.noise.use_box_fit = Read<int>(in, "box_fit") != 0;
  const int n = Read<int>(in, "N");
  for (int c = 0; c < n; ++c) {
    ObjectObservation o;
    for (int k = 0; k < kNumKeypoints; ++k) {
      o.uv_in_image[k].x() = Read<double>(in, "u");
      o.uv_in_image[k].y() = Read<double>(in, "v");
    }
    for (int k = 0; k < kNumKeypoints; ++k) o.sigma_px[k] = Read<double>(in, "sigma_px");
    o.dims.h = Read<double>(in, "h");
    o.dims.w = Read<double>(in, "w");
    o.dims.l = Read<double>(in, "l");
    const int has_orientation = Read<int>(in, "has_orientation");
    const double alpha = Read<double>(in, "alpha"), sigma = Read<double>(in, "sigma");
    if (has_orientation) o.orientation = OrientationPrior{alpha, sigma};
    const int has_box = Read<int>(in, "has_box");
    Eigen::Vector4d box;
    for (int j = 0; j < 4; ++j) box[j] = Read<double>(in, "box");
    if (has_box) o.box2d = box;
    input.cars.push_back(o);
  }
  return input;
}

void WriteResult(std::FILE* out, const RefineResult& r) {
  std::fprintf(out, "%d %u", static_cast<int>(r.status), r.quality_flags);
  const auto g = [&](double v) { std::fprintf(out, " %.17g", v); };
  for (int j = 0; j < 3; ++j) g(r.box.location_in_cam[j]);
  g(r.box.dims.h);
  g(r.box.dims.w);
  g(r.box.dims.l);
  g(r.box.yaw);
  std::fprintf(out, " %d %d %d", r.summary.converged ? 1 : 0, r.summary.iterations, r.summary.num_starts);
  g(r.summary.initial_cost);
  g(r.summary.final_cost);
  g(r.summary.chi2);
  std::fprintf(out, " %d", r.summary.dof);
  g(r.summary.residual_scale);
  for (double v : r.summary.keypoint_residual_px) g(v);
  std::fprintf(out, " %d", r.covariance ? 1 : 0);
  for (int j = 0; j < 16; ++j) g(r.covariance ? (*r.covariance)(j / 4, j % 4) : 0.0);
  std::fprintf(out, " %d", static_cast<int>(r.lift.status));
  for (int j = 0; j < 3; ++j) g(r.lift.box.location_in_cam[j]);
  g(r.lift.box.yaw);
  g(r.lift.depth_m);
  g(r.lift.chi2);
  std::fprintf(out, " %d", r.lift.dof);
  g(r.lift.residual_scale);
  std::fprintf(out, "\n");
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 3) {
      std::cerr << "usage: solver_peer IN OUT [--refine-from-lift | --repeat R]\n";
      return 2;
    }
    const Input input = ReadInput(argv[1]);
    const std::string mode = argc > 3 ? argv[3] : "";
    const Camera camera = input.width > 0 ? Camera(input.projection, input.width, input.height)
                                          : Camera(input.projection);
    if (mode == "--repeat") {
      const int repeat = argc > 4 ? std::stoi(argv[4]) : 5;
      std::vector<LiftAndRefineItem> items;
      for (const ObjectObservation& o : input.cars) items.push_back({o, &input.cad, &camera});
      std::vector<double> single, batch;
      double checksum = 0.0;
      for (int r = 0; r < repeat; ++r) {
        auto t0 = std::chrono::steady_clock::now();
        for (const ObjectObservation& o : input.cars) {
          RefineResult result;
          LiftAndRefine(o, input.cad, camera, input.options, &result);
          checksum += result.box.location_in_cam.z();
        }
        auto t1 = std::chrono::steady_clock::now();
        const std::vector<RefineResult> results = LiftAndRefineBatch(items, input.options, 1);
        auto t2 = std::chrono::steady_clock::now();
        checksum += results.back().box.yaw;
        single.push_back(std::chrono::duration<double>(t1 - t0).count());
        batch.push_back(std::chrono::duration<double>(t2 - t1).count());
      }
      std::FILE* out = std::fopen(argv[2], "w");
      if (!out) throw std::runtime_error(std::string("solver_peer: cannot write ") + argv[2]);
      std::fprintf(out, "{\"cars\": %zu, \"repeat\": %d, \"single_s\": %.9g, \"batch_s\": %.9g, \"checksum\": %.17g}\n",
                   input.cars.size(), repeat, Median(single), Median(batch), checksum);
      std::fclose(out);
      return 0;
    }
    std::FILE* out = std::fopen(argv[2], "w");
    if (!out) throw std::runtime_error(std::string("solver_peer: cannot write ") + argv[2]);
    for (const ObjectObservation& o : input.cars) {
      RefineResult result;
      if (mode == "--refine-from-lift") {
        LiftResult lifted;
        if (Lift(o, input.cad, camera, input.options.lift, &lifted)) {
          Refine(o, input.cad, camera, lifted.box, input.options, &result);
        }
        result.lift = lifted;
      } else {
        LiftAndRefine(o, input.cad, camera, input.options, &result);
      }
      WriteResult(out, result);
    }
    std::fclose(out);
    return 0;
  } catch (const std::exception& e) {
    std::cerr << e.what() << "\n";
    return 1;
  }
}
