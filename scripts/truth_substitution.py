#!/usr/bin/env python3
"""Where a detector's 3D error is: replace one thing of each matched detection by the truth.

    python3 scripts/truth_substitution.py --gt ROOT/training/label_2 --results OUT/data \
        --out DIR --replace depth|scale|yaw|dims|location[,...]
    keylift eval --gt ROOT --results DIR --iou both

Reads KITTI result files (`keylift detect` OUT/data) and label_2 files, matches
each frame's Car detections to its Cars greedily by score with 2D IoU >= 0.5,
and writes the result files again with, for the matched ones:
  depth     the location moved along its ray to the true depth (z), the ray
            through camera 0 (P2's 6 cm baseline: ~0.4 px at 20 m);
  scale     location and dims multiplied by (true volume / predicted)^(1/3),
            which leaves the projection the same to within that baseline
            (a perfect scale);
  yaw       the true rotation_y and alpha;
  dims      the true (h, w, l), location kept;
  location  the true location.
Unmatched detections are written unchanged. python3, stdlib only.
"""
import argparse, math, os, sys

from detection_matching import match_by_score

REPLACEABLE = {"depth", "scale", "yaw", "dims", "location"}


def read(path):
    with open(path) as f:
        return [line.split() for line in f if line.strip()]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--gt", required=True, help="label_2 folder")
    parser.add_argument("--results", required=True, help="result files (16 columns)")
    parser.add_argument("--out", required=True, help="folder for the substituted result files")
    parser.add_argument("--replace", required=True, help="comma list of " + ", ".join(sorted(REPLACEABLE)))
    args = parser.parse_args()
    replace = set(args.replace.split(","))
    if not replace or replace - REPLACEABLE:
        sys.exit(f"--replace: {sorted(replace - REPLACEABLE)} not in {sorted(REPLACEABLE)}")
    os.makedirs(args.out, exist_ok=True)
    for name in sorted(os.listdir(args.results)):
        if not name.endswith(".txt"):
            continue
        gt_path = os.path.join(args.gt, name)
        if not os.path.exists(gt_path):
            sys.exit(f"{gt_path}: no label file for {os.path.join(args.results, name)}")
        truths = [list(map(float, f[1:15])) for f in read(gt_path) if f[0] == "Car"]
        rows = read(os.path.join(args.results, name))
        for i, f in enumerate(rows):
            if len(f) != 16:
                sys.exit(f"{os.path.join(args.results, name)}:{i + 1}: {len(f)} columns, expected 16")
        out = [list(f) for f in rows]
        objects = []
        for i, f in enumerate(rows):
            v = list(map(float, f[1:16]))
            if f[0] == "Car" and min(v[7:10]) > 0:  # not another class, not a 2D-only row
                objects.append({"score": v[14], "box2d": v[3:7], "row": i, "values": v})
        for o, t in match_by_score(objects, truths, lambda t: t[3:7]):
            i, f, v = o["row"], rows[o["row"]], o["values"]
            if "scale" in replace:
                s = (t[7] * t[8] * t[9] / (v[7] * v[8] * v[9])) ** (1.0 / 3.0)
                v[7:13] = [x * s for x in v[7:13]]
            if "dims" in replace:
                v[7:10] = t[7:10]
            if "yaw" in replace:
                v[2], v[13] = t[2], t[13]
            if "depth" in replace and v[12] > 0:
                r = t[12] / v[12]
                v[10:13] = [x * r for x in v[10:13]]
            if "location" in replace:
                v[10:13] = t[10:13]
            out[i] = [f[0], f[1], f[2]] + ["%.6g" % x for x in v[2:15]]
        with open(os.path.join(args.out, name), "w") as w:
            w.writelines(" ".join(f) + "\n" for f in out)


if __name__ == "__main__":
    main()
