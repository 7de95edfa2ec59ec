#include "python/conversions.h"

#include <cmath>
#include <sstream>

namespace keylift::python {

namespace {

std::string ShapeString(const py::array& array) {
  std::ostringstream out;
  out << "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) {
    out << (i ? ", " : "") << array.shape(i);
  }
  out << (array.ndim() == 1 ? ",)" : ")");
  return out.str();
}

bool AllNan(const double* values, int n) {
  for (int i = 0; i < n; ++i) {
    if (!std::isnan(values[i])) return false;
  }
  return true;
}

}  // namespace

DoubleArray AsDoubleArray(const py::handle& object,
                          const char* name,
                          const std::vector<py::ssize_t>& shape,
                          const char* shape_text) {
  const auto check_shape = [&](const DoubleArray& array) {
    bool ok = array.ndim() == static_cast<py::ssize_t>(shape.size());
    for (size_t i = 0; ok && i < shape.size(); ++i) {
      ok = shape[i] < 0 || array.shape(i) == shape[i];
    }
    if (!ok) {
      throw py::value_error(std::string(name) + ": shape " + ShapeString(array) + " is not " +
                            shape_text);
    }
  };
  // The fast path: already a C-contiguous float64 array (no copy, no cast).
  if (DoubleArray::check_(object)) {
    DoubleArray array = py::reinterpret_borrow<DoubleArray>(object);
    check_shape(array);
    return array;
  }
  if (object.is_none()) {
    throw py::type_error(std::string(name) + ": expected an array of shape " + shape_text +
                         ", got None");
  }
  // numpy's own conversion first, to see the dtype before forcing a cast
  // (forcecast would turn a string array into a ValueError deep in numpy).
  const py::array raw = py::array::ensure(object);
  if (!raw) {
    throw py::type_error(std::string(name) + ": expected an array of shape " + shape_text +
                         ", got " + std::string(py::str(py::type::handle_of(object).attr("__name__"))));
  }
  const char kind = raw.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u' && kind != 'f') {
    throw py::type_error(std::string(name) + ": dtype " + std::string(py::str(raw.dtype())) +
                         " is not a real number type (expected float64 or convertible)");
  }
  DoubleArray array = DoubleArray::ensure(raw);
  if (!array) throw py::error_already_set();
  check_shape(array);
  return array;
}

std::optional<DoubleArray> AsOptionalDoubleArray(const py::handle& object,
                                                 const char* name,
                                                 const std::vector<py::ssize_t>& shape,
                                                 const char* shape_text) {
  if (object.is_none()) return std::nullopt;
  return AsDoubleArray(object, name, shape, shape_text);
}

py::array_t<double> ToArray(const Eigen::Ref<const Eigen::MatrixXd>& matrix) {
  py::array_t<double> out({matrix.rows(), matrix.cols()});
  auto view = out.mutable_unchecked<2>();
  for (Eigen::Index r = 0; r < matrix.rows(); ++r) {
    for (Eigen::Index c = 0; c < matrix.cols(); ++c) view(r, c) = matrix(r, c);
  }
  return out;
}

py::array_t<double> ToVector(const Eigen::Ref<const Eigen::VectorXd>& vector) {
  py::array_t<double> out(vector.size());
  auto view = out.mutable_unchecked<1>();
  for (Eigen::Index i = 0; i < vector.size(); ++i) view(i) = vector(i);
  return out;
}

void CheckObservation(const ObjectObservation& observation,
                      const CadTemplate& cad_template,
                      const std::string& where) {
  const std::string why = ValidateObservation(observation, cad_template);
  if (!why.empty()) throw py::value_error(where + why);
}

ObjectObservation ObservationFromArrays(const ObservationRows& rows, const std::string& where) {
  ObjectObservation observation;
  for (int i = 0; i < kNumKeypoints; ++i) {
    observation.uv_in_image[i] = Eigen::Vector2d(rows.keypoints[2 * i], rows.keypoints[2 * i + 1]);
    const double sigma = rows.sigma_px ? rows.sigma_px[i] : rows.sigma_px_all;
    const bool visible = rows.visible ? rows.visible[i] != 0.0 : true;
    // A NaN sigma stays NaN (and is refused) even where not visible.
    observation.sigma_px[i] = visible || std::isnan(sigma) ? sigma : 0.0;
  }
  observation.dims = Dimensions{rows.dims_hwl[0], rows.dims_hwl[1], rows.dims_hwl[2]};
  if (rows.bins != nullptr) {
    try {
      observation.orientation = OrientationPrior::FromBins(
          std::vector<double>(rows.bins, rows.bins + rows.num_bins));
    } catch (const std::invalid_argument& e) {
      throw py::value_error(where + "orientation_bins: " + e.what());
    }
  } else if (rows.orientation != nullptr && !AllNan(rows.orientation, 2)) {
    observation.orientation = OrientationPrior{rows.orientation[0], rows.orientation[1]};
  }
  if (rows.box2d != nullptr && !AllNan(rows.box2d, 4)) {
    observation.box2d = Eigen::Vector4d(rows.box2d[0], rows.box2d[1], rows.box2d[2], rows.box2d[3]);
  }
  return observation;
}

}  // namespace keylift::python
