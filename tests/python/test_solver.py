"""The solver from Python on known answers (cases from tests/solver/)."""
import math
import unittest

import numpy as np

import keylift
from keylift_test_util import (SEDAN_DIMS, make_box, nearest_keypoints, observe,
                               random_cars, sedan_template)


def yaw_error(a, b):
    return abs(math.remainder(a - b, 2 * math.pi))


class OrientationPriorTest(unittest.TestCase):
    def test_circular_mean_across_the_pi_seam(self):
        bins = np.zeros(72)
        bins[35] = bins[36] = 0.5
        prior = keylift.OrientationPrior.from_bins(bins)
        self.assertAlmostEqual(abs(prior.alpha), math.pi, delta=1e-9)
        self.assertLess(prior.sigma, 0.1)
        one_hot = np.zeros(72)
        one_hot[9] = 3.0
        sharp = keylift.OrientationPrior.from_bins(one_hot)
        self.assertAlmostEqual(sharp.alpha, 47.5 * math.pi / 180, delta=1e-12)
        self.assertAlmostEqual(sharp.sigma, math.pi / 72, delta=1e-12)
        self.assertAlmostEqual(keylift.OrientationPrior.from_bins(np.ones(72)).sigma, math.pi, delta=1e-12)
        for bad in ([], [1.0, float("nan")], [0.0, 0.0], [1.0, -0.5]):
            with self.assertRaises(ValueError):
                keylift.OrientationPrior.from_bins(np.array(bad))


class CameraTest(unittest.TestCase):
    def test_intrinsics_and_round_trip(self):
        camera = keylift.Camera(721.5377, 721.5377, 609.5593, 172.854, 1242, 375)
        self.assertEqual((camera.fx, camera.cx, camera.image_width, camera.image_height),
                         (721.5377, 609.5593, 1242, 375))
        np.testing.assert_array_equal(camera.translation, np.zeros(3))
        point = np.array([1.5, 1.2, 20.0])
        uv = camera.project(point[None])[0]
        np.testing.assert_allclose(uv, [721.5377 * 1.5 / 20 + 609.5593, 721.5377 * 1.2 / 20 + 172.854],
                                   rtol=1e-15)
        np.testing.assert_allclose(camera.back_project(uv, 20.0), point, atol=1e-12)

    def test_kitti_default_keeps_the_translation(self):
        camera = keylift.Camera.kitti_default()
        self.assertEqual((camera.image_width, camera.image_height), (1242, 375))
        self.assertAlmostEqual(camera.translation[0], 0.06, delta=0.01)
        same = keylift.Camera(camera.projection, 1242, 375)
        np.testing.assert_array_equal(same.projection, camera.projection)
        point = np.array([[-3.0, 1.6, 12.0]])
        uv = camera.project(point)[0]
        np.testing.assert_allclose(camera.back_project(uv, 12.0), point[0], atol=1e-12)
        self.assertFalse(keylift.Camera(camera.projection).has_image_size)
        self.assertIn("fx=707.049", repr(camera))


class LiftAndRefineTest(unittest.TestCase):
    camera = keylift.Camera.kitti_default()
    template = sedan_template()

    def test_noise_free_lift_is_exact_with_vertical_pairs(self):
        rng = np.random.default_rng(7)
        tested = 0
        for _ in range(200):
            truth = make_box(rng.uniform(-12, 12), rng.uniform(6, 60), rng.uniform(-math.pi, math.pi))
            obs = observe(truth, self.template, self.camera, nearest_keypoints(truth, self.template, 8),
                          alpha_sigma=0.1)
            lifted = keylift.lift(obs, self.template, self.camera)
            if lifted.status == keylift.LiftStatus.NO_VISIBLE_PAIR:
                continue
            self.assertTrue(lifted.ok, lifted.message)
            tested += 1
            np.testing.assert_allclose(lifted.box.location_in_cam, truth.location_in_cam, atol=1e-6)
            self.assertLess(yaw_error(lifted.box.yaw, truth.yaw), 1e-6)
        self.assertGreater(tested, 100)

    def test_noise_free_round_trip_recovers_the_pose_with_both_backends(self):
        rng = np.random.default_rng(11)
        tested = 0
        for _ in range(60):
            truth = make_box(rng.uniform(-10, 10), rng.uniform(6, 50), rng.uniform(-math.pi, math.pi))
            obs = observe(truth, self.template, self.camera, nearest_keypoints(truth, self.template, 8),
                          alpha_sigma=0.2)
            for backend in (keylift.RefineOptions.Backend.TINY_SOLVER,
                            keylift.RefineOptions.Backend.CERES_PROBLEM):
                options = keylift.RefineOptions()
                options.solver.backend = backend
                result = keylift.lift_and_refine(obs, self.template, self.camera, options)
                if result.status == keylift.RefineStatus.LIFT_FAILED:
                    continue
                tested += 1
                self.assertTrue(result.ok, result.summary.message)
                np.testing.assert_allclose(result.box.location_in_cam, truth.location_in_cam, atol=1e-6)
                self.assertLess(yaw_error(result.box.yaw, truth.yaw), 1e-6)
                self.assertTrue(result.summary.converged)
                self.assertFalse(result.quality_flags & keylift.QualityFlag.HIGH_RESIDUAL)
        self.assertGreater(tested, 60)

    def test_refine_from_a_perturbed_start_and_the_covariance(self):
        truth = make_box(2.0, 18.0, 0.7)
        obs = observe(truth, self.template, self.camera, nearest_keypoints(truth, self.template, 9),
                      sigma_px=0.5, rng=np.random.default_rng(3), alpha_sigma=0.2)
        start = keylift.Box3d(truth.location_in_cam + np.array([0.3, 0.0, 1.0]), truth.dims, truth.yaw + 0.1)
        options = keylift.RefineOptions()
        options.covariance.compute = True
        result = keylift.refine(obs, self.template, self.camera, start, options)
        self.assertTrue(result.ok)
        self.assertLess(np.linalg.norm(result.box.location_in_cam - truth.location_in_cam), 0.3)
        cov = result.covariance
        self.assertEqual(cov.shape, (4, 4))
        np.testing.assert_allclose(cov, cov.T, atol=1e-15)
        self.assertTrue(np.all(np.linalg.eigvalsh(cov) > 0))
        self.assertEqual(result.summary.num_visible_keypoints, 9)
        self.assertEqual(result.summary.keypoint_residual_px.shape, (14,))
        self.assertEqual(int((result.summary.keypoint_residual_px < 0).sum()), 5)
        self.assertIsNone(keylift.refine(obs, self.template, self.camera, start).covariance)

    def test_failures_are_statuses_and_flags(self):
        truth = make_box(0.0, 15.0, 0.3)
        # No vertical pair: wheels only.
        obs = observe(truth, self.template, self.camera, [0, 1, 2, 3])
        lifted = keylift.lift(obs, self.template, self.camera)
        self.assertEqual(lifted.status, keylift.LiftStatus.NO_VISIBLE_PAIR)
        self.assertFalse(lifted.ok)
        self.assertIn("no_visible_vertical_pair", repr(lifted))
        result = keylift.lift_and_refine(obs, self.template, self.camera)
        self.assertEqual(result.status, keylift.RefineStatus.LIFT_FAILED)
        self.assertTrue(result.quality_flags & keylift.QualityFlag.LIFT_FAILED)
        self.assertEqual(result.lift.status, keylift.LiftStatus.NO_VISIBLE_PAIR)
        # Three keypoints (one pair + one): refined, flagged FEW_KEYPOINTS.
        obs = observe(truth, self.template, self.camera, [4, 6, 12], alpha_sigma=0.1)
        result = keylift.lift_and_refine(obs, self.template, self.camera)
        self.assertTrue(result.ok)
        self.assertTrue(result.quality_flags & keylift.QualityFlag.FEW_KEYPOINTS)
        self.assertIsInstance(result.quality_flags, keylift.QualityFlag)
        self.assertEqual(keylift.quality_flags_to_string(int(result.quality_flags)), "few_keypoints")

    def test_summary_chi2_at_the_stated_sigmas(self):
        # Noise-free: chi2 ~ 0; noise at the stated sigma: reduced chi2 ~ 1 over many cars.
        cars = random_cars(300, 17, self.camera, self.template, sigma_px=1.5)
        options = keylift.RefineOptions()
        options.noise.use_box_fit = False  # the box term's sigma is not the noise's
        batch = keylift.lift_and_refine_batch(np.stack([c["uv"] for c in cars]), np.stack([c["dims"] for c in cars]),
                                              self.template, self.camera,
                                              sigma_px=np.stack([c["sigma_px"] for c in cars]),
                                              orientation=np.stack([c["orientation"] for c in cars]),
                                              options=options)
        ok = batch.ok
        self.assertGreater(ok.sum(), 250)
        # The median of chi2 / dof with 12 degrees of freedom is 0.945 (a few
        # cars refined to a wrong yaw would pull a mean).
        reduced = np.median(batch.chi2[ok] / batch.dof[ok])
        self.assertGreater(reduced, 0.8)
        self.assertLess(reduced, 1.1)
        np.testing.assert_array_equal(batch.dof[ok], 2 * 8 - 4)
        np.testing.assert_allclose(batch.residual_scale[ok], np.maximum(1.0, batch.chi2[ok] / batch.dof[ok]))
        truth = make_box(1.0, 15.0, 0.4)
        exact = keylift.lift_and_refine(observe(truth, self.template, self.camera,
                                                nearest_keypoints(truth, self.template, 8), alpha_sigma=0.2),
                                        self.template, self.camera, options)
        self.assertLess(exact.summary.chi2, 1e-12)
        self.assertEqual(exact.summary.dof, 12)
        self.assertEqual(exact.summary.residual_scale, 1.0)
        self.assertIn("chi2=", repr(exact.summary))

    def test_box_fit_needs_an_image_size(self):
        truth = make_box(1.0, 20.0, 0.3)
        camera = keylift.Camera(self.camera.projection)  # no image size
        obs = observe(truth, self.template, camera, nearest_keypoints(truth, self.template, 8), alpha_sigma=0.1)
        result = keylift.lift_and_refine(obs, self.template, camera)
        self.assertEqual(result.status, keylift.RefineStatus.INVALID_INPUT)
        self.assertIn("image size", result.summary.message)

    def test_batch_equals_single_calls_whatever_the_thread_count(self):
        cars = random_cars(40, 5, self.camera, self.template)
        for car in cars[::3]:
            car["orientation"] = np.array([np.nan, np.nan])  # no prior: 4 yaw starts
        second = keylift.Camera(np.array([[900.0, 0, 640, 0], [0, 900, 360, 0], [0, 0, 1, 0]]), 1280, 720)
        camera_ids = np.arange(40) % 2
        for car, cid in zip(cars, camera_ids):
            if cid == 1:  # re-observe with the second camera
                from keylift_test_util import observe_arrays
                car["uv"], car["sigma_px"], car["box2d"] = observe_arrays(
                    car["truth"], self.template, second, nearest_keypoints(car["truth"], self.template, 8))
        args = dict(keypoints=np.stack([c["uv"] for c in cars]), dims=np.stack([c["dims"] for c in cars]),
                    cad_templates=self.template, cameras=[self.camera, second], camera_ids=camera_ids,
                    sigma_px=np.stack([c["sigma_px"] for c in cars]),
                    orientation=np.stack([c["orientation"] for c in cars]),
                    box2d=np.stack([c["box2d"] for c in cars]))
        serial = keylift.lift_and_refine_batch(**args, num_threads=1)
        self.assertEqual(len(serial), 40)
        for threads in (2, 3, 0):
            batch = keylift.lift_and_refine_batch(**args, num_threads=threads)
            np.testing.assert_array_equal(batch.location_in_cam, serial.location_in_cam)
            np.testing.assert_array_equal(batch.yaw, serial.yaw)
            np.testing.assert_array_equal(batch.quality_flags, serial.quality_flags)
        for i, (car, cid) in enumerate(zip(cars, camera_ids)):
            o = car["orientation"]
            obs = keylift.ObjectObservation(car["uv"], sigma_px=car["sigma_px"], dims=car["dims"],
                                            orientation=None if np.isnan(o[0]) else o, box2d=car["box2d"])
            single = keylift.lift_and_refine(obs, self.template, [self.camera, second][cid])
            self.assertEqual(single.status, serial[i].status)
            np.testing.assert_array_equal(single.box.location_in_cam, serial.location_in_cam[i])
            self.assertEqual(single.box.yaw, serial.yaw[i])
            self.assertEqual(single.summary.final_cost, serial[i].summary.final_cost)
        self.assertTrue(serial.ok.all())
        self.assertEqual(serial.status.dtype, np.int32)
        self.assertTrue(np.isnan(serial.covariance).all())
        self.assertIn("40 cars", repr(serial))

    def test_visible_mask_equals_zero_sigma(self):
        truth = make_box(-2.0, 14.0, 2.0)
        obs = observe(truth, self.template, self.camera, list(range(14)), alpha_sigma=0.2)
        visible = np.zeros(14, bool)
        visible[nearest_keypoints(truth, self.template, 7)] = True
        masked = keylift.ObjectObservation(obs.uv_in_image, visible=visible, dims=obs.dims,
                                           orientation=obs.orientation, box2d=obs.box2d)
        zeroed = keylift.ObjectObservation(obs.uv_in_image, sigma_px=visible.astype(float), dims=obs.dims,
                                           orientation=obs.orientation, box2d=obs.box2d)
        a = keylift.lift_and_refine(masked, self.template, self.camera)
        b = keylift.lift_and_refine(zeroed, self.template, self.camera)
        self.assertEqual(masked.num_visible(), 7)
        np.testing.assert_array_equal(a.box.location_in_cam, b.box.location_in_cam)


class PythonPosePriorTest(unittest.TestCase):
    camera = keylift.Camera.kitti_default()
    template = sedan_template()

    def test_a_depth_prior_reaches_both_backends_and_the_covariance(self):
        truth = make_box(-2.0, 20.0, 1.1)
        obs = observe(truth, self.template, self.camera, nearest_keypoints(truth, self.template, 9),
                      sigma_px=1.0, rng=np.random.default_rng(1))
        options = keylift.RefineOptions()
        options.covariance.compute = True
        plain = keylift.lift_and_refine(obs, self.template, self.camera, options)
        target = truth.location_in_cam[2] + 1.0
        self.assertGreater(abs(plain.box.location_in_cam[2] - target), 0.5)
        analytic = keylift.PythonPosePrior(1, lambda p: [(p[2] - target) / 0.01],
                                           lambda p: [[0.0, 0.0, 100.0, 0.0]])
        numeric = keylift.PythonPosePrior(1, lambda p: np.array([(p[2] - target) / 0.01]))
        results = []
        for prior in (analytic, numeric):
            for backend in (keylift.RefineOptions.Backend.TINY_SOLVER,
                            keylift.RefineOptions.Backend.CERES_PROBLEM):
                options.priors.custom = [prior]
                options.solver.backend = backend
                r = keylift.lift_and_refine(obs, self.template, self.camera, options)
                self.assertTrue(r.ok, r.summary.message)
                self.assertAlmostEqual(r.box.location_in_cam[2], target, delta=0.02)
                self.assertLess(r.covariance[2, 2], 1.0001e-4)
                results.append(r)
        for r in results[1:]:
            np.testing.assert_allclose(r.box.location_in_cam, results[0].box.location_in_cam, atol=1e-4)
        residuals, jacobian = analytic.evaluate(np.array([0, 0, target + 0.01, 0]))
        np.testing.assert_allclose(residuals, [1.0])
        np.testing.assert_allclose(numeric.evaluate([0, 0, target, 0])[1], [[0, 0, 100, 0]], rtol=1e-6)
        self.assertEqual(len(options.priors.custom), 1)

    def test_in_the_batch_on_several_threads(self):
        cars = random_cars(12, 9, self.camera, self.template)
        calls = []

        def pull_to_ten(pose):
            calls.append(1)
            return [(pose[2] - 10.0) / 0.05]

        options = keylift.RefineOptions()
        options.priors.custom = [keylift.PythonPosePrior(1, pull_to_ten)]
        batch = keylift.lift_and_refine_batch(np.stack([c["uv"] for c in cars]), np.stack([c["dims"] for c in cars]),
                                              self.template, self.camera,
                                              orientation=np.stack([c["orientation"] for c in cars]),
                                              box2d=np.stack([c["box2d"] for c in cars]), options=options,
                                              num_threads=3)
        self.assertTrue(batch.ok.all())
        self.assertGreater(len(calls), 12)
        serial = keylift.lift_and_refine_batch(np.stack([c["uv"] for c in cars]), np.stack([c["dims"] for c in cars]),
                                               self.template, self.camera,
                                               orientation=np.stack([c["orientation"] for c in cars]),
                                               box2d=np.stack([c["box2d"] for c in cars]), options=options)
        np.testing.assert_array_equal(batch.location_in_cam, serial.location_in_cam)

    def test_an_exception_in_the_prior_is_raised_by_the_call(self):
        truth = make_box(1.0, 15.0, 0.4)
        obs = observe(truth, self.template, self.camera, nearest_keypoints(truth, self.template, 8), alpha_sigma=0.2)

        def broken(pose):
            raise KeyError("no such sensor")

        options = keylift.RefineOptions()
        options.priors.custom = [keylift.PythonPosePrior(1, broken)]
        with self.assertRaisesRegex(RuntimeError, "no such sensor"):
            keylift.lift_and_refine(obs, self.template, self.camera, options)
        options.priors.custom = [keylift.PythonPosePrior(2, lambda p: [1.0])]  # wrong length
        with self.assertRaisesRegex(RuntimeError, r"residuals: shape \(1,\) is not \(num_residuals,\)"):
            keylift.lift_and_refine(obs, self.template, self.camera, options)
        options.priors.custom = [keylift.PythonPosePrior(1, lambda p: [float("nan")])]
        self.assertEqual(keylift.lift_and_refine(obs, self.template, self.camera, options).status,
                         keylift.RefineStatus.SOLVER_FAILED)
        with self.assertRaises(ValueError):
            keylift.PythonPosePrior(keylift.MAX_CUSTOM_PRIOR_RESIDUALS + 1, lambda p: p)
        with self.assertRaises(TypeError):
            keylift.PythonPosePrior(1, 3.0)


class ReprTest(unittest.TestCase):
    def test_readable(self):
        camera = keylift.Camera.kitti_default()
        template = sedan_template()
        truth = make_box(1.0, 15.0, 0.4)
        obs = observe(truth, template, camera, nearest_keypoints(truth, template, 8), alpha_sigma=0.2)
        result = keylift.lift_and_refine(obs, template, camera)
        self.assertRegex(repr(result), r"^RefineResult\(status=ok, box=Box3d\(location_in_cam=\[1, 1.65, 15\]")
        self.assertRegex(repr(result.summary), r"^RefineSummary\(converged=True, iterations=\d+")
        self.assertIn("num_visible=8", repr(obs))
        self.assertIn("test_sedan_vertical", repr(template))
        self.assertEqual(repr(keylift.Dimensions(*SEDAN_DIMS)), "Dimensions(h=1.52, w=1.63, l=3.88)")
        self.assertIn("cost", result.summary.brief_report())


if __name__ == "__main__":
    unittest.main()
