// keylift::solver for Python: Camera, Dimensions, Box3d, CadTemplate,
// OrientationPrior, ObjectObservation, LiftOptions / RefineOptions, the
// results, lift / refine / lift_and_refine / lift_and_refine_batch and pose
// priors written in Python (PythonPosePrior).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <vector>

#include <ceres/cost_function.h>
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "python/bindings.h"
#include "python/conversions.h"
#include "solver/box3d.h"
#include "solver/cad_template.h"
#include "solver/camera.h"
#include "solver/lifting.h"
#include "solver/object_observation.h"
#include "solver/pose_prior.h"
#include "solver/pose_refiner.h"

namespace keylift::python {

namespace {

using namespace pybind11::literals;

std::string Num(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", value);
  return text;
}

std::string Vec(const Eigen::Ref<const Eigen::VectorXd>& v) {
  std::string out = "[";
  for (Eigen::Index i = 0; i < v.size(); ++i) out += (i ? ", " : "") + Num(v(i));
  return out + "]";
}

std::string DimsRepr(const Dimensions& d) {
  return "Dimensions(h=" + Num(d.h) + ", w=" + Num(d.w) + ", l=" + Num(d.l) + ")";
}

std::string BoxRepr(const Box3d& b) {
  return "Box3d(location_in_cam=" + Vec(b.location_in_cam) + ", dims=" + DimsRepr(b.dims) +
         ", yaw=" + Num(b.yaw) + ")";
}

Dimensions DimsFromObject(const py::handle& object, const char* name) {
  if (py::isinstance<Dimensions>(object)) return object.cast<Dimensions>();
  const DoubleArray a = AsDoubleArray(object, name, {3}, "(3,) = (h, w, l) in metres");
  return Dimensions{a.at(0), a.at(1), a.at(2)};
}

// A sigma_px argument: None (1 px on every visible keypoint), a number (that
// on every one) or an array of `shape` (0 = not visible).
struct SigmaArgument {
  std::optional<DoubleArray> array;
  double all = 1.0;
};

SigmaArgument SigmaFromObject(const py::handle& object,
                              const std::vector<py::ssize_t>& shape,
                              const char* shape_text) {
  SigmaArgument sigma;
  if (object.is_none()) return sigma;
  const py::array raw = py::array::ensure(object);
  if (raw && raw.ndim() == 0) {
    sigma.all = AsDoubleArray(raw, "sigma_px", {}, "() or (14,)").data()[0];
    return sigma;
  }
  sigma.array = AsDoubleArray(object, "sigma_px", shape, shape_text);
  return sigma;
}

Eigen::Vector3d Vector3FromObject(const py::handle& object, const char* name) {
  const DoubleArray a = AsDoubleArray(object, name, {3}, "(3,)");
  return Eigen::Vector3d(a.at(0), a.at(1), a.at(2));
}

// --- the quality flags as a Python enum.IntFlag -----------------------------

py::object& QualityFlagClass() {
  // Created once at import; leaked on purpose (no decref after finalisation).
  static py::object* cls = new py::object();
  return *cls;
}

py::object QualityFlags(uint32_t flags) { return QualityFlagClass()(flags); }

// --- pose priors written in Python ------------------------------------------

// A PosePrior whose residuals (and optionally Jacobian) are Python callables.
// Safe with the GIL released around the solver: every call into Python takes
// the GIL (py::gil_scoped_acquire), so the batch's worker threads call the
// prior one at a time. A Python exception cannot unwind through Ceres or the
// batch's threads: it is caught here, recorded, the evaluation reports
// failure (the solver rejects the step), and the binding that ran the solve
// raises it afterwards (RaiseRecordedPriorErrors).
class PythonPosePrior final : public PosePrior {
 public:
  PythonPosePrior(int num_residuals, py::object residuals, py::object jacobian)
      : num_residuals_(num_residuals),
        residuals_(std::move(residuals)),
        jacobian_(std::move(jacobian)) {
    if (num_residuals < 1 || num_residuals > kMaxCustomPriorResiduals) {
      throw py::value_error("PythonPosePrior: num_residuals = " + std::to_string(num_residuals) +
                            " is not in [1, " + std::to_string(kMaxCustomPriorResiduals) + "]");
    }
    if (!PyCallable_Check(residuals_.ptr())) {
      throw py::type_error("PythonPosePrior: residuals is not callable");
    }
    if (!jacobian_.is_none() && !PyCallable_Check(jacobian_.ptr())) {
      throw py::type_error("PythonPosePrior: jacobian is not callable (or None)");
    }
  }
  ~PythonPosePrior() override {
    // The last owner may be a C++ copy of the options on a thread without
    // the GIL; dropping Python references needs it.
    if (Py_IsInitialized()) {
      py::gil_scoped_acquire gil;
      residuals_ = py::object();
      jacobian_ = py::object();
    }
  }

  int num_residuals() const override { return num_residuals_; }

  bool Evaluate(const double* pose, double* residuals, double* jacobian) const override {
    py::gil_scoped_acquire gil;
    try {
      if (!CallResiduals(pose, residuals)) return false;
      if (jacobian == nullptr) return true;
      if (!jacobian_.is_none()) {
        py::array_t<double> x = PoseArray(pose);
        const py::object value = jacobian_(x);
        const DoubleArray j = AsDoubleArray(value, "PythonPosePrior jacobian",
                                            {num_residuals_, 4}, "(num_residuals, 4)");
        for (int i = 0; i < 4 * num_residuals_; ++i) jacobian[i] = j.data()[i];
      } else {
        // Central differences, 1e-6 relative step (per parameter).
        double shifted[4], plus[kMaxCustomPriorResiduals], minus[kMaxCustomPriorResiduals];
        for (int p = 0; p < 4; ++p) {
          std::copy(pose, pose + 4, shifted);
          const double h = 1e-6 * (1.0 + std::abs(pose[p]));
          shifted[p] = pose[p] + h;
          if (!CallResiduals(shifted, plus)) return false;
          shifted[p] = pose[p] - h;
          if (!CallResiduals(shifted, minus)) return false;
          for (int i = 0; i < num_residuals_; ++i) {
            jacobian[4 * i + p] = (plus[i] - minus[i]) / (2.0 * h);
          }
        }
      }
      for (int i = 0; i < 4 * num_residuals_; ++i) {
        if (!std::isfinite(jacobian[i])) return false;
      }
      return true;
    } catch (py::error_already_set& e) {
      Record(e.what());
    } catch (const std::exception& e) {
      Record(e.what());
    }
    return false;
  }

  ceres::CostFunction* NewCostFunction() const override { return new Cost(this); }

  // The first error recorded since the last call, cleared ("" when none).
  std::string TakeError() const {
    std::lock_guard<std::mutex> lock(mutex_);
    std::string error;
    error.swap(error_);
    return error;
  }

 private:
  class Cost final : public ceres::CostFunction {
   public:
    explicit Cost(const PythonPosePrior* prior) : prior_(prior) {
      set_num_residuals(prior->num_residuals());
      mutable_parameter_block_sizes()->push_back(4);
    }
    bool Evaluate(double const* const* parameters,
                  double* residuals,
                  double** jacobians) const override {
      return prior_->Evaluate(parameters[0], residuals,
                              jacobians != nullptr ? jacobians[0] : nullptr);
    }

   private:
    const PythonPosePrior* prior_;  // outlives the problem (options hold it)
  };

  static py::array_t<double> PoseArray(const double* pose) {
    py::array_t<double> x(4);
    std::copy(pose, pose + 4, x.mutable_data());
    return x;
  }

  bool CallResiduals(const double* pose, double* residuals) const {
    const py::object value = residuals_(PoseArray(pose));
    const DoubleArray r = AsDoubleArray(value, "PythonPosePrior residuals", {num_residuals_},
                                        "(num_residuals,)");
    for (int i = 0; i < num_residuals_; ++i) {
      residuals[i] = r.data()[i];
      if (!std::isfinite(residuals[i])) return false;
    }
    return true;
  }

  void Record(const std::string& what) const {
    std::lock_guard<std::mutex> lock(mutex_);
    if (error_.empty()) error_ = what;
  }

  int num_residuals_;
  py::object residuals_;
  py::object jacobian_;
  mutable std::mutex mutex_;
  mutable std::string error_;
};

void ClearRecordedPriorErrors(const RefineOptions& options) {
  for (const auto& prior : options.priors.custom) {
    if (auto* p = dynamic_cast<const PythonPosePrior*>(prior.get())) p->TakeError();
  }
}

void RaiseRecordedPriorErrors(const RefineOptions& options) {
  for (const auto& prior : options.priors.custom) {
    if (auto* p = dynamic_cast<const PythonPosePrior*>(prior.get())) {
      const std::string error = p->TakeError();
      if (!error.empty()) throw std::runtime_error("PythonPosePrior raised: " + error);
    }
  }
}

// --- calls -------------------------------------------------------------------

const RefineOptions& DefaultRefineOptions() {
  static const RefineOptions* options = new RefineOptions();
  return *options;
}

// The observation is checked after the solve, only when the solver refused
// it: ValidateObservation is the solver's own first step, and running it
// twice cost ~0.6 us a car (4 % of a LiftAndRefine). The solver returns a
// status for any input, NaN included, and never crashes on one.
bool RefusedInput(const RefineResult& result) {
  return result.status == RefineStatus::kInvalidInput ||
         (result.status == RefineStatus::kLiftFailed && result.lift.status == LiftStatus::kInvalidInput);
}

RefineResult RunRefine(const ObjectObservation& observation,
                       const CadTemplate& cad_template,
                       const Camera& camera,
                       const Box3d* initial,
                       const RefineOptions& options) {
  ClearRecordedPriorErrors(options);
  RefineResult result;
  {
    py::gil_scoped_release release;
    if (initial != nullptr) {
      Refine(observation, cad_template, camera, *initial, options, &result);
    } else {
      LiftAndRefine(observation, cad_template, camera, options, &result);
    }
  }
  RaiseRecordedPriorErrors(options);
  if (RefusedInput(result)) CheckObservation(observation, cad_template, "");
  return result;
}

// The results of lift_and_refine_batch; the numpy views are built on access.
struct RefineBatchResult {
  std::vector<RefineResult> results;
};

template <typename Fill>
py::array_t<double> BatchArray(const RefineBatchResult& batch, std::vector<py::ssize_t> tail, Fill fill) {
  std::vector<py::ssize_t> shape = {static_cast<py::ssize_t>(batch.results.size())};
  py::ssize_t per = 1;
  for (py::ssize_t t : tail) {
    shape.push_back(t);
    per *= t;
  }
  py::array_t<double> out(shape);
  double* data = out.mutable_data();
  for (size_t i = 0; i < batch.results.size(); ++i) fill(batch.results[i], data + i * per);
  return out;
}

template <typename T, typename Get>
py::array_t<T> BatchScalars(const RefineBatchResult& batch, Get get) {
  py::array_t<T> out(static_cast<py::ssize_t>(batch.results.size()));
  T* data = out.mutable_data();
  for (size_t i = 0; i < batch.results.size(); ++i) data[i] = get(batch.results[i]);
  return out;
}

std::string TypeName(const py::handle& type) { return py::str(type.attr("__name__")); }

// A per-object argument that is one object or a list of them, with an
// optional (N,) index array choosing one per car.
template <typename T>
std::vector<const T*> PerCar(const py::handle& objects,
                             const py::handle& ids,
                             size_t num_cars,
                             const char* name,
                             const char* ids_name,
                             std::vector<py::object>* keep_alive) {
  std::vector<const T*> table;
  if (py::isinstance<T>(objects)) {
    table.push_back(objects.cast<const T*>());
  } else if (py::isinstance<py::sequence>(objects) && !py::isinstance<py::str>(objects)) {
    for (const py::handle item : py::reinterpret_borrow<py::sequence>(objects)) {
      if (!py::isinstance<T>(item)) {
        throw py::type_error(std::string(name) + ": item of type " +
                             TypeName(py::type::handle_of(item)) +
                             " is not a " + TypeName(py::type::of<T>()));
      }
      table.push_back(item.cast<const T*>());
    }
    if (table.empty()) throw py::value_error(std::string(name) + ": empty list");
  } else {
    throw py::type_error(std::string(name) + ": expected a " +
                         TypeName(py::type::of<T>()) + " or a list of them");
  }
  keep_alive->push_back(py::reinterpret_borrow<py::object>(objects));
  std::vector<const T*> per_car(num_cars, table[0]);
  if (ids.is_none()) {
    if (table.size() != 1 && table.size() != num_cars) {
      throw py::value_error(std::string(name) + ": " + std::to_string(table.size()) +
                            " given for " + std::to_string(num_cars) + " cars: pass one, one per car, or " +
                            ids_name);
    }
    if (table.size() == num_cars) {
      for (size_t i = 0; i < num_cars; ++i) per_car[i] = table[i];
    }
    return per_car;
  }
  const DoubleArray index = AsDoubleArray(ids, ids_name, {static_cast<py::ssize_t>(num_cars)}, "(N,)");
  for (size_t i = 0; i < num_cars; ++i) {
    const double k = index.data()[i];
    if (!(k >= 0 && k < static_cast<double>(table.size())) || k != std::floor(k)) {
      throw py::value_error(std::string(ids_name) + "[" + std::to_string(i) + "] = " + Num(k) +
                            " is not an index into " + name + " (0.." +
                            std::to_string(table.size() - 1) + ")");
    }
    per_car[i] = table[static_cast<size_t>(k)];
  }
  return per_car;
}

// The items of a batch from its Python arguments (checked), and the Python
// objects their template and camera pointers point into.
struct BatchItems {
  std::vector<LiftAndRefineItem> items;
  std::vector<const CadTemplate*> templates;
  std::vector<py::object> keep_alive;
};

BatchItems PrepareBatch(const py::object& keypoints,
                           const py::object& dims,
                           const py::object& cad_templates,
                           const py::object& cameras,
                           const py::object& sigma_px,
                           const py::object& visible,
                           const py::object& orientation,
                           const py::object& orientation_bins,
                           const py::object& box2d,
                           const py::object& template_ids,
                           const py::object& camera_ids,
                           const RefineOptions& options,
                           int num_threads) {
  const DoubleArray uv = AsDoubleArray(keypoints, "keypoints", {-1, kNumKeypoints, 2}, "(N, 14, 2)");
  const py::ssize_t n = uv.shape(0);
  const DoubleArray hwl = AsDoubleArray(dims, "dims", {n, 3}, "(N, 3) = (h, w, l) per car");
  const SigmaArgument sigma = SigmaFromObject(sigma_px, {n, kNumKeypoints}, "(N, 14) px, or a number");
  const auto vis = AsOptionalDoubleArray(visible, "visible", {n, kNumKeypoints}, "(N, 14)");
  const auto orient = AsOptionalDoubleArray(orientation, "orientation", {n, 2}, "(N, 2) = (alpha, sigma)");
  const auto bins = AsOptionalDoubleArray(orientation_bins, "orientation_bins", {n, -1}, "(N, num_bins)");
  if (orient && bins) throw py::value_error("pass orientation or orientation_bins, not both");
  const auto box = AsOptionalDoubleArray(box2d, "box2d", {n, 4}, "(N, 4) = (x1, y1, x2, y2)");
  if (num_threads < 0) throw py::value_error("num_threads = " + std::to_string(num_threads) + " is < 0");
  BatchItems batch;
  batch.templates = PerCar<CadTemplate>(cad_templates, template_ids, n, "cad_templates", "template_ids",
                                        &batch.keep_alive);
  const std::vector<const Camera*> camera_of = PerCar<Camera>(
      cameras, camera_ids, n, "cameras", "camera_ids", &batch.keep_alive);
  options.Check();

  std::vector<LiftAndRefineItem>& items = batch.items;
  items.resize(n);
  const int num_bins = bins ? static_cast<int>(bins->shape(1)) : 0;
  for (py::ssize_t i = 0; i < n; ++i) {
    ObservationRows rows;
    rows.keypoints = uv.data() + i * 2 * kNumKeypoints;
    rows.sigma_px = sigma.array ? sigma.array->data() + i * kNumKeypoints : nullptr;
    rows.sigma_px_all = sigma.all;
    rows.visible = vis ? vis->data() + i * kNumKeypoints : nullptr;
    rows.dims_hwl = hwl.data() + 3 * i;
    rows.orientation = orient ? orient->data() + 2 * i : nullptr;
    rows.bins = bins ? bins->data() + i * num_bins : nullptr;
    rows.num_bins = num_bins;
    rows.box2d = box ? box->data() + 4 * i : nullptr;
    items[i].observation = ObservationFromArrays(rows, bins ? "car " + std::to_string(i) + ": " : std::string());
    items[i].cad_template = batch.templates[i];
    items[i].camera = camera_of[i];
  }
  return batch;
}

RefineBatchResult RunBatch(const py::object& keypoints,
                           const py::object& dims,
                           const py::object& cad_templates,
                           const py::object& cameras,
                           const py::object& sigma_px,
                           const py::object& visible,
                           const py::object& orientation,
                           const py::object& orientation_bins,
                           const py::object& box2d,
                           const py::object& template_ids,
                           const py::object& camera_ids,
                           const RefineOptions* options_or_null,
                           int num_threads) {
  const RefineOptions& options = options_or_null ? *options_or_null : DefaultRefineOptions();
  const BatchItems batch = PrepareBatch(keypoints, dims, cad_templates, cameras, sigma_px, visible, orientation,
                                        orientation_bins, box2d, template_ids, camera_ids, options, num_threads);
  ClearRecordedPriorErrors(options);
  RefineBatchResult out;
  {
    py::gil_scoped_release release;
    out.results = LiftAndRefineBatch(batch.items, options, num_threads);
  }
  RaiseRecordedPriorErrors(options);
  for (size_t i = 0; i < batch.items.size(); ++i) {
    if (RefusedInput(out.results[i])) {
      CheckObservation(batch.items[i].observation, *batch.templates[i], "car " + std::to_string(i) + ": ");
    }
  }
  return out;
}

// bench/python_bench.py's in-process C++ peer: the batch's cars prepared
// once, then `repeat` rounds of one LiftAndRefine per car and of
// LiftAndRefineBatch (1 thread), timed in C++ with the GIL released.
py::dict TimeCpp(const py::object& keypoints,
                 const py::object& dims,
                 const py::object& cad_templates,
                 const py::object& cameras,
                 const py::object& sigma_px,
                 const py::object& orientation,
                 const py::object& box2d,
                 const RefineOptions* options_or_null,
                 int repeat) {
  const RefineOptions& options = options_or_null ? *options_or_null : DefaultRefineOptions();
  const py::none none;
  const BatchItems batch = PrepareBatch(keypoints, dims, cad_templates, cameras, sigma_px, none, orientation,
                                        none, box2d, none, none, options, 1);
  std::vector<double> single, all;
  double checksum = 0.0;
  {
    py::gil_scoped_release release;
    for (int r = 0; r < repeat; ++r) {
      const auto t0 = std::chrono::steady_clock::now();
      for (const LiftAndRefineItem& item : batch.items) {
        RefineResult result;
        LiftAndRefine(item.observation, *item.cad_template, *item.camera, options, &result);
        checksum += result.box.location_in_cam.z();
      }
      const auto t1 = std::chrono::steady_clock::now();
      const std::vector<RefineResult> results = LiftAndRefineBatch(batch.items, options, 1);
      const auto t2 = std::chrono::steady_clock::now();
      if (!results.empty()) checksum += results.back().box.yaw;
      single.push_back(std::chrono::duration<double>(t1 - t0).count());
      all.push_back(std::chrono::duration<double>(t2 - t1).count());
    }
  }
  return py::dict("single_s"_a = single, "batch_s"_a = all, "checksum"_a = checksum);
}

ObjectObservation MakeObservation(const py::object& keypoints,
                                  const py::object& sigma_px,
                                  const py::object& visible,
                                  const py::object& dims,
                                  const py::object& orientation,
                                  const py::object& box2d) {
  const DoubleArray uv = AsDoubleArray(keypoints, "keypoints", {kNumKeypoints, 2}, "(14, 2)");
  const SigmaArgument sigma = SigmaFromObject(sigma_px, {kNumKeypoints}, "(14,) px, or a number");
  const auto vis = AsOptionalDoubleArray(visible, "visible", {kNumKeypoints}, "(14,)");
  const Dimensions d = DimsFromObject(dims, "dims");
  const double hwl[3] = {d.h, d.w, d.l};
  ObservationRows rows;
  rows.keypoints = uv.data();
  rows.sigma_px = sigma.array ? sigma.array->data() : nullptr;
  rows.sigma_px_all = sigma.all;
  rows.visible = vis ? vis->data() : nullptr;
  rows.dims_hwl = hwl;
  std::optional<OrientationPrior> prior;
  std::optional<DoubleArray> orient;
  if (py::isinstance<OrientationPrior>(orientation)) {
    prior = orientation.cast<OrientationPrior>();
  } else {
    orient = AsOptionalDoubleArray(orientation, "orientation", {2},
                                   "(2,) = (alpha, sigma), an OrientationPrior or None");
    rows.orientation = orient ? orient->data() : nullptr;
  }
  const auto box = AsOptionalDoubleArray(box2d, "box2d", {4}, "(4,) = (x1, y1, x2, y2)");
  rows.box2d = box ? box->data() : nullptr;
  ObjectObservation observation = ObservationFromArrays(rows, "");
  if (prior) observation.orientation = prior;
  return observation;
}

}  // namespace

void BindSolver(py::module_& m) {
  m.attr("NUM_KEYPOINTS") = kNumKeypoints;
  m.attr("NUM_ORIENTATION_BINS") = kNumOrientationBins;
  m.attr("MAX_CUSTOM_PRIOR_RESIDUALS") = kMaxCustomPriorResiduals;
  m.attr("KEYPOINT_NAMES") = py::cast(std::vector<std::string>(kKeypointNames.begin(), kKeypointNames.end()));
  {
    std::vector<std::pair<int, int>> pairs;
    for (const VerticalPair& p : kVerticalPairs) pairs.emplace_back(p.top, p.bottom);
    m.attr("VERTICAL_PAIRS") = py::cast(pairs);
  }

  // --- Dimensions, Box3d ---
  py::class_<Dimensions>(m, "Dimensions", "Object dimensions (h, w, l) in metres, KITTI order.")
      .def(py::init([](double h, double w, double l) { return Dimensions{h, w, l}; }), "h"_a, "w"_a, "l"_a)
      .def(py::init([](const py::object& hwl) { return DimsFromObject(hwl, "dims"); }), "hwl"_a,
           "From a sequence/array (h, w, l).")
      .def_readwrite("h", &Dimensions::h)
      .def_readwrite("w", &Dimensions::w)
      .def_readwrite("l", &Dimensions::l)
      .def("as_hwl", [](const Dimensions& d) { return ToVector(d.AsHwl()); }, "(3,) array (h, w, l).")
      .def("is_valid", &Dimensions::IsValid)
      .def("__repr__", &DimsRepr)
      .def(py::pickle([](const Dimensions& d) { return py::make_tuple(d.h, d.w, d.l); },
                      [](const py::tuple& t) { return Dimensions{t[0].cast<double>(), t[1].cast<double>(), t[2].cast<double>()}; }));
  py::implicitly_convertible<py::tuple, Dimensions>();
  py::implicitly_convertible<py::list, Dimensions>();
  py::implicitly_convertible<py::array, Dimensions>();

  py::class_<Box3d>(m, "Box3d",
                    "A KITTI 3D box in camera 0: location_in_cam = bottom centre (m), dims (h, w, l), "
                    "yaw = rotation_y (rad).")
      .def(py::init([](const py::object& location, const py::object& dims, double yaw) {
             Box3d b;
             b.location_in_cam = Vector3FromObject(location, "location_in_cam");
             b.dims = DimsFromObject(dims, "dims");
             b.yaw = yaw;
             return b;
           }),
           "location_in_cam"_a, "dims"_a, "yaw"_a = 0.0)
      .def_property("location_in_cam", [](const Box3d& b) { return ToVector(b.location_in_cam); },
                    [](Box3d& b, const py::object& v) { b.location_in_cam = Vector3FromObject(v, "location_in_cam"); },
                    "(3,) bottom centre in camera 0, metres.")
      .def_readwrite("dims", &Box3d::dims)
      .def_readwrite("yaw", &Box3d::yaw)
      .def("alpha", &Box3d::Alpha, "Observation angle yaw - atan2(x, z), in (-pi, pi].")
      .def_static("from_alpha", [](const py::object& location, const py::object& dims, double alpha) {
             return Box3d::FromAlpha(Vector3FromObject(location, "location_in_cam"), DimsFromObject(dims, "dims"), alpha);
           }, "location_in_cam"_a, "dims"_a, "alpha"_a)
      .def("corners_in_camera", [](const Box3d& b) {
             Eigen::Matrix<double, 8, 3> c;
             const auto corners = b.CornersInCamera();
             for (int i = 0; i < 8; ++i) c.row(i) = corners[i].transpose();
             return ToArray(c);
           }, "(8, 3) corners in camera 0 (order in solver/box3d.h).")
      .def("centre_in_camera", [](const Box3d& b) { return ToVector(b.CentreInCamera()); })
      .def("point_in_camera", [](const Box3d& b, const py::object& k) {
             return ToVector(b.PointInCamera(Vector3FromObject(k, "normalised_in_obj")));
           }, "normalised_in_obj"_a)
      .def("__repr__", &BoxRepr);

  // --- Camera ---
  py::class_<Camera>(m, "Camera",
                     "KITTI rectified projection P2 = K [I | t] (3x4) and the image size (0 = unknown).")
      .def(py::init([](const py::object& projection, int width, int height) {
             const DoubleArray p = AsDoubleArray(projection, "projection", {3, 4}, "(3, 4)");
             Eigen::Matrix<double, 3, 4> P;
             for (int r = 0; r < 3; ++r)
               for (int c = 0; c < 4; ++c) P(r, c) = p.at(r, c);
             if (width == 0 && height == 0) return Camera(P);
             return Camera(P, width, height);
           }),
           "projection"_a, "image_width"_a = 0, "image_height"_a = 0,
           "From a (3, 4) projection matrix; image size in px (0, 0: unknown; refine's box fit needs it).")
      .def(py::init([](double fx, double fy, double cx, double cy, int width, int height) {
             Eigen::Matrix<double, 3, 4> P = Eigen::Matrix<double, 3, 4>::Zero();
             P(0, 0) = fx;
             P(1, 1) = fy;
             P(0, 2) = cx;
             P(1, 2) = cy;
             P(2, 2) = 1.0;
             if (width == 0 && height == 0) return Camera(P);
             return Camera(P, width, height);
           }),
           "fx"_a, "fy"_a, "cx"_a, "cy"_a, "image_width"_a = 0, "image_height"_a = 0,
           "A pinhole camera without translation: P = [K | 0].")
      .def_static("kitti_default", &Camera::KittiDefault)
      .def("with_image_size", &Camera::WithImageSize, "image_width"_a, "image_height"_a)
      .def_property_readonly("has_image_size", &Camera::has_image_size)
      .def_property_readonly("image_width", &Camera::image_width)
      .def_property_readonly("image_height", &Camera::image_height)
      .def_property_readonly("projection", [](const Camera& c) { return ToArray(c.projection()); }, "(3, 4)")
      .def_property_readonly("intrinsics", [](const Camera& c) { return ToArray(c.intrinsics()); }, "(3, 3)")
      .def_property_readonly("translation", [](const Camera& c) { return ToVector(c.translation()); }, "(3,) m")
      .def_property_readonly("fx", &Camera::fx)
      .def_property_readonly("fy", &Camera::fy)
      .def_property_readonly("cx", &Camera::cx)
      .def_property_readonly("cy", &Camera::cy)
      .def("project", [](const Camera& c, const py::object& points) {
             const DoubleArray p = AsDoubleArray(points, "points_in_cam", {-1, 3}, "(N, 3)");
             py::array_t<double> out({p.shape(0), py::ssize_t{2}});
             double* o = out.mutable_data();
             for (py::ssize_t i = 0; i < p.shape(0); ++i) {
               const Eigen::Vector3d x(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
               if (!x.allFinite()) throw py::value_error("points_in_cam[" + std::to_string(i) + "] is not finite");
               if (!(c.ProjectiveDepth(x) > 0.0)) {
                 throw py::value_error("points_in_cam[" + std::to_string(i) + "] is not in front of the camera");
               }
               const Eigen::Vector2d uv = c.Project(x);
               o[2 * i] = uv.x();
               o[2 * i + 1] = uv.y();
             }
             return out;
           }, "points_in_cam"_a, "(N, 3) camera-0 points (in front of the camera) -> (N, 2) pixels.")
      .def("back_project", [](const Camera& c, const py::object& uv, double depth) {
             const DoubleArray a = AsDoubleArray(uv, "uv_in_image", {2}, "(2,)");
             const Eigen::Vector2d p(a.at(0), a.at(1));
             if (!p.allFinite() || !std::isfinite(depth)) throw py::value_error("back_project: non-finite input");
             if (!(depth + c.translation().z() > 0.0)) throw py::value_error("back_project: depth is behind the camera");
             return ToVector(c.BackProject(p, depth));
           }, "uv_in_image"_a, "depth_in_cam"_a, "The camera-0 point with z = depth that projects to the pixel, (3,).")
      .def("ray_direction", [](const Camera& c, const py::object& uv) {
             const DoubleArray a = AsDoubleArray(uv, "uv_in_image", {2}, "(2,)");
             return ToVector(c.RayDirection(Eigen::Vector2d(a.at(0), a.at(1))));
           }, "uv_in_image"_a)
      .def("__repr__", [](const Camera& c) {
             return "Camera(fx=" + Num(c.fx()) + ", fy=" + Num(c.fy()) + ", cx=" + Num(c.cx()) + ", cy=" +
                    Num(c.cy()) + ", t=" + Vec(c.translation()) + ", image_width=" +
                    std::to_string(c.image_width()) + ", image_height=" + std::to_string(c.image_height()) + ")";
           });

  // --- CadTemplate ---
  py::class_<CadTemplate>(m, "CadTemplate",
                          "A CAD keypoint template: 14 normalised keypoints k_hat in [-1/2, 1/2] x [-1, 0] x "
                          "[-1/2, 1/2] (by l, h, w), the vertical pairs and the class mean dims (h, w, l).")
      .def(py::init([](const std::string& name, const py::object& keypoints, const py::object& mean_dims,
                       const py::object& vertical_pairs) {
             CadTemplate t;
             t.name = name;
             const DoubleArray k = AsDoubleArray(keypoints, "keypoints", {kNumKeypoints, 3}, "(14, 3)");
             for (int i = 0; i < kNumKeypoints; ++i) t.keypoints[i] = Eigen::Vector3d(k.at(i, 0), k.at(i, 1), k.at(i, 2));
             t.mean_dims = DimsFromObject(mean_dims, "mean_dims");
             if (!vertical_pairs.is_none()) {
               const DoubleArray v = AsDoubleArray(vertical_pairs, "vertical_pairs", {kNumVerticalPairs, 2}, "(4, 2) keypoint indices (top, bottom)");
               for (int i = 0; i < kNumVerticalPairs; ++i) {
                 for (int j = 0; j < 2; ++j) {
                   const double id = v.at(i, j);
                   if (!(id >= 0 && id < kNumKeypoints) || id != std::floor(id)) {
                     throw py::value_error("vertical_pairs[" + std::to_string(i) + "]: " + Num(id) + " is not a keypoint index 0..13");
                   }
                 }
                 t.vertical_pairs[i] = VerticalPair{static_cast<int>(v.at(i, 0)), static_cast<int>(v.at(i, 1))};
               }
             }
             t.Check();
             return t;
           }),
           "name"_a, "keypoints"_a, "mean_dims"_a, "vertical_pairs"_a = py::none(),
           "keypoints: (14, 3) normalised, DESIGN order (KEYPOINT_NAMES); mean_dims (h, w, l) m; "
           "vertical_pairs: (4, 2) (top, bottom) indices, default VERTICAL_PAIRS. Raises ValueError "
           "when CadTemplate::Check fails.")
      .def_readonly("name", &CadTemplate::name)
      .def_property_readonly("keypoints", [](const CadTemplate& t) {
             Eigen::Matrix<double, kNumKeypoints, 3> k;
             for (int i = 0; i < kNumKeypoints; ++i) k.row(i) = t.keypoints[i].transpose();
             return ToArray(k);
           }, "(14, 3) normalised keypoints.")
      .def_property_readonly("vertical_pairs", [](const CadTemplate& t) {
             std::vector<std::pair<int, int>> pairs;
             for (const VerticalPair& p : t.vertical_pairs) pairs.emplace_back(p.top, p.bottom);
             return pairs;
           })
      .def_readonly("mean_dims", &CadTemplate::mean_dims)
      .def("check", &CadTemplate::Check, "Raises ValueError naming the keypoint when the template is invalid.")
      .def("keypoint_in_object", [](const CadTemplate& t, int index, const py::object& dims) {
             if (index < 0 || index >= kNumKeypoints) throw py::index_error("keypoint index " + std::to_string(index) + " is not in 0..13");
             return ToVector(t.KeypointInObject(index, DimsFromObject(dims, "dims")));
           }, "index"_a, "dims"_a, "Keypoint in metres in the object frame, (3,).")
      .def("__repr__", [](const CadTemplate& t) {
             return "CadTemplate(name='" + t.name + "', mean_dims=" + DimsRepr(t.mean_dims) + ")";
           });

  // --- observation ---
  py::class_<OrientationPrior>(m, "OrientationPrior", "A Gaussian belief about alpha (rad): alpha, sigma > 0.")
      .def(py::init([](double alpha, double sigma) { return OrientationPrior{alpha, sigma}; }), "alpha"_a, "sigma"_a)
      .def_static("from_bins", [](const py::object& p) {
             const DoubleArray a = AsDoubleArray(p, "probabilities", {-1}, "(num_bins,)");
             return OrientationPrior::FromBins(std::vector<double>(a.data(), a.data() + a.size()));
           }, "probabilities"_a,
           "From a distribution over n equal bins of [0, 2 pi), bin i centred at (i + 1/2) 2 pi / n: the "
           "circular mean and circular standard deviation (floored at half a bin).")
      .def_readwrite("alpha", &OrientationPrior::alpha)
      .def_readwrite("sigma", &OrientationPrior::sigma)
      .def("__repr__", [](const OrientationPrior& o) {
             return "OrientationPrior(alpha=" + Num(o.alpha) + ", sigma=" + Num(o.sigma) + ")";
           });

  py::class_<ObjectObservation>(m, "ObjectObservation",
                                "What a 2D pipeline says about one car: 14 keypoints, their pixel sigmas, dims, "
                                "the orientation prior and the 2D box.")
      .def(py::init(&MakeObservation), "keypoints"_a, "sigma_px"_a = py::none(), "visible"_a = py::none(),
           "dims"_a, "orientation"_a = py::none(), "box2d"_a = py::none(),
           "keypoints: (14, 2) px, DESIGN order; sigma_px: (14,) each keypoint's pixel sigma (0 = not "
           "visible; visible ones in [1e-6, 1e6] px), or one number for every keypoint (all visible "
           "unless `visible` says otherwise), default 1 px; visible: "
           "(14,) bool, default all (sigma_px is zeroed where not visible); dims (h, w, l) m; "
           "orientation: OrientationPrior, (alpha, sigma) or None; box2d: (x1, y1, x2, y2) px or None. "
           "Values are checked when the observation is used (lift/refine raise ValueError).")
      .def_property("uv_in_image", [](const ObjectObservation& o) {
             Eigen::Matrix<double, kNumKeypoints, 2> uv;
             for (int i = 0; i < kNumKeypoints; ++i) uv.row(i) = o.uv_in_image[i].transpose();
             return ToArray(uv);
           }, [](ObjectObservation& o, const py::object& v) {
             const DoubleArray a = AsDoubleArray(v, "uv_in_image", {kNumKeypoints, 2}, "(14, 2)");
             for (int i = 0; i < kNumKeypoints; ++i) o.uv_in_image[i] = Eigen::Vector2d(a.at(i, 0), a.at(i, 1));
           }, "(14, 2) px")
      .def_property("sigma_px", [](const ObjectObservation& o) {
             return ToVector(Eigen::Map<const Eigen::VectorXd>(o.sigma_px.data(), kNumKeypoints));
           }, [](ObjectObservation& o, const py::object& v) {
             const DoubleArray a = AsDoubleArray(v, "sigma_px", {kNumKeypoints}, "(14,)");
             for (int i = 0; i < kNumKeypoints; ++i) o.sigma_px[i] = a.at(i);
           }, "(14,) px, 0 = not visible")
      .def_readwrite("dims", &ObjectObservation::dims)
      .def_readwrite("orientation", &ObjectObservation::orientation)
      .def_property("box2d", [](const ObjectObservation& o) -> py::object {
             if (!o.box2d) return py::none();
             return ToVector(*o.box2d);
           }, [](ObjectObservation& o, const py::object& v) {
             const auto a = AsOptionalDoubleArray(v, "box2d", {4}, "(4,) or None");
             if (a) o.box2d = Eigen::Vector4d(a->at(0), a->at(1), a->at(2), a->at(3)); else o.box2d.reset();
           }, "(4,) (x1, y1, x2, y2) px or None")
      .def("is_visible", [](const ObjectObservation& o, int k) {
             if (k < 0 || k >= kNumKeypoints) throw py::index_error("keypoint index " + std::to_string(k) + " is not in 0..13");
             return o.IsVisible(k);
           })
      .def("num_visible", &ObjectObservation::NumVisible)
      .def("__repr__", [](const ObjectObservation& o) {
             return "ObjectObservation(num_visible=" + std::to_string(o.NumVisible()) + ", dims=" + DimsRepr(o.dims) +
                    ", orientation=" + (o.orientation ? "OrientationPrior(alpha=" + Num(o.orientation->alpha) + ", sigma=" + Num(o.orientation->sigma) + ")" : std::string("None")) +
                    ", box2d=" + (o.box2d ? Vec(*o.box2d) : std::string("None")) + ")";
           });
  m.def("validate_observation", &ValidateObservation, "observation"_a, "cad_template"_a,
        "Why lift/refine cannot use the observation with the template, in one line; '' when they can.");

  // --- enums ---
  py::enum_<LiftStatus>(m, "LiftStatus")
      .value("OK", LiftStatus::kOk)
      .value("INVALID_INPUT", LiftStatus::kInvalidInput)
      .value("NO_VISIBLE_PAIR", LiftStatus::kNoVisiblePair)
      .value("DEGENERATE_PAIR", LiftStatus::kDegeneratePair)
      .value("BEHIND_CAMERA", LiftStatus::kBehindCamera);
  py::enum_<RefineStatus>(m, "RefineStatus")
      .value("OK", RefineStatus::kOk)
      .value("INVALID_INPUT", RefineStatus::kInvalidInput)
      .value("LIFT_FAILED", RefineStatus::kLiftFailed)
      .value("SOLVER_FAILED", RefineStatus::kSolverFailed);
  m.def("lift_status_name", &LiftStatusName);
  m.def("refine_status_name", &RefineStatusName);
  {
    py::dict members;
    members["OK"] = static_cast<uint32_t>(kQualityOk);
    members["LIFT_FAILED"] = static_cast<uint32_t>(kQualityLiftFailed);
    members["NOT_CONVERGED"] = static_cast<uint32_t>(kQualityNotConverged);
    members["FEW_KEYPOINTS"] = static_cast<uint32_t>(kQualityFewKeypoints);
    members["HIGH_RESIDUAL"] = static_cast<uint32_t>(kQualityHighResidual);
    members["YAW_AMBIGUOUS"] = static_cast<uint32_t>(kQualityYawAmbiguous);
    members["COVARIANCE_FAILED"] = static_cast<uint32_t>(kQualityCovarianceFailed);
    members["BEHIND_CAMERA"] = static_cast<uint32_t>(kQualityBehindCamera);
    QualityFlagClass() = py::module_::import("enum").attr("IntFlag")("QualityFlag", members,
                                                                      "module"_a = "keylift");
    m.attr("QualityFlag") = QualityFlagClass();
  }
  m.def("quality_flags_to_string", [](uint32_t flags) { return QualityFlagsToString(flags); }, "flags"_a);

  // --- options ---
  py::class_<LiftOptions>(m, "LiftOptions", "Options of lift() (solver/lifting.h documents each).")
      .def(py::init<>())
      .def_readwrite("min_pair_height_px", &LiftOptions::min_pair_height_px)
      .def_readwrite("min_depth_m", &LiftOptions::min_depth_m)
      .def_readwrite("combine_pairs", &LiftOptions::combine_pairs)
      .def_readwrite("fit_keypoints", &LiftOptions::fit_keypoints)
      .def_readwrite("fit_box_sigma", &LiftOptions::fit_box_sigma)
      .def_readwrite("fit_box_sigma_v", &LiftOptions::fit_box_sigma_v)
      .def_readwrite("fit_box_border_margin_px", &LiftOptions::fit_box_border_margin_px)
      .def_readwrite("fit_huber", &LiftOptions::fit_huber)
      .def("check", &LiftOptions::Check, "Raises ValueError naming a bad field.");

  py::class_<RefineOptions> refine_options(m, "RefineOptions",
                                           "Options of refine() (solver/pose_refiner.h documents each).");
  py::enum_<RefineOptions::Backend>(refine_options, "Backend")
      .value("AUTO", RefineOptions::Backend::kAuto)
      .value("TINY_SOLVER", RefineOptions::Backend::kTinySolver)
      .value("CERES_PROBLEM", RefineOptions::Backend::kCeresProblem);
  py::class_<RefineOptions::NoiseModel>(refine_options, "NoiseModel")
      .def(py::init<>())
      .def_readwrite("keypoint_huber", &RefineOptions::NoiseModel::keypoint_huber)
      .def_readwrite("use_box_fit", &RefineOptions::NoiseModel::use_box_fit)
      .def_readwrite("box_sigma_px", &RefineOptions::NoiseModel::box_sigma_px)
      .def_readwrite("box_sigma_v_px", &RefineOptions::NoiseModel::box_sigma_v_px)
      .def_readwrite("box_huber", &RefineOptions::NoiseModel::box_huber)
      .def_readwrite("border_margin_px", &RefineOptions::NoiseModel::border_margin_px);
  py::class_<RefineOptions::Priors>(refine_options, "Priors")
      .def(py::init<>())
      .def_readwrite("use_orientation", &RefineOptions::Priors::use_orientation)
      .def_readwrite("refine_dimensions", &RefineOptions::Priors::refine_dimensions)
      .def_readwrite("dims_sigma_m", &RefineOptions::Priors::dims_sigma_m)
      .def_readwrite("use_ground_plane", &RefineOptions::Priors::use_ground_plane)
      .def_property("ground_normal", [](const RefineOptions::Priors& p) { return ToVector(p.ground_normal); },
                    [](RefineOptions::Priors& p, const py::object& v) { p.ground_normal = Vector3FromObject(v, "ground_normal"); },
                    "(3,) camera-0 axes, normalised")
      .def_readwrite("ground_offset_m", &RefineOptions::Priors::ground_offset_m)
      .def_readwrite("ground_sigma_m", &RefineOptions::Priors::ground_sigma_m)
      .def_property("custom", [](const RefineOptions::Priors& p) {
             std::vector<std::shared_ptr<PosePrior>> out;
             for (const auto& c : p.custom) out.push_back(std::const_pointer_cast<PosePrior>(c));
             return out;
           }, [](RefineOptions::Priors& p, const std::vector<std::shared_ptr<PosePrior>>& priors) {
             p.custom.assign(priors.begin(), priors.end());
           }, "List of PosePrior (e.g. PythonPosePrior); assign a new list to change it.");
  py::class_<RefineOptions::QualityThresholds>(refine_options, "QualityThresholds")
      .def(py::init<>())
      .def_readwrite("max_keypoint_residual_px", &RefineOptions::QualityThresholds::max_keypoint_residual_px)
      .def_readwrite("min_visible_keypoints", &RefineOptions::QualityThresholds::min_visible_keypoints)
      .def_readwrite("ambiguous_yaw_gap_rad", &RefineOptions::QualityThresholds::ambiguous_yaw_gap_rad)
      .def_readwrite("ambiguous_cost_ratio", &RefineOptions::QualityThresholds::ambiguous_cost_ratio);
  py::class_<RefineOptions::Solver>(refine_options, "Solver")
      .def(py::init<>())
      .def_readwrite("backend", &RefineOptions::Solver::backend)
      .def_readwrite("weak_orientation_sigma", &RefineOptions::Solver::weak_orientation_sigma)
      .def_readwrite("num_yaw_starts", &RefineOptions::Solver::num_yaw_starts)
      .def_readwrite("max_iterations", &RefineOptions::Solver::max_iterations)
      .def_readwrite("function_tolerance", &RefineOptions::Solver::function_tolerance)
      .def_readwrite("gradient_tolerance", &RefineOptions::Solver::gradient_tolerance)
      .def_readwrite("parameter_tolerance", &RefineOptions::Solver::parameter_tolerance);
  py::class_<RefineOptions::Covariance>(refine_options, "Covariance")
      .def(py::init<>())
      .def_readwrite("compute", &RefineOptions::Covariance::compute)
      .def_readwrite("box_sigma_px", &RefineOptions::Covariance::box_sigma_px)
      .def_property("dims_sigma_fraction", [](const RefineOptions::Covariance& c) { return ToVector(c.dims_sigma_fraction); },
                    [](RefineOptions::Covariance& c, const py::object& v) { c.dims_sigma_fraction = Vector3FromObject(v, "dims_sigma_fraction"); })
      .def_property("keypoint_shift_sigma_px", [](const RefineOptions::Covariance& c) { return ToVector(c.keypoint_shift_sigma_px); },
                    [](RefineOptions::Covariance& c, const py::object& v) {
                      const DoubleArray a = AsDoubleArray(v, "keypoint_shift_sigma_px", {2}, "(2,)");
                      c.keypoint_shift_sigma_px = Eigen::Vector2d(a.at(0), a.at(1));
                    });
  refine_options.def(py::init<>())
      .def_readwrite("noise", &RefineOptions::noise)
      .def_readwrite("priors", &RefineOptions::priors)
      .def_readwrite("quality", &RefineOptions::quality)
      .def_readwrite("solver", &RefineOptions::solver)
      .def_readwrite("covariance", &RefineOptions::covariance)
      .def_readwrite("lift", &RefineOptions::lift)
      .def("check", &RefineOptions::Check, "Raises ValueError naming a bad field and value.");

  // --- custom priors ---
  py::class_<PosePrior, std::shared_ptr<PosePrior>>(m, "PosePrior",
                                                    "A prior on pose = [x, y, z, yaw] (solver/pose_prior.h).")
      .def_property_readonly("num_residuals", &PosePrior::num_residuals)
      .def("evaluate", [](const PosePrior& p, const py::object& pose) {
             const DoubleArray x = AsDoubleArray(pose, "pose", {4}, "(4,) = (x, y, z, yaw)");
             std::vector<double> r(p.num_residuals()), j(4 * p.num_residuals());
             if (!p.Evaluate(x.data(), r.data(), j.data())) {
               if (auto* py_prior = dynamic_cast<const PythonPosePrior*>(&p)) {
                 const std::string error = py_prior->TakeError();
                 if (!error.empty()) throw std::runtime_error("PythonPosePrior raised: " + error);
               }
               return py::make_tuple(py::none(), py::none());
             }
             Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>> jm(j.data(), p.num_residuals(), 4);
             return py::make_tuple(ToVector(Eigen::Map<Eigen::VectorXd>(r.data(), p.num_residuals())), ToArray(jm));
           }, "pose"_a, "(residuals (n,), jacobian (n, 4)), or (None, None) when it cannot be evaluated.");
  py::class_<PythonPosePrior, PosePrior, std::shared_ptr<PythonPosePrior>>(
      m, "PythonPosePrior",
      "A pose prior written in Python: residuals(pose) -> (num_residuals,) whitened residuals at pose = "
      "[x, y, z, yaw] (a (4,) float64 array), jacobian(pose) -> (num_residuals, 4) or None for central "
      "differences. Both back ends, the batch and the covariance use it. The solver calls it with the GIL "
      "held (batch threads take turns). A non-finite value rejects the step; an exception is raised by "
      "the refine call that hit it (as RuntimeError naming it) after the solve. Yaw is not wrapped during "
      "the solve: write periodic yaw terms.")
      .def(py::init<int, py::object, py::object>(), "num_residuals"_a, "residuals"_a, "jacobian"_a = py::none());

  // --- results ---
  py::class_<LiftResult>(m, "LiftResult", "Result of lift() (solver/lifting.h documents each field).")
      .def_readonly("status", &LiftResult::status)
      .def_property_readonly("ok", [](const LiftResult& r) { return r.status == LiftStatus::kOk; })
      .def_readonly("message", &LiftResult::message)
      .def_readonly("box", &LiftResult::box)
      .def_readonly("vertical_pair", &LiftResult::vertical_pair)
      .def_readonly("pair_height_px", &LiftResult::pair_height_px)
      .def_readonly("pair_depth_m", &LiftResult::pair_depth_m)
      .def_readonly("depth_m", &LiftResult::depth_m)
      .def_readonly("pairs_combined", &LiftResult::pairs_combined)
      .def_readonly("relative_depth_sigma", &LiftResult::relative_depth_sigma)
      .def_readonly("keypoints_fitted", &LiftResult::keypoints_fitted)
      .def_property_readonly("location_covariance", [](const LiftResult& r) { return ToArray(r.location_covariance); },
                             "(3, 3) m^2, the keypoint fit's (zero without fit_keypoints)")
      .def_readonly("chi2", &LiftResult::chi2)
      .def_readonly("dof", &LiftResult::dof)
      .def_readonly("residual_scale", &LiftResult::residual_scale)
      .def_readonly("fit_box_sides", &LiftResult::fit_box_sides)
      .def_readonly("alpha_guessed", &LiftResult::alpha_guessed)
      .def("__repr__", [](const LiftResult& r) {
             if (r.status != LiftStatus::kOk) {
               return "LiftResult(status=" + std::string(LiftStatusName(r.status)) + ", message='" + r.message + "')";
             }
             return "LiftResult(status=ok, box=" + BoxRepr(r.box) + ", vertical_pair=" + std::to_string(r.vertical_pair) +
                    ", depth_m=" + Num(r.depth_m) + ", keypoints_fitted=" + std::to_string(r.keypoints_fitted) +
                    (r.keypoints_fitted > 0 ? ", chi2=" + Num(r.chi2) + ", dof=" + std::to_string(r.dof) : std::string()) + ")";
           });
  py::class_<RefineSummary>(m, "RefineSummary")
      .def_readonly("converged", &RefineSummary::converged)
      .def_readonly("iterations", &RefineSummary::iterations)
      .def_readonly("num_starts", &RefineSummary::num_starts)
      .def_readonly("num_visible_keypoints", &RefineSummary::num_visible_keypoints)
      .def_readonly("initial_cost", &RefineSummary::initial_cost)
      .def_readonly("final_cost", &RefineSummary::final_cost)
      .def_property_readonly("keypoint_residual_px", [](const RefineSummary& s) {
             return ToVector(Eigen::Map<const Eigen::VectorXd>(s.keypoint_residual_px.data(), kNumKeypoints));
           }, "(14,) px at the solution, -1 where not visible")
      .def_readonly("chi2", &RefineSummary::chi2)
      .def_readonly("dof", &RefineSummary::dof)
      .def_readonly("residual_scale", &RefineSummary::residual_scale)
      .def_readonly("message", &RefineSummary::message)
      .def("brief_report", &RefineSummary::BriefReport)
      .def("__repr__", [](const RefineSummary& s) {
             return "RefineSummary(converged=" + std::string(s.converged ? "True" : "False") + ", iterations=" +
                    std::to_string(s.iterations) + ", num_starts=" + std::to_string(s.num_starts) +
                    ", num_visible_keypoints=" + std::to_string(s.num_visible_keypoints) + ", initial_cost=" +
                    Num(s.initial_cost) + ", final_cost=" + Num(s.final_cost) + ", chi2=" + Num(s.chi2) +
                    ", dof=" + std::to_string(s.dof) + ", residual_scale=" + Num(s.residual_scale) +
                    ", message='" + s.message + "')";
           });
  py::class_<RefineResult>(m, "RefineResult")
      .def_readonly("status", &RefineResult::status)
      .def_property_readonly("ok", [](const RefineResult& r) { return r.status == RefineStatus::kOk; })
      .def_readonly("box", &RefineResult::box)
      .def_readonly("summary", &RefineResult::summary)
      .def_property_readonly("quality_flags", [](const RefineResult& r) { return QualityFlags(r.quality_flags); },
                             "QualityFlag (an enum.IntFlag)")
      .def_property_readonly("covariance", [](const RefineResult& r) -> py::object {
             if (!r.covariance) return py::none();
             return ToArray(*r.covariance);
           }, "(4, 4) of [x, y, z, yaw] (m^2, m rad, rad^2), or None when not computed/failed")
      .def_readonly("lift", &RefineResult::lift)
      .def("__repr__", [](const RefineResult& r) {
             return "RefineResult(status=" + std::string(RefineStatusName(r.status)) + ", box=" + BoxRepr(r.box) +
                    ", quality_flags=" + QualityFlagsToString(r.quality_flags) + ", summary='" +
                    r.summary.BriefReport() + "')";
           });

  py::class_<RefineBatchResult>(m, "RefineBatchResult",
                                "Results of lift_and_refine_batch: index it for a RefineResult, or read whole "
                                "columns as arrays (built on access).")
      .def("__len__", [](const RefineBatchResult& b) { return b.results.size(); })
      .def("__getitem__", [](const RefineBatchResult& b, py::ssize_t i) {
             const py::ssize_t n = static_cast<py::ssize_t>(b.results.size());
             if (i < 0) i += n;
             if (i < 0 || i >= n) throw py::index_error("car " + std::to_string(i) + " is not in 0.." + std::to_string(n - 1));
             return b.results[i];
           })
      .def_property_readonly("status", [](const RefineBatchResult& b) {
             return BatchScalars<int32_t>(b, [](const RefineResult& r) { return static_cast<int32_t>(r.status); });
           }, "(N,) int32 RefineStatus values")
      .def_property_readonly("ok", [](const RefineBatchResult& b) {
             return BatchScalars<bool>(b, [](const RefineResult& r) { return r.status == RefineStatus::kOk; });
           }, "(N,) bool")
      .def_property_readonly("quality_flags", [](const RefineBatchResult& b) {
             return BatchScalars<uint32_t>(b, [](const RefineResult& r) { return r.quality_flags; });
           }, "(N,) uint32 QualityFlag bits")
      .def_property_readonly("location_in_cam", [](const RefineBatchResult& b) {
             return BatchArray(b, {3}, [](const RefineResult& r, double* o) { for (int k = 0; k < 3; ++k) o[k] = r.box.location_in_cam[k]; });
           }, "(N, 3) m (valid where ok)")
      .def_property_readonly("dims", [](const RefineBatchResult& b) {
             return BatchArray(b, {3}, [](const RefineResult& r, double* o) { o[0] = r.box.dims.h; o[1] = r.box.dims.w; o[2] = r.box.dims.l; });
           }, "(N, 3) (h, w, l) m")
      .def_property_readonly("yaw", [](const RefineBatchResult& b) {
             return BatchScalars<double>(b, [](const RefineResult& r) { return r.box.yaw; });
           }, "(N,) rad")
      .def_property_readonly("covariance", [](const RefineBatchResult& b) {
             return BatchArray(b, {4, 4}, [](const RefineResult& r, double* o) {
               for (int k = 0; k < 16; ++k) o[k] = r.covariance ? (*r.covariance)(k / 4, k % 4) : std::nan("");
             });
           }, "(N, 4, 4), NaN where not computed")
      .def_property_readonly("final_cost", [](const RefineBatchResult& b) {
             return BatchScalars<double>(b, [](const RefineResult& r) { return r.summary.final_cost; });
           })
      .def_property_readonly("chi2", [](const RefineBatchResult& b) {
             return BatchScalars<double>(b, [](const RefineResult& r) { return r.summary.chi2; });
           }, "(N,) RefineSummary.chi2")
      .def_property_readonly("dof", [](const RefineBatchResult& b) {
             return BatchScalars<int32_t>(b, [](const RefineResult& r) { return r.summary.dof; });
           })
      .def_property_readonly("residual_scale", [](const RefineBatchResult& b) {
             return BatchScalars<double>(b, [](const RefineResult& r) { return r.summary.residual_scale; });
           })
      .def_property_readonly("iterations", [](const RefineBatchResult& b) {
             return BatchScalars<int32_t>(b, [](const RefineResult& r) { return r.summary.iterations; });
           })
      .def_property_readonly("converged", [](const RefineBatchResult& b) {
             return BatchScalars<bool>(b, [](const RefineResult& r) { return r.summary.converged; });
           })
      .def_property_readonly("keypoint_residual_px", [](const RefineBatchResult& b) {
             return BatchArray(b, {kNumKeypoints}, [](const RefineResult& r, double* o) {
               for (int k = 0; k < kNumKeypoints; ++k) o[k] = r.summary.keypoint_residual_px[k];
             });
           }, "(N, 14) px, -1 where not visible")
      .def("__repr__", [](const RefineBatchResult& b) {
             int ok = 0;
             for (const RefineResult& r : b.results) ok += r.status == RefineStatus::kOk;
             return "RefineBatchResult(" + std::to_string(b.results.size()) + " cars, " + std::to_string(ok) + " ok)";
           });

  // --- calls ---
  m.def("lift", [](const ObjectObservation& observation, const CadTemplate& cad_template, const Camera& camera,
                   const LiftOptions* options) {
          LiftResult result;
          const LiftOptions defaults;
          {
            py::gil_scoped_release release;
            Lift(observation, cad_template, camera, options ? *options : defaults, &result);
          }
          if (result.status == LiftStatus::kInvalidInput) CheckObservation(observation, cad_template, "");
          return result;
        },
        "observation"_a, "cad_template"_a, "camera"_a, "options"_a = nullptr,
        "The paper's closed-form lift (solver/lifting.h). Returns a LiftResult (status says why when it "
        "fails); raises ValueError for an invalid observation or bad options.");
  m.def("refine", [](const ObjectObservation& observation, const CadTemplate& cad_template, const Camera& camera,
                     const Box3d& initial, const RefineOptions* options) {
          return RunRefine(observation, cad_template, camera, &initial, options ? *options : DefaultRefineOptions());
        },
        "observation"_a, "cad_template"_a, "camera"_a, "initial"_a, "options"_a = nullptr,
        "Ceres refinement of [x, y, z, yaw] from `initial` (solver/pose_refiner.h). Returns a RefineResult; "
        "raises ValueError for an invalid observation or bad options.");
  m.def("lift_and_refine", [](const ObjectObservation& observation, const CadTemplate& cad_template,
                              const Camera& camera, const RefineOptions* options) {
          return RunRefine(observation, cad_template, camera, nullptr, options ? *options : DefaultRefineOptions());
        },
        "observation"_a, "cad_template"_a, "camera"_a, "options"_a = nullptr,
        "lift() with options.lift, then refine(); status LIFT_FAILED (and result.lift says why) when the "
        "lift fails.");
  m.def("lift_and_refine_batch", &RunBatch, "keypoints"_a, "dims"_a, "cad_templates"_a, "cameras"_a,
        "sigma_px"_a = py::none(), "visible"_a = py::none(), "orientation"_a = py::none(),
        "orientation_bins"_a = py::none(), "box2d"_a = py::none(), "template_ids"_a = py::none(),
        "camera_ids"_a = py::none(), "options"_a = nullptr, "num_threads"_a = 1,
        "lift_and_refine of N cars on num_threads threads (0 = all cores), the GIL released.\n"
        "  keypoints (N, 14, 2) px; dims (N, 3) (h, w, l) m;\n"
        "  cad_templates: a CadTemplate or a list (one per car, or indexed by template_ids (N,));\n"
        "  cameras: a Camera or a list (one per car, or indexed by camera_ids (N,));\n"
        "  sigma_px (N, 14) px, 0 = not visible, or one number for every keypoint (default 1 px);\n"
        "  visible (N, 14) bool (default all; sigma_px is zeroed where not visible);\n"
        "  orientation (N, 2) (alpha, sigma) rad, a row of NaN = no prior; or orientation_bins (N, n);\n"
        "  box2d (N, 4) (x1, y1, x2, y2) px, a row of NaN = no box.\n"
        "Raises ValueError naming the car for an invalid observation. Returns a RefineBatchResult.");
  m.def("_time_cpp", &TimeCpp, "keypoints"_a, "dims"_a, "cad_templates"_a, "cameras"_a,
        "sigma_px"_a = py::none(), "orientation"_a = py::none(), "box2d"_a = py::none(),
        "options"_a = nullptr, "repeat"_a = 1,
        "Benchmark hook (bench/python_bench.py): seconds of `repeat` rounds of one C++ LiftAndRefine per "
        "car and of LiftAndRefineBatch on 1 thread, inputs as lift_and_refine_batch's, prepared once.");
}

}  // namespace keylift::python
