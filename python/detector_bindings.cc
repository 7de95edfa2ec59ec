// keylift::network::Detector for Python: an HxWx3 uint8 RGB numpy image and a
// Camera in, the detections out as dicts with the fields of `keylift detect`'s
// OUT/json/<id>.json objects (plus "kitti": the OUT/data/<id>.txt line).
//
// The dict is network::DetectionJson's object, the writer keylift detect
// uses; tests/python/test_detector.py checks the two against each other on
// the real KITTI frames.
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "kitti/label.h"
#include "network/detection_json.h"
#include "network/detector.h"
#include "python/bindings.h"
#include "python/conversions.h"

namespace keylift::python {

namespace {

using namespace pybind11::literals;

// The object `keylift detect` writes (network::DetectionJson) as a dict, plus
// "kitti": its OUT/data/<id>.txt line.
py::dict DetectionDict(const network::Detection& d, const std::vector<CadTemplate>& templates) {
  nlohmann::json j = network::DetectionJson(d, templates);
  j["kitti"] = kitti::FormatLabelLine(d.ToKittiObject());
  return py::module_::import("json").attr("loads")(j.dump());
}

// One network::Detector per refine setting, made on first use (the setting
// is a DetectorOptions field fixed at construction).
class PyDetector {
 public:
  PyDetector(std::string model_path, network::DetectorOptions options)
      : model_path_(std::move(model_path)), options_(std::move(options)) {
    options_.Check();
    Get(options_.refine);  // load now: a bad file raises here
  }

  py::list Detect(const py::object& image, const Camera& camera, bool refine) {
    const py::array raw = py::array::ensure(image);
    if (!raw || raw.dtype().kind() != 'u' || raw.itemsize() != 1) {
      throw py::type_error("image: expected a uint8 array of shape (H, W, 3) (RGB), got " +
                           (raw ? "dtype " + std::string(py::str(raw.dtype())) : std::string("no array")));
    }
    using Bytes = py::array_t<uint8_t, py::array::c_style | py::array::forcecast>;
    const Bytes rgb = Bytes::ensure(raw);
    if (rgb.ndim() != 3 || rgb.shape(2) != 3 || rgb.shape(0) < 1 || rgb.shape(1) < 1) {
      std::string shape = "(";
      for (py::ssize_t i = 0; i < rgb.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(rgb.shape(i));
      throw py::value_error("image: shape " + shape + ") is not (H, W, 3) (RGB, uint8)");
    }
    const network::Detector* detector = nullptr;
    std::vector<network::Detection> detections;
    {
      // The GIL first, then the lock (a thread holding the lock never waits
      // for the GIL): one detection at a time per Detector.
      py::gil_scoped_release release;
      std::lock_guard<std::mutex> lock(mutex_);
      detector = &GetLocked(refine);
      // cv::Mat over the numpy buffer (no copy), then BGR as the detector's
      // imread path gives it.
      const cv::Mat view(static_cast<int>(rgb.shape(0)), static_cast<int>(rgb.shape(1)), CV_8UC3,
                         const_cast<uint8_t*>(rgb.data()));
      cv::Mat bgr;
      cv::cvtColor(view, bgr, cv::COLOR_RGB2BGR);
      detections = detector->Detect(bgr, camera);
    }
    py::list out;
    for (const network::Detection& d : detections) out.append(DetectionDict(d, detector->templates()));
    return out;
  }

  const std::string& model_path() const { return model_path_; }
  const network::Detector& any() { return Get(options_.refine); }

 private:
  // With the GIL held.
  const network::Detector& Get(bool refine) {
    py::gil_scoped_release release;
    std::lock_guard<std::mutex> lock(mutex_);
    return GetLocked(refine);
  }
  // Without the GIL, mutex_ held; loads the model on first use.
  const network::Detector& GetLocked(bool refine) {
    std::unique_ptr<network::Detector>& slot = refine ? with_refine_ : without_refine_;
    if (!slot) {
      network::DetectorOptions options = options_;
      options.refine = refine;
      slot = std::make_unique<network::Detector>(model_path_, options);
    }
    return *slot;
  }

  std::string model_path_;
  network::DetectorOptions options_;
  std::mutex mutex_;
  std::unique_ptr<network::Detector> with_refine_, without_refine_;
};

}  // namespace

void BindDetector(py::module_& m) {
  m.def("default_model_path", &network::DefaultModelPath,
        "$KEYLIFT_MODEL, else models/keylift_small.pt of the source tree, else the installed copy.");
  py::class_<PyDetector>(m, "Detector",
                         "The trained network plus the solver (network/detector.h): images to 3D car boxes.")
      .def(py::init([](const py::object& model_path, int threads, const std::string& device,
                       double score_threshold, bool frame_ground, bool refine) {
             network::DetectorOptions options;
             options.threads = threads;
             options.device = device;
             options.score_threshold = score_threshold;
             options.frame_ground = frame_ground;
             options.refine = refine;
             return std::make_unique<PyDetector>(
                 model_path.is_none() ? network::DefaultModelPath() : model_path.cast<std::string>(), options);
           }),
           "model_path"_a = py::none(), "threads"_a = 2, "device"_a = "cpu", "score_threshold"_a = 0.05,
           "frame_ground"_a = false, "refine"_a = true,
           "Loads the model file (default: default_model_path()); raises RuntimeError naming the file for a "
           "missing, truncated or incompatible one. threads: torch intra-op threads. The other settings "
           "are keylift detect's defaults (DetectorOptions).")
      .def("detect", &PyDetector::Detect, "image"_a, "camera"_a, "refine"_a = true,
           "Detections in an image: image (H, W, 3) uint8, channels R, G, B (as PIL / imageio give them; "
           "cv2.imread gives B, G, R: reverse it with image[..., ::-1]); camera: the image's Camera (e.g. "
           "Camera.from_kitti_calib). Returns a list of dicts with the fields of `keylift detect`'s "
           "json/<id>.json objects (the same names and values; arrays as lists) plus 'kitti', the "
           "detection's KITTI result line as in data/<id>.txt. refine: the solver's refinement after the "
           "lift (a second network instance is loaded on first use of the other setting). The GIL is "
           "released during detection.")
      .def_property_readonly("model_path", &PyDetector::model_path)
      .def_property_readonly("templates", [](PyDetector& d) { return d.any().templates(); },
                             "the model's CadTemplate list (index = template_id)")
      .def("__repr__", [](PyDetector& d) { return "Detector('" + d.model_path() + "')"; });
}

}  // namespace keylift::python
