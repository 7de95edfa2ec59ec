#!/bin/bash
# keylift detect --refine of two builds on the same frames, alternating
# (A B A B) so that machine load falls on both alike; prints seconds per frame.
#
#   scripts/detect_time_ab.sh OLD/keylift build/apps/keylift /tmp/det_synth200 OUT_DIR
set -euo pipefail
A=${1:?}; B=${2:?}; ROOT=${3:?}; OUT=${4:?}
export GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=4294967296:glibc.malloc.trim_threshold=17179869184
export OMP_WAIT_POLICY=PASSIVE
mkdir -p "$OUT"
for i in 1 2; do
  for side in A B; do
    bin=$A; [ $side = B ] && bin=$B
    start=$(date +%s.%N)
    "$bin" detect --model models/keylift_small.pt --kitti-root "$ROOT" --out "$OUT/$side$i" --refine 2> /dev/null
    end=$(date +%s.%N)
    frames=$(ls "$OUT/$side$i/data" | wc -l)
    echo "$side run $i: $(echo "($end - $start) * 1000 / $frames" | bc) ms per frame ($frames frames)"
  done
done
