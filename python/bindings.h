// The parts of the Python module, each defined in its own file.
#pragma once

#include <pybind11/pybind11.h>

namespace keylift::python {

// solver_bindings.cc: Camera, Box3d, CadTemplate, observations, options,
// lift / refine / lift_and_refine(_batch), custom pose priors.
void BindSolver(pybind11::module_& m);
// kitti_bindings.cc (needs keylift::kitti and keylift::cad): KITTI calib
// files, the shipped template library, evaluate().
void BindKitti(pybind11::module_& m);
// detector_bindings.cc (needs keylift::network): Detector.
void BindDetector(pybind11::module_& m);

}  // namespace keylift::python
