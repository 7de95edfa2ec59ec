#!/usr/bin/env python3
"""Keypoint and depth errors of `keylift detect` objects (python3, stdlib only).

    python3 scripts/keypoint_errors.py --root KITTI_ROOT --json OUT/json [--min-class-score 0.5]

Reads `keylift detect` JSON and the ground truth's label_2 and keypoints_2 (a
`keylift synth` folder has both). It matches each frame's detections with class
score >= --min-class-score to the ground-truth Cars greedily by score, with 2D
IoU >= 0.5, as keylift eval's pose errors do. It prints, over the keypoints
visible in the ground truth, the median and mean pixel error and the mean
signed error in u and v; and over the matched cars with a 3D box, the median
signed and absolute relative depth error (z) and the share within 10 %.
"""
import argparse, glob, json, math, os, statistics as st

from detection_matching import cars_with_keypoints, match_by_score


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", required=True, help="KITTI-layout folder with training/keypoints_2")
    parser.add_argument("--json", required=True, help="keylift detect's json/ folder")
    parser.add_argument("--min-class-score", type=float, default=0.5, help="ignore detections below this")
    args = parser.parse_args()
    errors, du, dv, depth = [], [], [], []
    for path in sorted(glob.glob(os.path.join(args.json, "*.json"))):
        d = json.load(open(path))
        objects = [o for o in d["objects"] if o["class_score"] >= args.min_class_score]
        for o, gt in match_by_score(objects, cars_with_keypoints(args.root, d["id"]), lambda g: g["box2d"]):
            for predicted, (u, v, visible) in zip(o["keypoints"], gt["keypoints"]):
                if visible:
                    du.append(predicted["uv"][0] - u)
                    dv.append(predicted["uv"][1] - v)
                    errors.append(math.hypot(du[-1], dv[-1]))
            box = o.get("refined") or o.get("lifted")
            if box and gt["z"] > 0:
                depth.append(box["location_in_cam"][2] / gt["z"] - 1.0)
    if not errors:
        raise SystemExit("no visible keypoint of a matched car")
    print(f"keypoints {len(errors)}: error median {st.median(errors):.2f} px, mean {st.mean(errors):.2f} px; "
          f"mean signed u {st.mean(du):+.2f} px, v {st.mean(dv):+.2f} px")
    if depth:
        print(f"cars {len(depth)}: depth error median {100 * st.median(depth):+.1f} %, median |.| "
              f"{100 * st.median(map(abs, depth)):.1f} %, within 10 % {100 * sum(abs(e) < 0.1 for e in depth) / len(depth):.1f} %")


if __name__ == "__main__":
    main()
