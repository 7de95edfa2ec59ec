// keylift::kitti and keylift::cad for Python: KITTI calib files, the shipped
// CAD template library and the KITTI evaluation (`keylift eval --json`'s
// metrics as a dict).
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "cad_models/template_library.h"
#include "kitti/calib.h"
#include "kitti/evaluation.h"
#include "kitti/evaluation_io.h"
#include "kitti/pose_errors.h"
#include "python/bindings.h"
#include "python/conversions.h"
#include "solver/camera.h"

namespace keylift::python {

namespace {

using namespace pybind11::literals;

// The shipped template library (templates.json and its meshes); the
// templates are exposed, the meshes stay in C++.
struct TemplateLibrary {
  std::string path;
  std::vector<cad::TemplateEntry> entries;
};

double Seconds(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// The document `keylift eval --json` writes (kitti::EvaluationJson).
py::object Evaluate(const std::string& gt,
                  const std::string& results_dir,
                  const std::string& iou,
                  const std::string& split,
                  double pose_iou,
                  int threads) {
  if (iou != "0.7" && iou != "0.5" && iou != "both") {
    throw py::value_error("iou = '" + iou + "' is not one of '0.7', '0.5', 'both'");
  }
  if (!(pose_iou >= 0.01 && pose_iou <= 1.0)) {
    throw py::value_error("pose_iou = " + std::to_string(pose_iou) + " is not in [0.01, 1]");
  }
  if (threads < 0 || threads > 256) {
    throw py::value_error("num_threads = " + std::to_string(threads) + " is not in [0, 256]");
  }
  if (threads == 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  std::vector<std::pair<std::string, kitti::OverlapThresholds>> sets;
  if (iou == "0.5" || iou == "both") sets.emplace_back("0.5", kitti::OverlapThresholds::Loose());
  if (iou == "0.7" || iou == "both") sets.emplace_back("0.7", kitti::OverlapThresholds::Strict());
  std::vector<kitti::OverlapThresholds> thresholds;
  for (const auto& s : sets) thresholds.push_back(s.second);

  kitti::EvalInput input;
  std::vector<kitti::EvaluationResult> results;
  kitti::PoseErrors pose;
  std::chrono::steady_clock::time_point t0, t1, t2;
  {
    py::gil_scoped_release release;
    t0 = std::chrono::steady_clock::now();
    kitti::EvalInputOptions in;
    in.ground_truth = gt;
    in.results = results_dir;
    in.split_file = split;
    in.num_threads = threads;
    input = kitti::LoadEvalInput(in);
    t1 = std::chrono::steady_clock::now();
    results = kitti::EvaluateSets(input.frames, thresholds, threads);
    kitti::PoseErrorOptions pose_options;
    pose_options.min_iou = pose_iou;
    pose = kitti::ComputePoseErrors(input.frames, pose_options);
    t2 = std::chrono::steady_clock::now();
  }
  kitti::EvaluationReport report;
  report.split = split;
  for (const auto& set : sets) report.set_names.push_back(set.first);
  report.results = std::move(results);
  report.pose = pose;
  report.pose_min_iou = pose_iou;
  report.load_s = Seconds(t0, t1);
  report.evaluate_s = Seconds(t1, t2);
  report.total_s = Seconds(t0, std::chrono::steady_clock::now());
  report.threads = threads;
  // The one writer of `keylift eval --json`'s document, parsed into dicts.
  return py::module_::import("json").attr("loads")(kitti::EvaluationJson(input, report));
}

py::array_t<double> Matrix(const Eigen::Ref<const Eigen::MatrixXd>& m) { return ToArray(m); }

}  // namespace

void BindKitti(py::module_& m) {
  py::object camera_class = m.attr("Camera");
  camera_class.attr("from_kitti_calib") = py::staticmethod(py::cpp_function(
      [](const std::string& path, int width, int height) {
        const Camera camera = kitti::ReadCalibFile(path).camera2();
        if (width == 0 && height == 0) return camera;
        return camera.WithImageSize(width, height);
      },
      "path"_a, "image_width"_a = 0, "image_height"_a = 0,
      "The camera of a KITTI calib file's P2 (camera-0 points, the translation kept). The file "
      "does not say the image size: pass it for refine's box fit (KITTI: 1242, 375). Raises "
      "RuntimeError naming the file and line."));
  m.def("read_kitti_calib", [](const std::string& path) {
          const kitti::Calib c = kitti::ReadCalibFile(path);
          py::dict d;
          d["P0"] = Matrix(c.P0);
          d["P1"] = Matrix(c.P1);
          d["P2"] = Matrix(c.P2);
          d["P3"] = Matrix(c.P3);
          d["R0_rect"] = Matrix(c.R0_rect);
          d["Tr_velo_to_cam"] = Matrix(c.Tr_velo_to_cam);
          d["Tr_imu_to_velo"] = Matrix(c.Tr_imu_to_velo);
          return d;
        },
        "path"_a, "A KITTI calib file's matrices: P0..P3 (3, 4), R0_rect (3, 3), Tr_velo_to_cam, "
                  "Tr_imu_to_velo (3, 4).");

  py::class_<TemplateLibrary>(m, "TemplateLibrary",
                              "The CAD template library (templates.json + meshes): templates by id and the "
                              "geometric-class assignment of a car from its dims.")
      .def_readonly("path", &TemplateLibrary::path)
      .def("__len__", [](const TemplateLibrary& l) { return l.entries.size(); })
      .def("__getitem__", [](const TemplateLibrary& l, py::ssize_t i) {
             const py::ssize_t n = static_cast<py::ssize_t>(l.entries.size());
             if (i < 0) i += n;
             if (i < 0 || i >= n) throw py::index_error("template " + std::to_string(i) + " is not in 0.." + std::to_string(n - 1));
             return l.entries[i].cad;
           })
      .def_property_readonly("templates", [](const TemplateLibrary& l) {
             std::vector<CadTemplate> out;
             for (const auto& e : l.entries) out.push_back(e.cad);
             return out;
           }, "list of CadTemplate, index = template id")
      .def("assign", [](const TemplateLibrary& l, const py::object& dims) {
             const Dimensions d = py::cast<Dimensions>(dims);
             return cad::AssignTemplate(d, l.entries);
           }, "dims"_a, "The template id for a car of dims (h, w, l) (cad_models/template_library.h).")
      .def("__repr__", [](const TemplateLibrary& l) {
             std::string names;
             for (const auto& e : l.entries) names += (names.empty() ? "" : ", ") + e.cad.name;
             return "TemplateLibrary('" + l.path + "', [" + names + "])";
           });
  m.def("default_templates_path", &cad::DefaultTemplatesPath,
        "$KEYLIFT_TEMPLATES, else the source tree's cad_models/templates.json, else the installed copy.");
  m.def("load_templates", [](const py::object& path) {
          TemplateLibrary library;
          library.path = path.is_none() ? cad::DefaultTemplatesPath() : path.cast<std::string>();
          py::gil_scoped_release release;
          library.entries = cad::LoadTemplates(library.path);
          return library;
        },
        "path"_a = py::none(), "The template library (default: default_templates_path()). Raises "
                               "RuntimeError naming the file.");

  m.def("evaluate", &Evaluate, "gt_dir"_a, "results_dir"_a, "iou"_a = "both", "split_file"_a = "",
        "pose_iou"_a = 0.5, "num_threads"_a = 0,
        "The official KITTI object evaluation, as `keylift eval --json` writes it (the same keys and "
        "values; 'seconds' are this call's): gt_dir a label_2 folder or a KITTI root, results_dir a "
        "folder of <id>.txt result files (or its parent of data/); iou '0.7', '0.5' or 'both'; "
        "split_file an ImageSets file or ''; num_threads 0 = all cores. Raises RuntimeError naming the "
        "file for missing or malformed files.");
}

}  // namespace keylift::python
