#!/usr/bin/env bash
# scripts/nees.py on one hand-made frame of three refined cars with known
# errors and covariances: NEES 1 (0.5 m in x at sigma 0.5), 4 (2 m in z at
# sigma 1) and a front/back flip (yaw off by pi, left out of the no-flip line).
# A KITTI root is read as its training/label_2; a frame without a label file
# is refused, naming it.
set -euo pipefail
script="$1"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/root/training/label_2" "$dir/json"
label() { echo "Car 0.00 0 0.00 $1 1.50 1.60 4.00 $2"; }
{
  label "100 150 200 220" "2.00 1.65 20.00 -1.40"
  label "400 150 500 220" "-3.00 1.65 30.00 0.20"
  label "700 150 800 220" "5.00 1.65 25.00 1.00"
} > "$dir/root/training/label_2/000000.txt"
diag() { echo "[$1, 0, 0, 0, 0, $2, 0, 0, 0, 0, $3, 0, 0, 0, 0, $4]"; }
obj() {  # box, score, location, yaw, covariance
  echo "{\"box2d\": [$1], \"score\": $2, \"refined\": {\"location_in_cam\": [$3], \"yaw\": $4}, \"covariance_xyz_yaw\": $5}"
}
cat > "$dir/json/000000.json" <<JSON
{"objects": [
  $(obj "100, 150, 200, 220" 0.9 "2.5, 1.65, 20.0" -1.40 "$(diag 0.25 1 1 1)"),
  $(obj "400, 150, 500, 220" 0.8 "-3.0, 1.65, 32.0" 0.20 "$(diag 1 1 1 1)"),
  $(obj "700, 150, 800, 220" 0.7 "5.0, 1.65, 25.0" 4.14159265 "$(diag 1 1 1 1)")
]}
JSON
out=$(python3 "$script" --gt "$dir/root" --json "$dir/json")
echo "$out"
fail() { echo "FAIL: $*"; exit 1; }
grep -qF "yaw error < 90 deg: n 2, mean 2.50, median 2.50, 0.0 % beyond the 95 % bound" <<< "$out" || fail "no-flip line"
grep -qF "all matched cars: n 3," <<< "$out" || fail "all cars"
grep -qF "33.3 % beyond the 95 % bound" <<< "$out" || fail "the flip is beyond the bound"
rm "$dir/root/training/label_2/000000.txt"
if msg=$(python3 "$script" --gt "$dir/root" --json "$dir/json" 2>&1); then fail "a missing label was accepted"; fi
grep -qF "000000.json has no label file $dir/root/training/label_2/000000.txt" <<< "$msg" || fail "names the file: $msg"
echo "nees: ok"
