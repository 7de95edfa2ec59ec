#!/bin/bash
# solver_bench of two builds in one run, alternating (A B A B A B) so that
# load on a shared machine falls on both alike; prints the median over the
# runs of each method's median microseconds per car, per condition.
#
#   KEYLIFT_DATA=/work/shared/data scripts/solver_bench_ab.sh OLD/solver_bench build/bench/solver_bench OUT_DIR
set -euo pipefail
A=${1:?}; B=${2:?}; OUT=${3:?}
CARS=${CARS:-5000}; RUNS=${RUNS:-3}
mkdir -p "$OUT"
for i in $(seq 1 "$RUNS"); do
  for side in A B; do
    bin=$A; [ $side = B ] && bin=$B
    "$bin" --cars "$CARS" --methods lift,lift_fit,lift+refine,pnp_sqpnp --json "$OUT/$side$i.json" > "$OUT/$side$i.txt" 2>&1
  done
done
python3 - "$OUT" "$RUNS" <<'PY'
import json, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
table = {}
for side in "AB":
    for i in range(1, runs + 1):
        for r in json.load(open(f"{out}/{side}{i}.json"))["results"]:
            table.setdefault((r["condition"], r["method"]), {}).setdefault(side, []).append(r["us_per_car_median"])
print(f"{'condition':16s} {'method':12s} {'A us/car':>9s} {'B us/car':>9s} {'B/A':>6s}")
for (condition, method), v in table.items():
    a, b = statistics.median(v["A"]), statistics.median(v["B"])
    print(f"{condition:16s} {method:12s} {a:9.2f} {b:9.2f} {b / a:6.3f}")
PY
