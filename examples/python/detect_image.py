#!/usr/bin/env python3
"""Runs keylift's detector on one image and draws the cars.

The image is read as RGB (PIL, or OpenCV's cv2 reversed to RGB): the order
keylift.Detector.detect takes. The camera comes from a KITTI calib file (P2)
or --intrinsics fx fy cx cy. Prints one line per car; with --out, draws the
2D boxes and the projected 3D boxes (OpenCV's Python bindings when present,
else PIL) and writes the picture.

  PYTHONPATH=build/python /usr/bin/python3 examples/python/detect_image.py \\
      $KEYLIFT_DATA/kitti/training/image_2/000001.png --calib $KEYLIFT_DATA/kitti/training/calib/000001.txt \\
      --out /tmp/000001_cars.png
"""
import argparse
import sys

import numpy as np

import keylift

try:
    import cv2
except ImportError:
    cv2 = None

# Corner pairs of a Box3d's 12 edges (solver/box3d.h corner order).
EDGES = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)]


def read_rgb(path):
    if cv2 is not None:
        bgr = cv2.imread(path, cv2.IMREAD_COLOR)
        if bgr is None:
            raise SystemExit(path + ": cannot read the image")
        return np.ascontiguousarray(bgr[..., ::-1])
    from PIL import Image
    return np.asarray(Image.open(path).convert("RGB"))


def box_edges(detection, camera):
    box = detection.get("refined") or detection.get("lifted")
    if box is None:
        return []
    corners = keylift.Box3d(box["location_in_cam"], box["dims_hwl"], box["yaw"]).corners_in_camera()
    if np.any(corners[:, 2] + camera.translation[2] <= 0.1):
        return []
    uv = camera.project(corners)
    return [(tuple(uv[a]), tuple(uv[b])) for a, b in EDGES]


def draw(image, detections, camera, path):
    if cv2 is not None:
        canvas = np.ascontiguousarray(image[..., ::-1])  # BGR for cv2
        for d in detections:
            x1, y1, x2, y2 = (int(round(v)) for v in d["box2d"])
            cv2.rectangle(canvas, (x1, y1), (x2, y2), (255, 200, 0), 1)
            for a, b in box_edges(d, camera):
                cv2.line(canvas, tuple(int(round(v)) for v in a), tuple(int(round(v)) for v in b), (0, 0, 255), 2)
        cv2.imwrite(path, canvas)
        return
    from PIL import Image, ImageDraw
    picture = Image.fromarray(image)
    pen = ImageDraw.Draw(picture)
    for d in detections:
        pen.rectangle(list(d["box2d"]), outline=(0, 200, 255))
        for a, b in box_edges(d, camera):
            pen.line([a, b], fill=(255, 0, 0), width=2)
    picture.save(path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("image")
    parser.add_argument("--calib", help="KITTI calib file (P2)")
    parser.add_argument("--intrinsics", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"))
    parser.add_argument("--model", help="model file (default: the shipped models/keylift_small.pt)")
    parser.add_argument("--no-refine", action="store_true", help="the closed-form lift only")
    parser.add_argument("--out", help="write a drawing of the detections here (PNG)")
    parser.add_argument("--min-score", type=float, default=0.0, help="draw detections with this score or more")
    args = parser.parse_args()
    if not keylift.HAVE_DETECTOR:
        raise SystemExit("this keylift module was built without the network (KEYLIFT_WITH_NETWORK=OFF)")
    if bool(args.calib) == bool(args.intrinsics):
        raise SystemExit("give --calib FILE or --intrinsics FX FY CX CY")
    camera = keylift.Camera.from_kitti_calib(args.calib) if args.calib else keylift.Camera(*args.intrinsics)

    image = read_rgb(args.image)
    detector = keylift.Detector(args.model)
    detections = detector.detect(image, camera, refine=not args.no_refine)
    for d in detections:
        box = d.get("refined") or d.get("lifted")
        where = "x %.2f y %.2f z %.2f m, yaw %.2f" % (*box["location_in_cam"], box["yaw"]) if box else "no 3D box"
        print("score %.3f  %-10s %s  %s" % (d["score"], d["template"], where, d.get("quality_flags", "")))
    if args.out:
        draw(image, [d for d in detections if d["score"] >= args.min_score], camera, args.out)
        print("wrote", args.out, "(drawn with", "OpenCV)" if cv2 is not None else "PIL)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
