#!/usr/bin/env python3
"""The real-image report of an accuracy table (python3, stdlib only).

    python3 scripts/real_report.py --gt KITTI_ROOT --results DIR/data [--ids 000000,000001,...]
        [--min-score 0.3] [--json OUT]

For the frames given (default: every frame with an image under KITTI_ROOT/training/image_2) it
matches the result lines to the labelled Cars by 2D IoU >= 0.5, greedily by score (as keylift
eval's pose errors do), and prints:
  - cars found: labelled Cars with a match at any score / labelled Cars;
  - the median ratio of predicted to true 2D box height, and of predicted to true depth z;
  - the median |depth error| in % of the true depth, and the share within 10 %;
  - false positives per frame: results scoring >= --min-score matching no labelled Car, Van or
    DontCare box at 2D IoU >= 0.5;
  - each near car (true z < 8 m, truncation < 0.5): found or not, and its depth error;
  - recall of the labelled Cars by true depth: 0-7, 7-15, 15-30 and 30+ m.
AP2D / AP3D / AOS come from `keylift eval` on the same folders.
"""
import argparse, glob, json, os, statistics as st, sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from detection_matching import iou  # noqa: E402


def read_lines(path, columns, what):
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            if len(parts) < columns:
                sys.exit(f"{path}:{n}: {what} line has {len(parts)} columns, needs {columns}")
            try:
                values = [float(v) for v in parts[1:columns]]
            except ValueError:
                sys.exit(f"{path}:{n}: not a number in {line.strip()!r}")
            rows.append({"type": parts[0], "truncated": values[0], "box2d": values[3:7],
                         "z": values[12], "score": values[14] if columns > 15 else 1.0})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gt", required=True, help="KITTI root (training/label_2, training/image_2)")
    ap.add_argument("--results", required=True, help="folder of <id>.txt result files")
    ap.add_argument("--ids", help="comma-separated frame ids (default: every frame with an image)")
    ap.add_argument("--min-score", type=float, default=0.3)
    ap.add_argument("--json", help="also write the figures here")
    a = ap.parse_args()
    if a.ids:
        ids = a.ids.split(",")
    else:
        ids = sorted(os.path.splitext(os.path.basename(p))[0]
                     for p in glob.glob(os.path.join(a.gt, "training", "image_2", "*.png")))
    if not ids:
        sys.exit(f"{a.gt}: no frames (training/image_2/*.png) and no --ids")
    cars = found = fps = 0
    heights, depths, errors, near = [], [], [], []
    bins = [(0, 7), (7, 15), (15, 30), (30, float("inf"))]
    by_depth = [[0, 0] for _ in bins]  # found, labelled
    for i in ids:
        truth = read_lines(os.path.join(a.gt, "training", "label_2", i + ".txt"), 15, "label")
        path = os.path.join(a.results, i + ".txt")
        results = read_lines(path, 16, "result") if os.path.exists(path) else []
        labelled = [t for t in truth if t["type"] == "Car"]
        cars += len(labelled)
        used = set()
        for r in sorted(results, key=lambda r: -r["score"]):
            best, best_iou = -1, 0.5
            for k, t in enumerate(labelled):
                overlap = iou(r["box2d"], t["box2d"])
                if k not in used and overlap >= best_iou:
                    best, best_iou = k, overlap
            if best >= 0:
                used.add(best)
                t = labelled[best]
                heights.append((r["box2d"][3] - r["box2d"][1]) / (t["box2d"][3] - t["box2d"][1]))
                if r["z"] > 0:  # 2D-only results (z = -1000) have no depth
                    depths.append(r["z"] / t["z"])
                    errors.append(abs(r["z"] - t["z"]) / t["z"])
                r["match"] = t
            elif r["score"] >= a.min_score and not any(
                    iou(r["box2d"], t["box2d"]) >= 0.5 for t in truth if t["type"] in ("Car", "Van", "DontCare")):
                fps += 1
        for k, t in enumerate(labelled):
            for b, (lo, hi) in enumerate(bins):
                if lo <= t["z"] < hi:
                    by_depth[b][1] += 1
                    by_depth[b][0] += 1 if k in used else 0
            if t["z"] < 8.0 and t["truncated"] < 0.5:
                match = next((r for r in results if r.get("match") is t), None)
                near.append({"frame": i, "z": t["z"], "found": match is not None,
                             "depth_error": None if match is None or match["z"] <= 0
                             else (match["z"] - t["z"]) / t["z"]})
        found += len(used)
    med = lambda v: st.median(v) if v else float("nan")
    out = {"frames": len(ids), "cars": cars, "found": found,
           "median_box_height_ratio": med(heights), "median_depth_ratio": med(depths),
           "median_abs_depth_error": med(errors),
           "within_10_percent": sum(e <= 0.1 for e in errors),
           "false_positives_per_frame": fps / len(ids), "min_score": a.min_score, "near_cars": near,
           "recall_by_depth": [{"from_m": lo, "to_m": hi if hi != float("inf") else None, "found": f, "cars": n}
                               for (lo, hi), (f, n) in zip(bins, by_depth)]}
    print(f"frames {len(ids)}: cars found {found} / {cars} (2D IoU >= 0.5)")
    print(f"median box height ratio {out['median_box_height_ratio']:.3f}, median depth ratio "
          f"{out['median_depth_ratio']:.3f}, median |depth error| {100 * out['median_abs_depth_error']:.1f} % "
          f"({out['within_10_percent']} of {found} within 10 %)")
    print(f"false positives per frame at score >= {a.min_score}: {out['false_positives_per_frame']:.2f}")
    print("recall by depth: " + ", ".join(
        f"{lo:g}-{'' if hi == float('inf') else f'{hi:g}'} m {f}/{n}" for (lo, hi), (f, n) in zip(bins, by_depth)))
    for n in near:
        e = ("missed" if not n["found"] else "no depth" if n["depth_error"] is None
             else f"depth error {100 * n['depth_error']:+.1f} %")
        print(f"near car {n['frame']} at {n['z']:.1f} m: {e}")
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(out, f, indent=2)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
