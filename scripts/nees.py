#!/usr/bin/env python3
"""Mean NEES of refined [x, y, z, yaw] against ground truth (python3, stdlib only).

    python3 scripts/nees.py --gt ROOT/training/label_2 --json OUT/json [--max-depth 60] [--lifted]

Reads `keylift detect --refine` JSON (objects with "refined" and
"covariance_xyz_yaw"; with --lifted, a run without --refine: "lifted" and
"lift_covariance_xyz_yaw", the lift fit's, or where --frame-ground corrected
it "ground_corrected" and "ground_covariance_xyz_yaw") and KITTI label_2 files; matches each frame's detections
to the ground-truth Cars greedily by score with 2D IoU >= 0.5 (as keylift
eval's pose errors), and prints the NEES e^T C^-1 e of e = refined - truth
(yaw wrapped to (-pi, pi]): mean, median, the share beyond the 95 % chi-square
bound of 4 degrees of freedom (9.488), and the same for the cars whose yaw
error is under 90 degrees (no front/back flip). 4 is perfect.
"""
import argparse, json, math, os, statistics, sys

from detection_matching import match_by_score

CHI2_4_95 = 9.487729


def read_labels(path):
    cars = []
    with open(path) as f:
        for line in f:
            v = line.split()
            if v and v[0] == "Car":
                n = list(map(float, v[1:15]))
                cars.append({"box2d": n[3:7], "loc": n[10:13], "yaw": n[13]})
    return cars


def solve(c, e):
    """c^-1 e by Gaussian elimination with partial pivoting (4x4); None if singular."""
    m = [row[:] + [e[i]] for i, row in enumerate(c)]
    for col in range(4):
        p = max(range(col, 4), key=lambda r: abs(m[r][col]))
        if abs(m[p][col]) < 1e-300:
            return None
        m[col], m[p] = m[p], m[col]
        for r in range(4):
            if r != col:
                f = m[r][col] / m[col][col]
                m[r] = [a - f * b for a, b in zip(m[r], m[col])]
    return [m[i][4] / m[i][i] for i in range(4)]


def summary(values):
    if not values:
        return "none"
    beyond = sum(v > CHI2_4_95 for v in values) / len(values)
    return (f"n {len(values)}, mean {statistics.mean(values):.2f}, median {statistics.median(values):.2f}, "
            f"{100 * beyond:.1f} % beyond the 95 % bound")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--gt", required=True, help="label_2 folder, or a KITTI root (its training/label_2)")
    ap.add_argument("--json", required=True, help="keylift detect's OUT/json folder")
    ap.add_argument("--max-depth", type=float, default=1e9, help="only ground truth nearer than this (m)")
    ap.add_argument("--lifted", action="store_true", help="the fitted lifts and their covariance (no --refine)")
    args = ap.parse_args()
    if os.path.isdir(os.path.join(args.gt, "training", "label_2")):
        args.gt = os.path.join(args.gt, "training", "label_2")
    if not os.path.isdir(args.gt):
        sys.exit(f"nees.py: --gt {args.gt}: not a folder")
    if not os.path.isdir(args.json):
        sys.exit(f"nees.py: --json {args.json}: not a folder")
    all_nees, no_flip = [], []
    singular = 0
    for name in sorted(os.listdir(args.json)):
        if not name.endswith(".json"):
            continue
        frame_id = name[:-5]
        with open(os.path.join(args.json, name)) as f:
            objects = json.load(f)["objects"]
        label = os.path.join(args.gt, frame_id + ".txt")
        if not os.path.isfile(label):
            sys.exit(f"nees.py: {os.path.join(args.json, name)} has no label file {label}")
        truth = read_labels(label)
        for o, car in match_by_score(objects, truth, lambda car: car["box2d"]):
            box, cov = ("refined", "covariance_xyz_yaw")
            if args.lifted:
                box, cov = ("ground_corrected", "ground_covariance_xyz_yaw") if "ground_corrected" in o else \
                    ("lifted", "lift_covariance_xyz_yaw")
            if box not in o or cov not in o or car["loc"][2] > args.max_depth:
                continue
            r = o[box]
            dyaw = math.atan2(math.sin(r["yaw"] - car["yaw"]), math.cos(r["yaw"] - car["yaw"]))
            e = [r["location_in_cam"][i] - car["loc"][i] for i in range(3)] + [dyaw]
            c = [o[cov][4 * i:4 * i + 4] for i in range(4)]
            x = solve(c, e)
            if x is None:
                singular += 1
                continue
            nees = sum(a * b for a, b in zip(e, x))
            all_nees.append(nees)
            if abs(dyaw) < math.pi / 2:
                no_flip.append(nees)
    print(f"NEES of {'lifted' if args.lifted else 'refined'} [x, y, z, yaw] (4 is perfect)")
    print("  all matched cars:", summary(all_nees))
    print("  yaw error < 90 deg:", summary(no_flip))
    if singular:
        print(f"  {singular} singular covariances skipped")
    return 0 if all_nees else 1


if __name__ == "__main__":
    sys.exit(main())
