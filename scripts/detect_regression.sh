#!/bin/bash
# The byte-comparison of issue 31 ("results unchanged"): keylift detect on 200
# synthetic frames and on the nine real KITTI frames, without flags, with
# --refine and with --refine --frame-ground, into OUT/{synth,kitti}_{plain,refine,refine_fg}/.
# Compare two runs with scripts/detect_compare.py OLD NEW.
#
#   scripts/detect_regression.sh build/apps/keylift /tmp/det_after
#
# Environment: KEYLIFT_DATA (default /work/shared/data), SYNTH_ROOT (default
# /tmp/det_synth200, generated once with seed 31031 when missing), MODEL
# (default models/keylift_small.pt).
set -euo pipefail
KEYLIFT=${1:?usage: detect_regression.sh KEYLIFT_BINARY OUT_DIR}
OUT=${2:?usage: detect_regression.sh KEYLIFT_BINARY OUT_DIR}
DATA=${KEYLIFT_DATA:-/work/shared/data}
SYNTH=${SYNTH_ROOT:-/tmp/det_synth200}
MODEL=${MODEL:-models/keylift_small.pt}
export GLIBC_TUNABLES=glibc.malloc.hugetlb=1:glibc.malloc.mmap_threshold=4294967296:glibc.malloc.trim_threshold=17179869184
export OMP_WAIT_POLICY=PASSIVE
if [ ! -d "$SYNTH/training/image_2" ]; then
  "$KEYLIFT" synth --out "$SYNTH" --frames 200 --seed 31031 --threads 2
fi
mkdir -p "$OUT"
for mode in plain refine refine_fg; do
  case $mode in
    plain) flags=() ;;
    refine) flags=(--refine) ;;
    refine_fg) flags=(--refine --frame-ground) ;;
  esac
  for set in synth kitti; do
    root=$SYNTH
    [ $set = kitti ] && root=$DATA/kitti
    rm -rf "$OUT/${set}_$mode"
    start=$(date +%s.%N)
    nice -n 10 "$KEYLIFT" detect --model "$MODEL" --kitti-root "$root" --out "$OUT/${set}_$mode" "${flags[@]}" \
      2> "$OUT/${set}_$mode.log"
    end=$(date +%s.%N)
    frames=$(ls "$OUT/${set}_$mode/data" | wc -l)
    echo "$set $mode: $frames frames, $(echo "$end - $start" | bc) s" | tee -a "$OUT/times.txt"
  done
done
