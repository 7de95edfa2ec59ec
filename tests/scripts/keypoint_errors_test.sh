#!/usr/bin/env bash
# scripts/keypoint_errors.py on a hand-made frame: one car whose detected
# keypoints sit 3 px right and 4 px below the truth (error 5 px) and whose
# refined depth is 15 % too far; a low-score detection, a higher-scored one
# elsewhere in the image (no overlap) and a hidden keypoint off by 100 px
# count nothing.
set -euo pipefail
script="$1"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/root/training/label_2" "$dir/root/training/keypoints_2" "$dir/json"
echo "Car 0.00 0 -1.50 100.00 150.00 200.00 220.00 1.50 1.60 4.00 2.00 1.65 20.00 -1.40" \
  > "$dir/root/training/label_2/000000.txt"
python3 - "$dir" <<'PY'
import json, sys
d = sys.argv[1]
truth = [(110.0 + 5 * j, 160.0 + 3 * j, 0 if j == 13 else 1) for j in range(14)]
with open(f"{d}/root/training/keypoints_2/000000.txt", "w") as f:
    f.write("Car 1 " + " ".join(f"{u:.2f} {v:.2f} {s}" for u, v, s in truth) + "\n")
def obj(score, dx, dy, z, far):
    kps = [{"name": f"k{j}", "uv": [u + dx + (100 if j == 13 else 0), v + dy], "visibility": 0.9}
           for j, (u, v, _) in enumerate(truth)]
    return {"box2d": [101 + far, 151, 199 + far, 219], "class_score": score, "score": score,
            "keypoints": kps, "refined": {"location_in_cam": [2.0, 1.65, z], "yaw": -1.4, "dims_hwl": [1.5, 1.6, 4.0]}}
json.dump({"id": "000000", "objects": [obj(0.9, 3.0, 4.0, 23.0, 0), obj(0.2, 50.0, 50.0, 40.0, 0),
                                       obj(0.95, 9.0, 9.0, 60.0, 400)]},
          open(f"{d}/json/000000.json", "w"))
PY
out=$(python3 "$script" --root "$dir/root" --json "$dir/json")
echo "$out"
fail() { echo "FAIL: $*"; exit 1; }
grep -q "keypoints 13: error median 5.00 px, mean 5.00 px; mean signed u +3.00 px, v +4.00 px" <<< "$out" || fail "keypoints"
grep -q "cars 1: depth error median +15.0 %, median |.| 15.0 %, within 10 % 0.0 %" <<< "$out" || fail "depth"
out=$(python3 "$script" --root "$dir/root" --json "$dir/json" --min-class-score 0.1)
grep -q "keypoints 13: error median 5.00 px" <<< "$out" || fail "the first-ranked detection takes the car: $out"
echo "keypoint_errors: ok"
