#!/usr/bin/env python3
"""A KITTI result set made from the val ground truth by perturbing it: the
second result set on which keylift eval is compared with the official devkit
(docs/EVALUATION.md). Car/Pedestrian/Cyclist (Van written as Car), 15 %
missed, 2D boxes +-2 px, dims +-5 %, depth +-2 %, x +-0.15 m, y +-0.05 m,
yaw +-0.1 rad and 5 % turned by pi, random scores, and 0-2 false positives
per frame of the three classes.

usage: perturbed_results.py KITTI_ROOT OUT_DIR [SEED]
"""
import math
import os
import random
import sys


def main():
    root, out_dir = sys.argv[1], sys.argv[2]
    random.seed(int(sys.argv[3]) if len(sys.argv) > 3 else 7)
    os.makedirs(out_dir, exist_ok=True)
    ids = [l.strip() for l in open(os.path.join(root, "ImageSets", "val.txt")) if l.strip()]
    count = 0
    for i in ids:
        out = []
        for line in open(os.path.join(root, "training", "label_2", i + ".txt")):
            p = line.split()
            if p[0] not in ("Car", "Pedestrian", "Cyclist", "Van"):
                continue
            if random.random() < 0.15:
                continue
            v = list(map(float, p[1:15]))  # trunc occ alpha x1 y1 x2 y2 h w l x y z ry
            x1, y1, x2, y2 = (c + random.gauss(0, 2.0) for c in v[3:7])
            h, w, l = (d * (1 + random.gauss(0, 0.05)) for d in v[7:10])
            z = v[12] * (1 + random.gauss(0, 0.02))
            x = v[10] + random.gauss(0, 0.15)
            y = v[11] + random.gauss(0, 0.05)
            ry = v[13] + random.gauss(0, 0.1)
            if random.random() < 0.05:
                ry += math.pi
            alpha = ry - math.atan2(x, z)
            score = max(0.01, min(0.999, random.gauss(0.7, 0.2)))
            t = "Car" if p[0] == "Van" else p[0]
            out.append(f"{t} -1 -1 {alpha:.4f} {x1:.2f} {y1:.2f} {x2:.2f} {y2:.2f} {h:.3f} {w:.3f} "
                       f"{l:.3f} {x:.3f} {y:.3f} {z:.3f} {ry:.4f} {score:.4f}")
        for _ in range(random.randint(0, 2)):
            cls = random.choice(["Car", "Car", "Pedestrian", "Cyclist"])
            x1, y1, hh = random.uniform(0, 1100), random.uniform(140, 250), random.uniform(20, 120)
            z, x = random.uniform(5, 60), random.uniform(-15, 15)
            out.append(f"{cls} -1 -1 0.5 {x1:.2f} {y1:.2f} {x1 + hh * 1.5:.2f} {y1 + hh:.2f} 1.5 1.6 "
                       f"3.9 {x:.3f} 1.7 {z:.3f} 0.3 {random.uniform(0.01, 0.6):.4f}")
        count += len(out)
        with open(os.path.join(out_dir, i + ".txt"), "w") as f:
            f.write("\n".join(out) + ("\n" if out else ""))
    print(f"{len(ids)} frames, {count} detections in {out_dir}")


if __name__ == "__main__":
    main()
