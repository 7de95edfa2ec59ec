#!/usr/bin/env python3
"""Predicted vs true pixel height of the vertical keypoint pairs (python3, stdlib only).

    python3 scripts/pair_heights.py --root KITTI_ROOT --json OUT/json

Reads `keylift detect` JSON and the ground truth's label_2 and keypoints_2 (a
`keylift synth` folder has both). It matches each frame's detections to the
ground-truth Cars greedily by score, with 2D IoU >= 0.5, as keylift eval's pose
errors do. For each vertical pair (windshield and rear-window top/bottom, left
and right) that is visible in the ground truth, predicted visible (>= 0.5) and
at least 4 px tall, it takes the ratio of the predicted pixel height to the
true one. It prints the median and mean ratio, overall and by true height.
The lift's depth is inversely proportional to the pair height, so a median
of 0.87 means lifted cars land about 15 % too far.
"""
import argparse, glob, json, os, statistics as st

from detection_matching import cars_with_keypoints, match_by_score

PAIRS = [("windshield_top_l", "windshield_bottom_l"), ("windshield_top_r", "windshield_bottom_r"),
         ("rearwindow_top_l", "rearwindow_bottom_l"), ("rearwindow_top_r", "rearwindow_bottom_r")]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", required=True, help="KITTI-layout folder with training/keypoints_2")
    parser.add_argument("--json", required=True, help="keylift detect's json/ folder")
    args = parser.parse_args()
    rows = []  # (true height px, ratio)
    for path in sorted(glob.glob(os.path.join(args.json, "*.json"))):
        d = json.load(open(path))
        for o, gt in match_by_score(d["objects"], cars_with_keypoints(args.root, d["id"]), lambda g: g["box2d"]):
            names = [k["name"] for k in o["keypoints"]]
            for top, bottom in PAIRS:
                it, ib = names.index(top), names.index(bottom)
                t, b = gt["keypoints"][it], gt["keypoints"][ib]
                pt, pb = o["keypoints"][it], o["keypoints"][ib]
                true_height = abs(b[1] - t[1])
                if t[2] and b[2] and pt["visibility"] >= 0.5 and pb["visibility"] >= 0.5 and true_height >= 4:
                    rows.append((true_height, abs(pb["uv"][1] - pt["uv"][1]) / true_height))
    if not rows:
        raise SystemExit("no visible vertical pair matched")
    ratios = [r for _, r in rows]
    print(f"vertical pairs {len(rows)}: predicted / true pixel height median {st.median(ratios):.3f}, "
          f"mean {st.mean(ratios):.3f}")
    for lo, hi in [(4, 8), (8, 12), (12, 20), (20, 40), (40, 1e9)]:
        m = [r for h, r in rows if lo <= h < hi]
        if m:
            print(f"  true height {lo}-{hi if hi < 1e9 else 'up'} px: {len(m)} pairs, median {st.median(m):.3f}")


if __name__ == "__main__":
    main()
