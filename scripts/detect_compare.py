#!/usr/bin/env python3
"""Compares two scripts/detect_regression.sh runs: data/ files byte for byte,
json/ files value by value (the largest absolute and relative difference of
any number, and any structural difference).

  scripts/detect_compare.py /tmp/det_baseline/runs /tmp/det_after
"""
import json
import os
import sys


def walk(a, b, path, stats):
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                stats["structure"].append(f"{path}.{k}: only in {'old' if k in a else 'new'}")
            else:
                walk(a[k], b[k], f"{path}.{k}", stats)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            stats["structure"].append(f"{path}: length {len(a)} vs {len(b)}")
        for i, (x, y) in enumerate(zip(a, b)):
            walk(x, y, f"{path}[{i}]", stats)
    elif isinstance(a, bool) or isinstance(b, bool) or isinstance(a, str) or isinstance(b, str):
        if a != b:
            stats["structure"].append(f"{path}: {a!r} vs {b!r}")
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)):
        stats["numbers"] += 1
        if a != b:
            stats["differing"] += 1
            d = abs(a - b)
            r = d / max(abs(a), abs(b))
            if d > stats["max_abs"][0]:
                stats["max_abs"] = (d, path)
            if r > stats["max_rel"][0]:
                stats["max_rel"] = (r, path)
            if "covariance" not in path and r > stats["max_rel_no_cov"][0]:
                stats["max_rel_no_cov"] = (r, path)
    elif a != b:
        stats["structure"].append(f"{path}: {a!r} vs {b!r}")


def main():
    old_root, new_root = sys.argv[1], sys.argv[2]
    worst = 0
    for run in sorted(os.listdir(old_root)):
        old = os.path.join(old_root, run)
        new = os.path.join(new_root, run)
        if not os.path.isdir(os.path.join(old, "data")):
            continue
        if not os.path.isdir(new):
            print(f"{run}: missing in {new_root}")
            worst = 2
            continue
        files = sorted(os.listdir(os.path.join(old, "data")))
        same = sum(
            open(os.path.join(old, "data", f), "rb").read() == open(os.path.join(new, "data", f), "rb").read()
            if os.path.exists(os.path.join(new, "data", f)) else False
            for f in files)
        stats = {"numbers": 0, "differing": 0, "max_abs": (0.0, ""), "max_rel": (0.0, ""), "max_rel_no_cov": (0.0, ""),
                 "structure": []}
        json_same = 0
        jfiles = sorted(os.listdir(os.path.join(old, "json")))
        for f in jfiles:
            a_text = open(os.path.join(old, "json", f), "rb").read()
            b_text = open(os.path.join(new, "json", f), "rb").read()
            if a_text == b_text:
                json_same += 1
                continue
            a, b = json.loads(a_text), json.loads(b_text)
            a.pop("image", None)
            b.pop("image", None)
            walk(a, b, f[:-5], stats)
        line = (f"{run}: data/ {same}/{len(files)} files identical; json/ {json_same}/{len(jfiles)} identical, "
                f"{stats['differing']} of {stats['numbers']} numbers differ")
        if stats["differing"]:
            line += f", max abs {stats['max_abs'][0]:.3g} ({stats['max_abs'][1]}), max rel {stats['max_rel'][0]:.3g} ({stats['max_rel'][1]}); outside covariances max rel {stats['max_rel_no_cov'][0]:.3g} ({stats['max_rel_no_cov'][1]})"
        print(line)
        for s in stats["structure"][:10]:
            print("   structure:", s)
        if same != len(files) or stats["structure"]:
            worst = max(worst, 1)
            for f in files:
                pa, pb = os.path.join(old, "data", f), os.path.join(new, "data", f)
                if not os.path.exists(pb) or open(pa, "rb").read() != open(pb, "rb").read():
                    print(f"   data/{f} differs")
    return worst


if __name__ == "__main__":
    sys.exit(main())
