"""keylift.Detector: the same detections as `keylift detect` on the nine real
KITTI frames (byte-identical KITTI result lines, equal JSON objects), bad
inputs as exceptions, and loading next to Debian's torch in one process."""
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import threading
import unittest

import numpy as np

import keylift
from keylift_test_util import kitti_data

try:
    from PIL import Image
except ImportError:  # pragma: no cover
    Image = None

FRAMES = ["000000", "000001", "000002", "000003", "000004", "000007", "000009", "000010", "000036"]


def model_path():
    source = os.environ.get("KEYLIFT_SOURCE_DIR", "")
    return os.path.join(source, "models", "keylift_small.pt")


def read_rgb(path):
    return np.asarray(Image.open(path).convert("RGB"))


class DetectorTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.detector = keylift.Detector(model_path(), threads=2)

    def test_bad_inputs(self):
        with self.assertRaisesRegex(RuntimeError, "no_such_model.pt"):
            keylift.Detector("/tmp/keylift_no_such_model.pt")
        camera = keylift.Camera.kitti_default()
        image = np.zeros((64, 96, 3), np.uint8)
        with self.assertRaisesRegex(TypeError, "image: expected a uint8 array .* got dtype float64"):
            self.detector.detect(image.astype(float), camera)
        with self.assertRaisesRegex(ValueError, r"image: shape \(64, 96\) is not \(H, W, 3\)"):
            self.detector.detect(image[..., 0], camera)
        with self.assertRaisesRegex(ValueError, r"image: shape \(64, 96, 4\)"):
            self.detector.detect(np.zeros((64, 96, 4), np.uint8), camera)
        with self.assertRaises(TypeError):
            self.detector.detect(image, "camera")
        # A blank image: no detection, no crash; a BGR view (negative strides) is accepted.
        self.assertIsInstance(self.detector.detect(image[..., ::-1], camera, refine=False), list)
        self.assertIn("keylift_small.pt", repr(self.detector))
        self.assertGreaterEqual(len(self.detector.templates), 5)

    def test_same_as_keylift_detect_on_the_real_frames(self):
        kitti, binary = kitti_data(), os.environ.get("KEYLIFT_BIN")
        if kitti is None or not binary or not os.path.exists(binary) or Image is None:
            self.skipTest("needs KEYLIFT_DATA, the keylift executable (KEYLIFT_BIN) and PIL")
        with tempfile.TemporaryDirectory() as tmp:
            split = os.path.join(tmp, "frames.txt")
            with open(split, "w") as f:
                f.write("\n".join(FRAMES) + "\n")
            out = os.path.join(tmp, "det")
            subprocess.run([binary, "detect", "--model", model_path(), "--kitti-root", kitti, "--split", split,
                            "--refine", "--out", out, "--threads", "2"], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            cars = 0
            for frame in FRAMES:
                image = read_rgb(os.path.join(kitti, "training", "image_2", frame + ".png"))
                camera = keylift.Camera.from_kitti_calib(os.path.join(kitti, "training", "calib", frame + ".txt"))
                detections = self.detector.detect(image, camera, refine=True)
                with open(os.path.join(out, "data", frame + ".txt"), "rb") as f:
                    expected_lines = f.read()
                lines = "".join(d["kitti"] + "\n" for d in detections).encode()
                self.assertEqual(lines, expected_lines, frame)
                with open(os.path.join(out, "json", frame + ".json")) as f:
                    expected = json.load(f)["objects"]
                got = [{k: v for k, v in d.items() if k != "kitti"} for d in detections]
                self.assertEqual(json.loads(json.dumps(got)), expected, frame)
                cars += len(detections)
            self.assertGreater(cars, 10)

    def test_threads_share_a_detector(self):
        kitti = kitti_data()
        if kitti is None or Image is None:
            self.skipTest("needs KEYLIFT_DATA and PIL")
        image = read_rgb(os.path.join(kitti, "training", "image_2", "000002.png"))
        camera = keylift.Camera.from_kitti_calib(os.path.join(kitti, "training", "calib", "000002.txt"))
        expected = [d["kitti"] for d in self.detector.detect(image, camera)]
        results = [None] * 3

        def work(i):
            results[i] = [d["kitti"] for d in self.detector.detect(image, camera)]

        threads = [threading.Thread(target=work, args=(i,)) for i in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        self.assertEqual(results, [expected] * 3)

    def test_next_to_debians_torch(self):
        kitti = kitti_data()
        if kitti is None or Image is None:
            self.skipTest("needs KEYLIFT_DATA and PIL")
        frame = os.path.join(kitti, "training", "image_2", "000001.png")
        calib = os.path.join(kitti, "training", "calib", "000001.txt")
        expected = [d["kitti"] for d in self.detector.detect(read_rgb(frame), keylift.Camera.from_kitti_calib(calib))]
        script = ("import {first}, {second}, json, numpy as np\n"
                  "from PIL import Image\n"
                  "import torch\n"
                  "assert torch.__version__.startswith('1.13'), torch.__version__\n"
                  "d = keylift.Detector({model!r}, threads=2)\n"
                  "image = np.asarray(Image.open({frame!r}).convert('RGB'))\n"
                  "out = d.detect(image, keylift.Camera.from_kitti_calib({calib!r}))\n"
                  "t = torch.ones(3) * 2\n"
                  "print(json.dumps([o['kitti'] for o in out]))\n")
        for first, second in (("torch", "keylift"), ("keylift", "torch")):
            if importlib.util.find_spec("torch") is None:
                self.skipTest("Debian's python3-torch is not installed")
            run = subprocess.run([sys.executable, "-c", script.format(first=first, second=second, model=model_path(),
                                                                      frame=frame, calib=calib)],
                                 capture_output=True, text=True, env=os.environ)
            self.assertEqual(run.returncode, 0, "import %s, then %s: %s" % (first, second, run.stderr[-2000:]))
            self.assertEqual(json.loads(run.stdout.strip().splitlines()[-1]), expected, first + " first")


if __name__ == "__main__":
    unittest.main()
