#!/usr/bin/env python3
"""The paper's Table 1 and Table 2 from `keylift eval --iou both` outputs (python3, stdlib only).

    python3 scripts/table1.py "ROW NAME=EVAL.txt" ["ROW NAME=EVAL.txt" ...]

Each argument names a table row and the file that `keylift eval --gt ROOT --results D/data
--iou both > EVAL.txt` wrote. It prints one markdown table per metric (AP_2D, AOS, AP_BEV,
AP_3D) and interpolation (R11, R40), columns IoU 0.5 and IoU 0.7 easy / moderate / hard, then
the Table-2 errors (dimensions in metres, orientation in radians) of each row. It exits
naming the file and what is missing when an output lacks a line.
"""
import re
import sys

METRICS = ["AP_2D", "AOS", "AP_BEV", "AP_3D"]


def read(path):
    """{(metric, "R11"|"R40"): [six figures]} and the pose-error line's numbers of one eval output."""
    try:
        text = open(path).read()
    except OSError as e:
        raise SystemExit(f"{path}: {e.strerror}")
    car = text.split("Car (AP in %", 1)
    if len(car) < 2:
        raise SystemExit(f"{path}: no 'Car (AP in %' section (is it keylift eval --iou both output?)")
    rows = {}
    for line in car[1].splitlines():
        m = re.match(r"^(AP_2D|AOS|AP_BEV|AP_3D) (R11|R40)\s*\|(.*)$", line)
        if m:
            figures = [float(x) for x in m.group(3).replace("|", " ").split()]
            if len(figures) != 6:
                raise SystemExit(f"{path}: '{line.strip()}' has {len(figures)} figures, not 6 (needs --iou both)")
            rows[(m.group(1), m.group(2))] = figures
    for metric in METRICS:
        for r in ("R11", "R40"):
            if (metric, r) not in rows:
                raise SystemExit(f"{path}: no {metric} {r} line")
    pose = re.search(r"height ([\d.]+) m\s+width ([\d.]+) m\s+length ([\d.]+) m\s+orientation ([\d.]+) rad"
                     r"\s+\(orientation modulo pi ([\d.]+) rad\)", text)
    matched = re.search(r"(\d+) matched of (\d+) detections", text)
    return rows, pose.groups() if pose else None, matched.group(1) if matched else "?"


def main():
    if len(sys.argv) < 2 or any("=" not in a for a in sys.argv[1:]):
        raise SystemExit(__doc__)
    runs = []
    for arg in sys.argv[1:]:
        name, path = arg.split("=", 1)
        runs.append((name, *read(path)))
    for metric in METRICS:
        for r in ("R11", "R40"):
            print(f"| {metric} {r} | IoU 0.5 E / M / H | IoU 0.7 E / M / H |")
            print("|---|---|---|")
            for name, rows, _, _ in runs:
                f = rows[(metric, r)]
                print(f"| {name} | {' / '.join(f'{x:.2f}' for x in f[:3])} | {' / '.join(f'{x:.2f}' for x in f[3:])} |")
            print()
    print("| Table 2 | cars matched | h (m) | w (m) | l (m) | orientation (rad) | modulo π |")
    print("|---|---|---|---|---|---|---|")
    for name, _, pose, matched in runs:
        print(f"| {name} | {matched} | " + (" | ".join(pose) if pose else "– | – | – | – | –") + " |")


if __name__ == "__main__":
    main()
