// The Python module `keylift` (pybind11). The bindings follow STYLE.md's
// "Python bindings": the C++ API as it is with snake_case names, numpy
// arrays in and out (shapes in each docstring), the GIL released around the
// solver, C++ exceptions as ValueError (std::invalid_argument: bad options,
// bad values) and RuntimeError (std::runtime_error: bad files) with the
// library's message.
//
//   import keylift, numpy as np
//   camera = keylift.Camera(721.5, 721.5, 609.6, 172.9, 1242, 375)
//   obs = keylift.ObjectObservation(uv, sigma_px=2.0, dims=(1.5, 1.6, 3.9))
//   result = keylift.lift_and_refine(obs, template, camera)
//   print(result.box, result.quality_flags)
#include <pybind11/pybind11.h>

#include "python/bindings.h"

PYBIND11_MODULE(keylift, m) {
  m.doc() =
      "keylift: monocular 3D car boxes from 2D keypoints (closed-form lift + Ceres refinement). "
      "Camera 0 of KITTI: x right, y down, z forward, metres; dims are (h, w, l); yaw is "
      "KITTI rotation_y.";
  m.attr("__version__") = KEYLIFT_VERSION;
  keylift::python::BindSolver(m);
#ifdef KEYLIFT_PYTHON_HAVE_KITTI
  keylift::python::BindKitti(m);
  m.attr("HAVE_KITTI") = true;
#else
  m.attr("HAVE_KITTI") = false;
#endif
#ifdef KEYLIFT_PYTHON_HAVE_NETWORK
  keylift::python::BindDetector(m);
  m.attr("HAVE_DETECTOR") = true;
#else
  m.attr("HAVE_DETECTOR") = false;
#endif
}
