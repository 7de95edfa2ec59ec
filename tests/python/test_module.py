"""The module imports from the build tree, says its version and what it was
built with, and documents array shapes."""
import os
import re
import unittest

import keylift


class ModuleTest(unittest.TestCase):
    def test_version_is_the_projects(self):
        source = os.environ.get("KEYLIFT_SOURCE_DIR")
        self.assertRegex(keylift.__version__, r"^\d+\.\d+\.\d+$")
        if source:
            with open(os.path.join(source, "CMakeLists.txt")) as f:
                version = re.search(r"project\(keylift VERSION (\S+)", f.read()).group(1)
            self.assertEqual(keylift.__version__, version)

    def test_imported_from_the_build_tree(self):
        path = os.environ.get("PYTHONPATH", "").split(os.pathsep)[0]
        self.assertEqual(os.path.dirname(keylift.__file__), path)

    def test_parts(self):
        self.assertIsInstance(keylift.HAVE_KITTI, bool)
        self.assertIsInstance(keylift.HAVE_DETECTOR, bool)
        self.assertEqual(hasattr(keylift, "evaluate"), keylift.HAVE_KITTI)
        self.assertEqual(hasattr(keylift, "Detector"), keylift.HAVE_DETECTOR)
        self.assertEqual(keylift.NUM_KEYPOINTS, 14)
        self.assertEqual(len(keylift.KEYPOINT_NAMES), 14)
        self.assertEqual(keylift.KEYPOINT_NAMES[0], "wheel_fl")
        self.assertEqual(keylift.VERTICAL_PAIRS[0], (4, 6))

    def test_docstrings_give_shapes(self):
        self.assertIn("(N, 14, 2)", keylift.lift_and_refine_batch.__doc__)
        self.assertIn("(14, 2)", keylift.ObjectObservation.__init__.__doc__)
        self.assertIn("(3, 4)", keylift.Camera.__init__.__doc__)


if __name__ == "__main__":
    unittest.main()
