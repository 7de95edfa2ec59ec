"""Matching of `keylift detect` objects to ground truth by 2D IoU (python3, stdlib only).

Shared by scripts/nees.py, pair_heights.py, keypoint_errors.py and truth_substitution.py (each
imports it from its own folder): objects in descending score, each matched to the still
unmatched ground-truth box of highest IoU >= min_iou, as keylift eval's pose errors do; and
the reader of a frame's labelled Cars with their keypoints.
"""
import os


def iou(a, b):
    """IoU of two (x1, y1, x2, y2) boxes; 0 when they do not overlap."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    i = w * h
    return i / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - i)


def match_by_score(objects, truths, box_of, min_iou=0.5):
    """(object, truth) pairs, greedily by object score; box_of(truth) gives its 2D box."""
    used, pairs = set(), []
    for o in sorted(objects, key=lambda o: -o["score"]):
        best, best_iou = -1, min_iou
        for t, truth in enumerate(truths):
            if t not in used:
                overlap = iou(o["box2d"], box_of(truth))
                if overlap >= best_iou:
                    best, best_iou = t, overlap
        if best >= 0:
            used.add(best)
            pairs.append((o, truths[best]))
    return pairs


def cars_with_keypoints(root, frame):
    """The Cars of label_2 with their keypoints_2 line: dicts with "box2d" (x1, y1, x2, y2),
    "z" (m) and "keypoints" (14 (u, v, visible) triples); exits naming the frame when the two
    files' line counts differ."""
    labels = open(os.path.join(root, "training/label_2", frame + ".txt")).read().splitlines()
    keypoints = open(os.path.join(root, "training/keypoints_2", frame + ".txt")).read().splitlines()
    if len(labels) != len(keypoints):
        raise SystemExit(f"{frame}: label_2 has {len(labels)} lines, keypoints_2 {len(keypoints)}")
    cars = []
    for label, kp in zip(labels, keypoints):
        t, k = label.split(), kp.split()[2:]
        if t and t[0] == "Car":
            cars.append({"box2d": [float(x) for x in t[4:8]], "z": float(t[13]),
                         "keypoints": [(float(k[3 * i]), float(k[3 * i + 1]), int(k[3 * i + 2])) for i in range(14)]})
    return cars
