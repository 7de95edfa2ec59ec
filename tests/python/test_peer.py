"""Python results equal the C++ library's on the same inputs to 1e-12: the
C++ peer (tests/python/solver_peer.cc) reads the cars the test writes (17
significant digits) and writes every result field back."""
import os
import tempfile
import unittest

import numpy as np

import keylift
from keylift_test_util import (kitti_data, random_cars, read_kitti_label, read_kitti_p2,
                               read_peer_output, run_peer, sedan_template, write_peer_input)

TOLERANCE = 1e-12


def observation(car):
    return keylift.ObjectObservation(car["uv"], sigma_px=car["sigma_px"], dims=car["dims"],
                                     orientation=car.get("orientation"), box2d=car.get("box2d"))


class PeerTest(unittest.TestCase):
    camera = keylift.Camera.kitti_default()
    template = sedan_template()

    def assert_same(self, py, cpp, where):
        self.assertEqual(int(py.status), cpp["status"], where)
        self.assertEqual(int(py.quality_flags), cpp["quality_flags"], where)
        self.assertEqual(int(py.lift.status), cpp["lift_status"], where)
        if cpp["status"] != 0:
            return
        close = lambda a, b, what: np.testing.assert_allclose(a, b, rtol=TOLERANCE, atol=TOLERANCE,
                                                              err_msg=where + " " + what)
        close(py.box.location_in_cam, cpp["location"], "location")
        close(py.box.dims.as_hwl(), cpp["dims"], "dims")
        close(py.box.yaw, cpp["yaw"], "yaw")
        close(py.summary.initial_cost, cpp["initial_cost"], "initial_cost")
        close(py.summary.final_cost, cpp["final_cost"], "final_cost")
        close(py.summary.keypoint_residual_px, cpp["residuals"], "residuals")
        close(py.summary.chi2, cpp["chi2"], "chi2")
        self.assertEqual(py.summary.dof, cpp["dof"], where)
        close(py.summary.residual_scale, cpp["residual_scale"], "residual_scale")
        close(py.lift.chi2, cpp["lift_chi2"], "lift chi2")
        self.assertEqual(py.lift.dof, cpp["lift_dof"], where)
        self.assertEqual(py.summary.iterations, cpp["iterations"], where)
        self.assertEqual(py.summary.num_starts, cpp["num_starts"], where)
        self.assertEqual(py.covariance is not None, cpp["has_covariance"], where)
        if py.covariance is not None:
            close(py.covariance, cpp["covariance"], "covariance")
        close(py.lift.box.location_in_cam, cpp["lift_location"], "lift location")
        close(py.lift.depth_m, cpp["lift_depth"], "lift depth")

    def compare(self, cars, camera, refine_from_lift=False, **flags):
        options = keylift.RefineOptions()
        options.covariance.compute = flags.get("covariance", False)
        options.priors.use_ground_plane = flags.get("ground", False)
        options.priors.refine_dimensions = flags.get("refine_dims", False)
        options.lift.fit_keypoints = flags.get("fit_keypoints", False)
        options.noise.use_box_fit = flags.get("box_fit", True)
        with tempfile.TemporaryDirectory() as tmp:
            src, out = os.path.join(tmp, "in.txt"), os.path.join(tmp, "out.txt")
            write_peer_input(src, camera, self.template, cars, **flags)
            run_peer([src, out] + (["--refine-from-lift"] if refine_from_lift else []))
            expected = read_peer_output(out)
        self.assertEqual(len(expected), len(cars))
        ok = 0
        for i, (car, cpp) in enumerate(zip(cars, expected)):
            obs = observation(car)
            if refine_from_lift:
                lifted = keylift.lift(obs, self.template, camera, options.lift)
                if not lifted.ok:
                    self.assertEqual(int(lifted.status), cpp["lift_status"])
                    continue
                py = keylift.refine(obs, self.template, camera, lifted.box, options)
                # solver_peer stores the lift in the result as LiftAndRefine does.
                self.assertEqual(int(py.status), cpp["status"])
                np.testing.assert_allclose(py.box.location_in_cam, cpp["location"], rtol=TOLERANCE, atol=TOLERANCE)
                np.testing.assert_allclose(lifted.box.location_in_cam, cpp["lift_location"], rtol=TOLERANCE,
                                           atol=TOLERANCE)
                ok += py.ok
                continue
            py = keylift.lift_and_refine(obs, self.template, camera, options)
            self.assert_same(py, cpp, "car %d %s" % (i, flags))
            ok += py.ok
        # And the batch form on the same cars.
        if not refine_from_lift:
            batch = keylift.lift_and_refine_batch(
                np.stack([c["uv"] for c in cars]), np.stack([c["dims"] for c in cars]), self.template, camera,
                sigma_px=np.stack([c["sigma_px"] for c in cars]),
                orientation=np.stack([c["orientation"] if c.get("orientation") is not None else [np.nan] * 2
                                      for c in cars]),
                box2d=np.stack([c["box2d"] if c.get("box2d") is not None else [np.nan] * 4 for c in cars]),
                options=options)
            for i, cpp in enumerate(expected):
                self.assert_same(batch[i], cpp, "batch car %d" % i)
        return ok

    def test_random_cars_every_option_set(self):
        cars = random_cars(150, 21, self.camera, self.template, sigma_px=2.0)
        for car in cars[::4]:
            car["orientation"] = None
        for car in cars[1::5]:
            car["box2d"] = None
        for flags in ({}, {"covariance": True}, {"fit_keypoints": True, "covariance": True},
                      {"ground": True}, {"refine_dims": True}, {"box_fit": False}):
            ok = self.compare(cars, self.camera, **flags)
            self.assertGreater(ok, 100, flags)
        self.assertGreater(self.compare(cars, self.camera, refine_from_lift=True), 100)

    def test_kitti_label_cars(self):
        kitti = kitti_data()
        if kitti is None:
            self.skipTest("KEYLIFT_DATA is not set (e.g. KEYLIFT_DATA=/work/shared/data)")
        camera = keylift.Camera(read_kitti_p2(os.path.join(kitti, "training", "calib", "000001.txt")), 1242, 375)
        rng = np.random.default_rng(4)
        cars = []
        for frame in range(200):
            for label in read_kitti_label(os.path.join(kitti, "training", "label_2", "%06d.txt" % frame)):
                if label["location"][2] < 2:
                    continue
                box = keylift.Box3d(label["location"], label["dims"], label["yaw"])
                points = np.array([box.point_in_camera(k) for k in self.template.keypoints])
                uv = camera.project(points) + rng.normal(0, 1.5, (14, 2))
                sigma_px = np.where(rng.random(14) < 0.7, 1.5 / np.sqrt(rng.uniform(0.3, 1.0, 14)), 0.0)
                cars.append(dict(uv=uv, sigma_px=sigma_px, dims=label["dims"],
                                 orientation=np.array([label["alpha"], 0.2]), box2d=label["box2d"]))
        self.assertGreater(len(cars), 300)
        self.assertGreater(self.compare(cars, camera, covariance=True), 250)


if __name__ == "__main__":
    unittest.main()
