"""Bad inputs raise Python exceptions that name the problem; none crashes the
interpreter (a crash fails this whole test)."""
import os
import tempfile
import unittest

import numpy as np

import keylift
from keylift_test_util import make_box, nearest_keypoints, observe_arrays, sedan_template


class ErrorTest(unittest.TestCase):
    camera = keylift.Camera.kitti_default()
    template = sedan_template()
    truth = make_box(1.0, 15.0, 0.4)

    def arrays(self):
        uv, sigma_px, box2d = observe_arrays(self.truth, self.template, self.camera,
                                               nearest_keypoints(self.truth, self.template, 8))
        return uv, sigma_px, box2d

    def obs(self, **changes):
        uv, sigma_px, box2d = self.arrays()
        args = dict(keypoints=uv, sigma_px=sigma_px, dims=self.truth.dims, orientation=(0.3, 0.2), box2d=box2d)
        args.update(changes)
        return keylift.ObjectObservation(**args)

    def test_wrong_shapes(self):
        uv, sigma_px, box2d = self.arrays()
        with self.assertRaisesRegex(ValueError, r"keypoints: shape \(13, 2\) is not \(14, 2\)"):
            self.obs(keypoints=uv[:13])
        with self.assertRaisesRegex(ValueError, r"sigma_px: shape \(14, 1\) is not \(14,\) px, or a number"):
            self.obs(sigma_px=sigma_px[:, None])
        with self.assertRaisesRegex(ValueError, r"box2d: shape \(3,\)"):
            self.obs(box2d=box2d[:3])
        with self.assertRaisesRegex(ValueError, r"dims: shape \(2,\)"):
            self.obs(dims=(1.5, 1.6))
        with self.assertRaisesRegex(ValueError, r"projection: shape \(3, 3\) is not \(3, 4\)"):
            keylift.Camera(np.eye(3))
        with self.assertRaisesRegex(ValueError, r"keypoints: shape \(14, 2\) is not \(14, 3\)"):
            keylift.CadTemplate("t", np.zeros((14, 2)), (1.5, 1.6, 3.9))
        with self.assertRaisesRegex(ValueError, r"points_in_cam: shape \(3,\) is not \(N, 3\)"):
            self.camera.project(np.ones(3))
        n = 5
        good = dict(keypoints=np.repeat(uv[None], n, 0), dims=np.tile(self.truth.dims.as_hwl(), (n, 1)),
                    cad_templates=self.template, cameras=self.camera)
        self.assertTrue(keylift.lift_and_refine_batch(**good).ok.all() is not None)
        for name, value, pattern in (
                ("keypoints", np.zeros((n, 14, 3)), r"keypoints: shape \(5, 14, 3\) is not \(N, 14, 2\)"),
                ("dims", np.ones((n - 1, 3)), r"dims: shape \(4, 3\) is not \(N, 3\)"),
                ("sigma_px", np.ones((n, 13)), r"sigma_px: shape \(5, 13\)"),
                ("orientation", np.ones((n, 3)), r"orientation: shape \(5, 3\)"),
                ("box2d", np.ones(4), r"box2d: shape \(4,\)"),
                ("camera_ids", np.array([0, 0, 0, 0, 1]), r"camera_ids\[4\] = 1 is not an index into cameras"),
                ("cad_templates", [self.template, self.template], r"cad_templates: 2 given for 5 cars"),
                ("num_threads", -1, r"num_threads = -1")):
            with self.assertRaisesRegex(ValueError, pattern, msg=name):
                keylift.lift_and_refine_batch(**dict(good, **{name: value}))
        with self.assertRaisesRegex(ValueError, "orientation or orientation_bins"):
            keylift.lift_and_refine_batch(**good, orientation=np.zeros((n, 2)), orientation_bins=np.ones((n, 72)))

    def test_nan_and_bad_values_name_the_value(self):
        uv, sigma_px, box2d = self.arrays()
        visible = int(np.flatnonzero(sigma_px)[0])
        bad_uv = uv.copy()
        bad_uv[visible, 1] = np.nan
        with self.assertRaisesRegex(ValueError, "keypoint %s is visible but not finite" % keylift.KEYPOINT_NAMES[visible]):
            keylift.lift(self.obs(keypoints=bad_uv), self.template, self.camera)
        hidden = int(np.flatnonzero(sigma_px == 0)[0])
        ok_uv = uv.copy()
        ok_uv[hidden] = np.nan  # not visible: ignored
        self.assertTrue(keylift.lift_and_refine(self.obs(keypoints=ok_uv), self.template, self.camera).ok)
        cases = (
            (dict(sigma_px=np.where(sigma_px > 0, -1.0, 0.0)), "sigma"),
            (dict(sigma_px=np.where(sigma_px > 0, 1e7, 0.0)), "sigma"),
            (dict(sigma_px=np.where(sigma_px > 0, np.nan, 0.0)), "sigma"),
            (dict(sigma_px=float("inf")), "sigma"),
            (dict(dims=(np.nan, 1.6, 3.9)), r"dimensions \(h, w, l\) = \(nan"),
            (dict(dims=(-1.5, 1.6, 3.9)), "dimensions"),
            (dict(orientation=(0.3, 0.0)), "sigma"),
            (dict(orientation=(np.nan, 0.2)), "orientation"),
            (dict(box2d=np.array([10, 10, 5, 20.0])), "box"),
            (dict(box2d=np.array([10, np.nan, 50, 20.0])), "box"),
        )
        for change, word in cases:
            obs = self.obs(**change)
            for call in (lambda: keylift.lift(obs, self.template, self.camera),
                         lambda: keylift.lift_and_refine(obs, self.template, self.camera),
                         lambda: keylift.refine(obs, self.template, self.camera, self.truth)):
                with self.assertRaisesRegex(ValueError, word, msg=str(change)):
                    call()
            self.assertNotEqual(keylift.validate_observation(obs, self.template), "")
        with self.assertRaisesRegex(ValueError, r"car 2: keypoint %s" % keylift.KEYPOINT_NAMES[visible]):
            k = np.repeat(uv[None], 4, 0)
            k[2, visible, 0] = np.inf
            keylift.lift_and_refine_batch(k, np.tile(self.truth.dims.as_hwl(), (4, 1)), self.template,
                                          self.camera, sigma_px=np.repeat(sigma_px[None], 4, 0))
        with self.assertRaisesRegex(ValueError, "orientation_bins"):
            keylift.lift_and_refine_batch(np.repeat(uv[None], 1, 0), np.ones((1, 3)), self.template,
                                          self.camera, orientation_bins=np.zeros((1, 72)))
        with self.assertRaisesRegex(ValueError, "focal length"):
            keylift.Camera(-1e9, 700, 600, 180, 1242, 375)
        with self.assertRaisesRegex(ValueError, "image size"):
            keylift.Camera(700, 700, 600, 180, 100000, 375)
        with self.assertRaisesRegex(ValueError, "not in front"):
            self.camera.project(np.array([[0.0, 0.0, -5.0]]))
        with self.assertRaisesRegex(ValueError, "not finite"):
            self.camera.project(np.array([[0.0, np.nan, 5.0]]))
        bad_template = sedan_template().keypoints
        bad_template[3, 0] = 0.9
        with self.assertRaisesRegex(ValueError, "wheel_rr"):
            keylift.CadTemplate("bad", bad_template, (1.5, 1.6, 3.9))
        with self.assertRaisesRegex(ValueError, r"vertical_pairs\[1\]: 14"):
            keylift.CadTemplate("bad", sedan_template().keypoints, (1.5, 1.6, 3.9),
                                vertical_pairs=[[4, 6], [5, 14], [8, 10], [9, 11]])

    def test_bad_options_name_the_field(self):
        obs = self.obs()
        options = keylift.RefineOptions()
        options.solver.num_yaw_starts = 0
        with self.assertRaisesRegex(ValueError, "num_yaw_starts"):
            keylift.lift_and_refine(obs, self.template, self.camera, options)
        options = keylift.RefineOptions()
        options.noise.box_sigma_px = float("nan")
        with self.assertRaisesRegex(ValueError, "box_sigma_px"):
            options.check()
        lift_options = keylift.LiftOptions()
        lift_options.min_depth_m = -1
        with self.assertRaisesRegex(ValueError, "min_depth_m"):
            keylift.lift(obs, self.template, self.camera, lift_options)
        options = keylift.RefineOptions()
        options.priors.custom = [None]
        with self.assertRaisesRegex(ValueError, "custom"):
            keylift.lift_and_refine(obs, self.template, self.camera, options)

    def test_wrong_dtype(self):
        uv, sigma_px, _ = self.arrays()
        with self.assertRaisesRegex(TypeError, r"keypoints: dtype <U\d+ is not a real number type"):
            self.obs(keypoints=uv.astype(str))
        with self.assertRaisesRegex(TypeError, "keypoints: dtype complex128"):
            self.obs(keypoints=uv.astype(complex))
        with self.assertRaisesRegex(TypeError, "sigma_px: dtype object"):
            self.obs(sigma_px=np.array([object()] * 14))
        with self.assertRaisesRegex(TypeError, "keypoints: expected an array of shape \\(14, 2\\), got None"):
            self.obs(keypoints=None)
        with self.assertRaisesRegex(TypeError, "cameras: expected a Camera or a list of them"):
            keylift.lift_and_refine_batch(uv[None], np.ones((1, 3)), self.template, "camera")
        with self.assertRaisesRegex(TypeError, "cad_templates: item of type Camera is not a CadTemplate"):
            keylift.lift_and_refine_batch(uv[None], np.ones((1, 3)), [self.camera], self.camera)
        with self.assertRaises(TypeError):
            keylift.lift(self.obs(), self.camera, self.template)  # arguments swapped
        # Integer, float32 and bool arrays are converted (forcecast), with the same result.
        exact = keylift.lift_and_refine(self.obs(), self.template, self.camera)
        f32 = keylift.lift_and_refine(self.obs(keypoints=uv.astype(np.float32).astype(np.float64)),
                                      self.template, self.camera)
        cast = keylift.lift_and_refine(self.obs(keypoints=uv.astype(np.float32)), self.template, self.camera)
        np.testing.assert_array_equal(cast.box.location_in_cam, f32.box.location_in_cam)
        self.assertTrue(exact.ok)
        as_bool = self.obs(sigma_px=sigma_px.astype(bool))
        np.testing.assert_array_equal(as_bool.sigma_px, sigma_px)

    def test_non_contiguous_arrays_give_the_contiguous_result(self):
        uv, sigma_px, box2d = self.arrays()
        expected = keylift.lift_and_refine(self.obs(), self.template, self.camera)
        strided = np.zeros((14, 4))
        strided[:, ::2] = uv
        fortran = np.asfortranarray(uv)
        reversed_view = uv[::-1][::-1]
        for keypoints in (strided[:, ::2], fortran, reversed_view):
            got = keylift.lift_and_refine(self.obs(keypoints=keypoints), self.template, self.camera)
            np.testing.assert_array_equal(got.box.location_in_cam, expected.box.location_in_cam)
        n = 6
        big = np.zeros((n, 14, 2, 2))
        big[..., 0] = uv
        batch = keylift.lift_and_refine_batch(big[..., 0], np.tile(self.truth.dims.as_hwl(), (n, 1)).T.copy().T,
                                              self.template, self.camera, sigma_px=np.tile(sigma_px, (n, 1)),
                                              orientation=np.tile([0.3, 0.2], (n, 1)),
                                              box2d=np.tile(box2d, (n, 1))[:, ::1])
        for i in range(n):
            np.testing.assert_array_equal(batch.location_in_cam[i], expected.box.location_in_cam)

    def test_missing_files(self):
        if not keylift.HAVE_KITTI:
            self.skipTest("built without keylift::kitti (KEYLIFT_SOLVER_ONLY): no file readers")
        missing = os.path.join(tempfile.gettempdir(), "keylift_no_such_dir", "000001.txt")
        with self.assertRaisesRegex(RuntimeError, "keylift_no_such_dir"):
            keylift.Camera.from_kitti_calib(missing)
        with self.assertRaisesRegex(RuntimeError, "keylift_no_such_dir"):
            keylift.load_templates(missing)
        with self.assertRaisesRegex(RuntimeError, "keylift_no_such_dir"):
            keylift.evaluate(os.path.dirname(missing), os.path.dirname(missing))
        with tempfile.NamedTemporaryFile("w", suffix=".txt", delete=False) as f:
            f.write("P2: 1 2 3\n")
        try:
            with self.assertRaisesRegex(RuntimeError, os.path.basename(f.name) + ":1"):
                keylift.Camera.from_kitti_calib(f.name)
        finally:
            os.unlink(f.name)

    def test_bad_indices(self):
        with self.assertRaises(IndexError):
            self.template.keypoint_in_object(14, (1.5, 1.6, 3.9))
        with self.assertRaises(IndexError):
            self.obs().is_visible(-1)
        batch = keylift.lift_and_refine_batch(self.arrays()[0][None], np.ones((1, 3)), self.template, self.camera)
        with self.assertRaises(IndexError):
            batch[1]
        self.assertEqual(batch[-1].status, batch[0].status)


if __name__ == "__main__":
    unittest.main()
