#!/usr/bin/env bash
# scripts/table1.py on two real `keylift eval --iou both` outputs of one
# hand-made frame: a perfect result, and one 0.5 m to the side and 0.1 m
# taller (its BEV passes at IoU 0.5 and fails at 0.7, its 3D box fails
# both). A file that is not an eval output is refused, naming the file.
set -euo pipefail
keylift="$1"
script="$2"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/gt" "$dir/perfect" "$dir/shifted"
car="0.00 0 -1.50 100.00 150.00 200.00 220.00"
echo "Car $car 1.50 1.60 4.00 2.00 1.65 20.00 -1.40" > "$dir/gt/000000.txt"
echo "Car $car 1.50 1.60 4.00 2.00 1.65 20.00 -1.40 0.9" > "$dir/perfect/000000.txt"
echo "Car $car 1.60 1.60 4.00 2.50 1.65 20.00 -1.40 0.9" > "$dir/shifted/000000.txt"
for run in perfect shifted; do
  "$keylift" eval --gt "$dir/gt" --results "$dir/$run" --iou both > "$dir/$run.txt"
done
out=$(python3 "$script" "perfect=$dir/perfect.txt" "shifted (0.5 m)=$dir/shifted.txt")
echo "$out"
fail() { echo "FAIL: $*"; exit 1; }
table() { awk -v h="| $1 |" 'index($0, h) == 1 {on = 1} on && NF == 0 {exit} on' <<< "$out"; }
grep -qF "| shifted (0.5 m) | 9.09 / 9.09 / 9.09 | 0.00 / 0.00 / 0.00 |" <<< "$(table "AP_BEV R11")" || fail "BEV R11"
grep -qF "| perfect | 9.09 / 9.09 / 9.09 | 9.09 / 9.09 / 9.09 |" <<< "$(table "AP_3D R11")" || fail "3D R11 perfect"
grep -qF "| shifted (0.5 m) | 0.00 / 0.00 / 0.00 | 0.00 / 0.00 / 0.00 |" <<< "$(table "AP_3D R11")" || fail "3D R11 shifted"
grep -qF "| shifted (0.5 m) | 1 | 0.100 | 0.000 | 0.000 | 0.000 | 0.000 |" <<< "$out" || fail "Table 2"
[ "$(grep -c '^| AP_\|^| AOS' <<< "$out")" = 8 ] || fail "8 tables"
if msg=$(python3 "$script" "labels=$dir/gt/000000.txt" 2>&1); then fail "a label file was accepted"; fi
grep -qF "$dir/gt/000000.txt: no 'Car (AP in %' section" <<< "$msg" || fail "the refusal names the file: $msg"
echo "table1: ok"
