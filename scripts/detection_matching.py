"""Matching of `keylift detect` objects to ground truth by 2D IoU (python3, stdlib only).

Shared by scripts/nees.py and scripts/pair_heights.py (each
imports it from its own folder): objects in descending score, each matched to the still
unmatched ground-truth box of highest IoU >= min_iou, as keylift eval's pose errors do.
"""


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
