#!/usr/bin/env bash
# scripts/truth_substitution.py on a hand-made frame: the matched car's fields
# become the truth's, the unmatched one is unchanged, a bad --replace fails.
set -euo pipefail
script="$1"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
mkdir -p "$dir/gt" "$dir/res"
echo "Car 0.00 0 -1.50 100.00 150.00 200.00 220.00 1.50 1.60 4.00 2.00 1.65 20.00 -1.40" > "$dir/gt/000000.txt"
{
  echo "Car 0.00 0 -1.45 101.00 151.00 199.00 219.00 1.80 1.92 4.80 2.40 1.98 24.00 -1.30 0.90"
  echo "Car 0.00 0 0.50 600.00 150.00 700.00 220.00 1.50 1.60 4.00 -3.00 1.65 30.00 0.40 0.50"
} > "$dir/res/000000.txt"
fail() { echo "FAIL: $*"; exit 1; }
python3 "$script" --gt "$dir/gt" --results "$dir/res" --out "$dir/scale" --replace scale
read -r -a a < "$dir/scale/000000.txt"
# 1.2x too large and 1.2x too far: a perfect scale gives the truth's dims and location.
python3 -c "import sys; v=list(map(float,sys.argv[1:])); t=[1.5,1.6,4.0,2.0,1.65,20.0]; sys.exit(0 if all(abs(x-y)<1e-3 for x,y in zip(v,t)) else 1)" \
  "${a[8]}" "${a[9]}" "${a[10]}" "${a[11]}" "${a[12]}" "${a[13]}" || fail "scale: ${a[*]}"
[ "${a[14]}" = "-1.3" ] || fail "scale changed the yaw: ${a[14]}"
cmp -s <(sed -n 2p "$dir/scale/000000.txt") <(sed -n 2p "$dir/res/000000.txt") || fail "the unmatched car changed"
python3 "$script" --gt "$dir/gt" --results "$dir/res" --out "$dir/depth" --replace depth,yaw
read -r -a b < "$dir/depth/000000.txt"
python3 -c "import sys; v=list(map(float,sys.argv[1:])); sys.exit(0 if abs(v[0]-20)<1e-3 and abs(v[1]-2.0)<1e-3 and abs(v[2]+1.4)<1e-9 and abs(v[3]-1.8)<1e-9 and abs(v[4]+1.5)<1e-9 else 1)" \
  "${b[13]}" "${b[11]}" "${b[14]}" "${b[8]}" "${b[3]}" || fail "depth,yaw: ${b[*]}"
if python3 "$script" --gt "$dir/gt" --results "$dir/res" --out "$dir/bad" --replace colour 2>/dev/null; then
  fail "--replace colour was accepted"
fi
echo "truth_substitution: ok"
