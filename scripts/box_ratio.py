#!/usr/bin/env python3
"""Tight 2D box vs projected 3D box of the labelled Cars (python3, stdlib only).

    python3 scripts/box_ratio.py --root KITTI_ROOT [--frames N] [--calib FILE]

For every Car in label_2 that is neither truncated nor occluded and whose 2D
box does not touch the image's left or right border, it projects the eight
corners of the 3D box with the frame's P2. It prints the median ratio of the
labelled 2D box's width and height to the extent of the projected corners,
and how far each side of the 2D box lies inside that extent.
The solver's box-fit term (and the consistency loss built on it) assumes
the ratio is 1. Where it is below 1, that term pulls the pose away from the
camera. --calib FILE uses one calib for every frame (real KITTI's P2 differs by
under 1 % between drives, so this is an approximation for a folder with labels
but not every calib).
"""
import argparse, glob, math, os, statistics as st


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", required=True, help="KITTI-layout folder (training/label_2, calib)")
    parser.add_argument("--frames", type=int, default=0, help="first N frames only (0: all)")
    parser.add_argument("--image-width", type=float, default=1242.0)
    parser.add_argument("--calib", help="one calib file for every frame")
    args = parser.parse_args()
    labels = sorted(glob.glob(os.path.join(args.root, "training/label_2/*.txt")))
    if args.frames > 0:
        labels = labels[:args.frames]
    widths, heights, insets = [], [], []
    for path in labels:
        frame = os.path.basename(path)[:-4]
        p2 = None
        for line in open(args.calib or os.path.join(args.root, "training/calib", frame + ".txt")):
            if line.startswith("P2:"):
                v = [float(x) for x in line.split()[1:13]]
                p2 = [v[0:4], v[4:8], v[8:12]]
        if p2 is None:
            raise SystemExit(f"{frame}: calib has no P2")
        for line in open(path):
            t = line.split()
            if not t or t[0] != "Car" or float(t[1]) > 0.01 or int(t[2]) > 0:
                continue
            h, w, l = map(float, t[8:11])
            x, y, z = map(float, t[11:14])
            yaw = float(t[14])
            us, vs = [], []
            for dx in (-l / 2, l / 2):
                for dy in (0.0, -h):
                    for dz in (-w / 2, w / 2):
                        point = (x + math.cos(yaw) * dx + math.sin(yaw) * dz, y + dy,
                                 z - math.sin(yaw) * dx + math.cos(yaw) * dz, 1.0)
                        p = [sum(p2[r][c] * point[c] for c in range(4)) for r in range(3)]
                        us.append(p[0] / p[2])
                        vs.append(p[1] / p[2])
            box = [float(v) for v in t[4:8]]
            if box[0] <= 1 or box[2] >= args.image_width - 2:
                continue
            width, height = max(us) - min(us), max(vs) - min(vs)
            widths.append((box[2] - box[0]) / width)
            heights.append((box[3] - box[1]) / height)
            insets.append(((box[0] - min(us)) / width, (max(us) - box[2]) / width,
                           (box[1] - min(vs)) / height, (max(vs) - box[3]) / height))
    if not widths:
        raise SystemExit("no untruncated, unoccluded Car")
    print(f"{len(widths)} cars: 2D box / projected 3D box, width median {st.median(widths):.3f}, "
          f"height median {st.median(heights):.3f}")
    sides = ["left", "right", "top", "bottom"]
    print("  inset of each 2D box side from the projected corners' extent (fraction of that extent, "
          "median): " + ", ".join(f"{n} {st.median(i[k] for i in insets):+.4f}" for k, n in enumerate(sides)))


if __name__ == "__main__":
    main()
