// numpy <-> keylift conversions for the Python module, in one place: every
// array that enters the module goes through AsDoubleArray (dtype and shape
// checked, errors naming the argument), and every observation through
// ObservationFromArrays, the one function that knows how the Python
// arguments map onto ObjectObservation.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "solver/cad_template.h"
#include "solver/object_observation.h"

namespace keylift::python {

namespace py = pybind11;

// The array type every input is read as (STYLE.md, "Python bindings").
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

// `object` as a C-contiguous float64 array, copied only when it is not one
// already (another dtype, strided). `shape` lists the expected extents, -1
// for any; `shape_text` says it in errors, e.g. "(N, 14, 2)". Throws
// py::type_error for a dtype that is not bool, integer or floating point
// (strings, complex, objects) and py::value_error for a wrong shape, each
// naming `name`.
DoubleArray AsDoubleArray(const py::handle& object,
                          const char* name,
                          const std::vector<py::ssize_t>& shape,
                          const char* shape_text);

// The same for an optional argument: nullopt for None.
std::optional<DoubleArray> AsOptionalDoubleArray(const py::handle& object,
                                                 const char* name,
                                                 const std::vector<py::ssize_t>& shape,
                                                 const char* shape_text);

// New numpy arrays (owning their data) from Eigen values.
py::array_t<double> ToArray(const Eigen::Ref<const Eigen::MatrixXd>& matrix);
py::array_t<double> ToVector(const Eigen::Ref<const Eigen::VectorXd>& vector);

// One car's inputs as raw rows (pointers into the checked arrays above).
struct ObservationRows {
  const double* keypoints = nullptr;    // [14, 2] px
  const double* sigma_px = nullptr;     // [14] px, 0 = not visible; null: sigma_px_all on all
  double sigma_px_all = 1.0;            // px, when sigma_px is null
  const double* visible = nullptr;      // [14] 0/1 (nonzero = visible); null: all visible
  const double* dims_hwl = nullptr;     // [3] m
  const double* orientation = nullptr;  // [2] (alpha, sigma) rad; null or all NaN: none
  const double* bins = nullptr;         // [num_bins] orientation distribution; null: none
  int num_bins = 0;
  const double* box2d = nullptr;        // [4] (x1, y1, x2, y2) px; null or all NaN: none
};

// The ObjectObservation of one car: sigma_px_i = sigma_px[i] (or
// sigma_px_all) where visible[i] != 0, else 0 (not visible). Values are not
// checked here (the template is not known yet): CheckObservation does that
// where the observation is used.
// Throws py::value_error, prefixed by `where` ("" or "car 3: "), for bad
// orientation bins.
ObjectObservation ObservationFromArrays(const ObservationRows& rows, const std::string& where);

// Throws py::value_error(where + message) when ValidateObservation fails (NaN
// in a visible keypoint, a sigma_px outside [1e-6, 1e6] px, dims <= 0, a
// half-NaN box, ...): Python callers get an exception naming the value instead of the
// kInvalidInput status C++ callers get.
void CheckObservation(const ObjectObservation& observation,
                      const CadTemplate& cad_template,
                      const std::string& where);

}  // namespace keylift::python
