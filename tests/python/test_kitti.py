"""KITTI calib files, the shipped template library and keylift.evaluate, the
last against `keylift eval --json` on the same folders (KEYLIFT_BIN and
KEYLIFT_DATA; skipped without them)."""
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

import keylift
from keylift_test_util import kitti_data, read_kitti_p2

CAR = "Car 0.00 0 {alpha:.2f} {x1:.2f} {y1:.2f} {x2:.2f} {y2:.2f} 1.50 1.60 3.90 {x:.2f} 1.65 {z:.2f} {yaw:.2f}"


def write_frames(folder, frames, score=None):
    os.makedirs(folder, exist_ok=True)
    for frame_id, cars in frames.items():
        with open(os.path.join(folder, frame_id + ".txt"), "w") as f:
            for car in cars:
                line = CAR.format(**car)
                f.write(line + (" %.2f" % score if score is not None else "") + "\n")


class CalibAndTemplatesTest(unittest.TestCase):
    def test_calib_file(self):
        kitti = kitti_data()
        if kitti is None:
            self.skipTest("KEYLIFT_DATA is not set (e.g. KEYLIFT_DATA=/work/shared/data)")
        path = os.path.join(kitti, "training", "calib", "000001.txt")
        camera = keylift.Camera.from_kitti_calib(path, 1242, 375)
        np.testing.assert_array_equal(camera.projection, read_kitti_p2(path))
        self.assertEqual((camera.image_width, camera.image_height), (1242, 375))
        self.assertFalse(keylift.Camera.from_kitti_calib(path).has_image_size)
        calib = keylift.read_kitti_calib(path)
        self.assertEqual(calib["R0_rect"].shape, (3, 3))
        self.assertEqual(calib["Tr_velo_to_cam"].shape, (3, 4))
        np.testing.assert_array_equal(calib["P2"], camera.projection)

    def test_shipped_templates(self):
        library = keylift.load_templates()
        self.assertEqual(library.path, keylift.default_templates_path())
        self.assertGreaterEqual(len(library), 5)
        templates = library.templates
        self.assertEqual(len(templates), len(library))
        for t in templates:
            self.assertEqual(t.keypoints.shape, (14, 3))
            self.assertTrue(np.all(t.keypoints[:, 1] <= 0))
            t.check()
        self.assertIn(library.assign((1.5, 1.6, 3.9)), range(len(library)))
        self.assertEqual(library[-1].name, templates[-1].name)
        self.assertIn(templates[0].name, repr(library))
        # A template's own class centre (or mean dims) is assigned to itself or a neighbour:
        # at least the assignment is deterministic.
        self.assertEqual(library.assign(templates[0].mean_dims), library.assign(templates[0].mean_dims))


class ExampleTest(unittest.TestCase):
    def test_refine_kitti_labels_example(self):
        kitti, source = kitti_data(), os.environ.get("KEYLIFT_SOURCE_DIR")
        if kitti is None or not source:
            self.skipTest("KEYLIFT_DATA is not set (e.g. KEYLIFT_DATA=/work/shared/data)")
        run = subprocess.run([sys.executable, os.path.join(source, "examples", "python", "refine_kitti_labels.py"),
                              os.path.join(kitti, "training", "label_2", "000010.txt"),
                              os.path.join(kitti, "training", "calib", "000010.txt")],
                             capture_output=True, text=True, check=True)
        self.assertRegex(run.stdout, r"mean \|depth error\|: lift \d+\.\d+ m, refined \d+\.\d+ m over 8 cars")


class EvaluateTest(unittest.TestCase):
    def test_perfect_detections_score_100(self):
        # 45 frames of one car each, distinct scores: the devkit's 41 recall
        # thresholds are all reached (with a handful of cars they are not).
        frames = {"%06d" % i: [dict(alpha=-0.2 + 0.01 * i, x1=100 + 20 * i, y1=150, x2=200 + 20 * i, y2=230,
                                     x=-8.0 + 0.4 * i, z=10.0 + 0.5 * i, yaw=-0.1 + 0.02 * i)] for i in range(45)}
        with tempfile.TemporaryDirectory() as tmp:
            write_frames(os.path.join(tmp, "label_2"), frames)
            results = os.path.join(tmp, "results")
            os.makedirs(results)
            for i, (frame_id, cars) in enumerate(frames.items()):
                with open(os.path.join(results, frame_id + ".txt"), "w") as f:
                    f.write(CAR.format(**cars[0]) + " %.3f\n" % (0.5 + 0.01 * i))
            metrics = keylift.evaluate(os.path.join(tmp, "label_2"), results)
            strict = keylift.evaluate(tmp, results, iou="0.7", num_threads=2)
        self.assertEqual(metrics["frames_evaluated"], 45)
        self.assertEqual(set(k for k in metrics if k.startswith("iou_")), {"iou_0.5", "iou_0.7"})
        car = metrics["iou_0.7"]["Car"]
        for metric in ("2D", "BEV", "3D"):
            self.assertAlmostEqual(car[metric]["easy"]["ap_r40"], 100.0, places=9)
            self.assertAlmostEqual(car[metric]["easy"]["ap_r11"], 100.0, places=9)
            self.assertEqual(car[metric]["min_overlap"], 0.7)
        self.assertAlmostEqual(car["2D"]["easy"]["aos_r40"], 100.0, places=9)
        self.assertEqual(car["3D"]["easy"]["num_ground_truth"], 45)
        self.assertEqual(len(car["3D"]["easy"]["precision"]), 41)
        self.assertEqual(metrics["pose_errors"]["num_matched"], 45)
        self.assertEqual(metrics["pose_errors"]["mean_abs_h_m"], 0.0)
        self.assertNotIn("iou_0.5", strict)
        self.assertEqual(strict["iou_0.7"]["Car"]["3D"], car["3D"])
        self.assertNotIn("Pedestrian", car.keys() | metrics["iou_0.7"].keys())

    def test_bad_arguments_and_files(self):
        with tempfile.TemporaryDirectory() as tmp:
            with self.assertRaisesRegex(ValueError, "iou = '0.6'"):
                keylift.evaluate(tmp, tmp, iou="0.6")
            os.makedirs(os.path.join(tmp, "label_2"))
            os.makedirs(os.path.join(tmp, "results"))
            with self.assertRaisesRegex(RuntimeError, "results"):
                keylift.evaluate(os.path.join(tmp, "label_2"), os.path.join(tmp, "results"))
            with open(os.path.join(tmp, "results", "000000.txt"), "w") as f:
                f.write("Car 0 0 0 1 2 3 4 1.5 1.6 3.9 1 1.65 10 0\n")  # 15 columns
            with self.assertRaisesRegex(RuntimeError, r"000000.txt: .*no ground truth .*label_2/000000.txt"):
                keylift.evaluate(os.path.join(tmp, "label_2"), os.path.join(tmp, "results"))
            with open(os.path.join(tmp, "label_2", "000000.txt"), "w") as f:
                f.write("Car 0 0 0 1 2 3 4 1.5 1.6 3.9 1 1.65 10 0\n")
            with self.assertRaisesRegex(RuntimeError, r"results/000000.txt:1: .*16"):
                keylift.evaluate(os.path.join(tmp, "label_2"), os.path.join(tmp, "results"))

    def test_same_metrics_as_keylift_eval_json(self):
        kitti, binary = kitti_data(), os.environ.get("KEYLIFT_BIN")
        if kitti is None or not binary or not os.path.exists(binary):
            self.skipTest("needs KEYLIFT_DATA and the keylift executable (KEYLIFT_BIN, set by ctest)")
        results = os.path.join(os.path.dirname(kitti), "predictions", "pointgnn_val")
        split = os.path.join(kitti, "ImageSets", "val.txt")
        gt = os.path.join(kitti, "training", "label_2")
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "eval.json")
            subprocess.run([binary, "eval", "--gt", gt, "--results", results, "--split", split, "--json", out,
                            "--threads", "2"], check=True, stdout=subprocess.DEVNULL)
            with open(out) as f:
                expected = json.load(f)
        got = keylift.evaluate(gt, results, iou="both", split_file=split, num_threads=2)
        for d in (expected, got):
            del d["seconds"]
        # JSON has no tuples and writes doubles exactly (round trip); compare as JSON values.
        self.assertEqual(json.loads(json.dumps(got)), expected)
        self.assertGreater(got["frames_evaluated"], 3000)
        self.assertGreater(got["iou_0.7"]["Car"]["3D"]["moderate"]["ap_r40"], 50)


if __name__ == "__main__":
    unittest.main()
