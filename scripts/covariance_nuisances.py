#!/usr/bin/env python3
"""Measure a model's covariance nuisances on labelled frames (python3, stdlib only).

    python3 scripts/covariance_nuisances.py --root ROOT --json OUT/json

ROOT is a KITTI-layout folder with training/label_2 and training/keypoints_2
(`keylift synth` writes both); OUT is `keylift detect --kitti-root ROOT --out
OUT` on it (with or without --refine). Each detection is matched to the
ground-truth Car with the highest 2D IoU >= 0.5, greedily by score. Prints
the two numbers that `keylift detect --covariance-dims-sigma` and
`--covariance-shift-sigma` take (RefineOptions::Covariance, docs/NETWORK.md):

- dims: the robust standard deviation (1.4826 MAD) of log(predicted /
  true) for each of h, w, l;
- shift: per car with >= 4 keypoints visible in both the prediction
  (visibility >= 0.5) and the label, the mean over them of (predicted - true)
  / predicted sigma, in u and in v; the robust standard deviation of those
  means over the cars. Independent keypoint errors would give about
  1 / sqrt(n) of the within-car spread, which is printed beside it.

Use frames the model was not trained on, and not the frames you report on.
"""
import argparse, json, math, os, statistics, sys

from detection_matching import match_by_score


def robust_std(values):
    m = statistics.median(values)
    return 1.4826 * statistics.median([abs(v - m) for v in values])


def read_cars(root, frame_id):
    labels = os.path.join(root, "training", "label_2", frame_id + ".txt")
    keypoints = os.path.join(root, "training", "keypoints_2", frame_id + ".txt")
    cars = []
    with open(labels) as fl, open(keypoints) as fk:
        label_lines, keypoint_lines = fl.read().splitlines(), fk.read().splitlines()
    if len(label_lines) != len(keypoint_lines):
        sys.exit(f"{keypoints}: {len(keypoint_lines)} lines for the {len(label_lines)} of {labels}")
    for number, (label, kp) in enumerate(zip(label_lines, keypoint_lines), 1):
        v, k = label.split(), kp.split()
        if not v or v[0] != "Car":
            continue
        if len(v) < 15 or len(k) != 2 + 3 * 14:
            sys.exit(f"{labels}:{number}: expected a KITTI label line and 44 keypoint fields")
        n = list(map(float, v[1:15]))
        kv = list(map(float, k[2:]))
        cars.append({"box2d": n[3:7], "dims": n[7:10],
                     "keypoints": [kv[3 * i:3 * i + 3] for i in range(14)]})
    return cars


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", required=True, help="KITTI-layout root with label_2 and keypoints_2")
    ap.add_argument("--json", required=True, help="keylift detect's OUT/json folder")
    args = ap.parse_args()
    log_ratio = [[], [], []]
    shift_u, shift_v, within_u, within_v, counts = [], [], [], [], []
    for name in sorted(os.listdir(args.json)):
        if not name.endswith(".json"):
            continue
        with open(os.path.join(args.json, name)) as f:
            objects = json.load(f)["objects"]
        cars = read_cars(args.root, name[:-5])
        for o, car in match_by_score(objects, cars, lambda car: car["box2d"]):
            for i in range(3):
                log_ratio[i].append(math.log(o["dims_hwl"][i] / car["dims"][i]))
            errors = []
            for j, k in enumerate(o["keypoints"]):
                truth = car["keypoints"][j]
                if k["visibility"] >= 0.5 and truth[2] > 0.5:
                    errors.append(((k["uv"][0] - truth[0]) / k["sigma_px"],
                                   (k["uv"][1] - truth[1]) / k["sigma_px"]))
            if len(errors) < 4:
                continue
            mu = statistics.mean(e[0] for e in errors)
            mv = statistics.mean(e[1] for e in errors)
            shift_u.append(mu)
            shift_v.append(mv)
            within_u += [e[0] - mu for e in errors]
            within_v += [e[1] - mv for e in errors]
            counts.append(len(errors))
    if not log_ratio[0] or not shift_u:
        sys.exit("no detection matched a labelled car (IoU >= 0.5) with >= 4 shared visible keypoints")
    dims = [robust_std(v) for v in log_ratio]
    shift = (robust_std(shift_u), robust_std(shift_v))
    root_n = math.sqrt(statistics.median(counts))
    print(f"matched cars: {len(log_ratio[0])} (with >= 4 shared visible keypoints: {len(shift_u)})")
    for i, n in enumerate("hwl"):
        print(f"dims {n}: log(predicted / true) mean {statistics.mean(log_ratio[i]):+.4f}, "
              f"robust std {dims[i]:.4f}")
    print(f"shared shift / predicted sigma: robust std u {shift[0]:.3f}, v {shift[1]:.3f} "
          f"(independent errors would give u {robust_std(within_u) / root_n:.3f}, "
          f"v {robust_std(within_v) / root_n:.3f})")
    print(f"--covariance-dims-sigma {dims[0]:.3f},{dims[1]:.3f},{dims[2]:.3f} "
          f"--covariance-shift-sigma {shift[0]:.2f},{shift[1]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
