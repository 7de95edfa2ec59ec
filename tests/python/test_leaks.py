"""No leak over 10,000 calls, measured: the process's resident memory
(VmRSS), Python's traced allocations (tracemalloc), the number of live
objects the collector tracks, and the reference counts of the arguments,
each before and after 10,000 calls (after a warm-up of 1,000), for the
single call with results read, the error path, the batch and a Python
prior. Prints the figures."""
import gc
import sys
import tracemalloc
import unittest

import numpy as np

import keylift
from keylift_test_util import make_box, nearest_keypoints, observe_arrays, sedan_template

CALLS = 10000


def rss_kib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


class LeakTest(unittest.TestCase):
    camera = keylift.Camera.kitti_default()
    template = sedan_template()

    def measure(self, name, call, watched):
        for _ in range(1000):
            call()
        gc.collect()
        refs = [sys.getrefcount(o) for o in watched]
        objects = len(gc.get_objects())
        rss = rss_kib()
        tracemalloc.start()
        before, _ = tracemalloc.get_traced_memory()
        for _ in range(CALLS):
            call()
        gc.collect()
        after, _ = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rss_growth = rss_kib() - rss
        object_growth = len(gc.get_objects()) - objects
        print("%-28s %d calls: RSS %+d KiB, traced %+d B, gc objects %+d, refcounts %s -> %s" % (
            name, CALLS, rss_growth, after - before, object_growth, refs,
            [sys.getrefcount(o) for o in watched]), file=sys.stderr)
        self.assertEqual([sys.getrefcount(o) for o in watched], refs, name)
        self.assertLess(after - before, 64 * 1024, name)  # < 7 B a call
        self.assertLess(object_growth, 100, name)
        # RSS moves with the allocator's pages; one leaked 100-byte object a
        # call would be ~1 MiB.
        self.assertLess(rss_growth, 1024, name)

    def setUp(self):
        truth = make_box(1.0, 15.0, 0.4)
        self.uv, self.sigma_px, self.box2d = observe_arrays(truth, self.template, self.camera,
                                                              nearest_keypoints(truth, self.template, 8))
        self.dims = truth.dims.as_hwl()

    def test_single_call_and_its_results(self):
        options = keylift.RefineOptions()
        options.covariance.compute = True
        uv, sigma_px, dims, box2d = self.uv, self.sigma_px, self.dims, self.box2d

        def call():
            obs = keylift.ObjectObservation(uv, sigma_px=sigma_px, dims=dims, orientation=(0.3, 0.2),
                                            box2d=box2d)
            r = keylift.lift_and_refine(obs, self.template, self.camera, options)
            (r.box.location_in_cam, r.covariance, r.quality_flags, r.summary.keypoint_residual_px,
             r.lift.box, repr(r))

        self.measure("lift_and_refine", call, [self.template, self.camera, options, uv, sigma_px, dims, box2d])

    def test_error_path(self):
        bad = self.uv.copy()
        bad[np.flatnonzero(self.sigma_px)[0]] = np.nan
        sigma_px = self.sigma_px

        def call():
            try:
                keylift.lift(keylift.ObjectObservation(bad, sigma_px=sigma_px, dims=self.dims),
                             self.template, self.camera)
            except ValueError:
                pass
            try:
                keylift.ObjectObservation(bad[:3], dims=self.dims)
            except ValueError:
                pass
            try:
                keylift.ObjectObservation(bad.astype(str), dims=self.dims)
            except TypeError:
                pass

        self.measure("error paths", call, [bad, sigma_px, self.template, self.camera])

    def test_batch(self):
        n = 4
        keypoints = np.repeat(self.uv[None], n, 0)
        dims = np.tile(self.dims, (n, 1))
        sigma_px = np.tile(self.sigma_px, (n, 1))
        cameras = [self.camera]

        def call():
            b = keylift.lift_and_refine_batch(keypoints, dims, self.template, cameras, sigma_px=sigma_px)
            b.location_in_cam, b.yaw, b.covariance, b[0]

        self.measure("lift_and_refine_batch", call, [keypoints, dims, sigma_px, cameras, self.template])

    def test_python_prior(self):
        def residuals(pose):
            return [(pose[2] - 15.0) / 0.5]

        prior = keylift.PythonPosePrior(1, residuals)
        options = keylift.RefineOptions()
        options.priors.custom = [prior]
        obs = keylift.ObjectObservation(self.uv, sigma_px=self.sigma_px, dims=self.dims, box2d=self.box2d,
                                        orientation=(0.3, 0.2))

        def call():
            keylift.lift_and_refine(obs, self.template, self.camera, options)

        self.measure("PythonPosePrior", call, [residuals, prior, options, obs])


if __name__ == "__main__":
    unittest.main()
