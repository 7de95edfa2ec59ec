#!/usr/bin/env bash
# fuzz/run.sh SECONDS [HARNESS ...]
#
# Builds keylift's libFuzzer harnesses with clang (-fsanitize=fuzzer,address,
# undefined; libraries instrumented with fuzzer-no-link) in build-fuzz/, seeds
# each corpus from ../shared/data (KEYLIFT_DATA) and the project's own files
# (tests/data/bad, cad_models), runs every harness (or the ones named) for
# SECONDS, and prints executions, seconds and crashes per harness. Corpora
# persist in build-fuzz/fuzz/corpus/<harness>; crashing inputs land in
# build-fuzz/fuzz/artifacts/. Exit 1 when any harness crashed, timed out or ran
# out of memory. JOBS (default 1) sets the build parallelism. fuzz_model_file
# (the model file) builds the network too (libtorch, about 10 more minutes);
# name the others to leave it out.
set -uo pipefail
seconds="${1:?usage: fuzz/run.sh SECONDS [HARNESS ...]}"
shift
src="$(cd "$(dirname "$0")/.." && pwd)"
build="${KEYLIFT_FUZZ_BUILD:-$src/build-fuzz}"
data="${KEYLIFT_DATA:-$src/../shared/data}"
all=(fuzz_label fuzz_calib fuzz_image_sets fuzz_keypoints fuzz_png_header fuzz_refine_json
     fuzz_templates_json fuzz_mesh fuzz_model_file)
harnesses=("${@:-${all[@]}}")
[ $# -gt 0 ] || harnesses=("${all[@]}")

command -v clang++ >/dev/null || { echo "fuzz/run.sh: needs clang++ (apt-get install clang)" >&2; exit 1; }
flags="-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
# The model-file harness needs the network (libtorch): configured only when asked for.
network=OFF
for h in "${harnesses[@]}"; do [ "$h" = fuzz_model_file ] && network=ON; done
cmake -S "$src" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_CXX_FLAGS="$flags" \
  -DKEYLIFT_WITH_NETWORK=$network -DBUILD_TESTING=OFF -DKEYLIFT_BUILD_APPS=OFF \
  -DKEYLIFT_BUILD_BENCH=OFF -DKEYLIFT_BUILD_FUZZERS=ON >/dev/null || exit 1
cmake --build "$build" -j"${JOBS:-1}" --target "${harnesses[@]}" >/dev/null || exit 1

# seed <harness> <files...>: copies the files (the first 4 KiB of each) into the seed folder.
seed() {
  local dir="$build/fuzz/seeds/$1"; shift
  mkdir -p "$dir"
  for f in "$@"; do [ -f "$f" ] && head -c 4096 "$f" >"$dir/$(basename "$f")"; done
}
bad="$src/tests/data/bad"
kitti="$data/kitti"
seed fuzz_label $(ls "$kitti"/training/label_2/*.txt 2>/dev/null | head -40) \
  $(ls "$data"/predictions/*/*.txt 2>/dev/null | head -20) "$bad"/label_* "$bad"/result_*
seed fuzz_calib $(ls "$kitti"/training/calib/*.txt 2>/dev/null | head -20) "$bad"/calib_*
seed fuzz_image_sets "$kitti"/ImageSets/*.txt "$bad"/split_*
seed fuzz_keypoints "$bad"/keypoints_*
kp="$build/fuzz/seeds/fuzz_keypoints"
{ printf 'Car 3'; for i in $(seq 14); do printf ' 612.50 171.25 %d' $((i % 2)); done; printf '\n'
  printf 'DontCare -1'; for i in $(seq 14); do printf ' -1 -1 0'; done; printf '\n'; } >"$kp/good.txt"
seed fuzz_png_header $(ls "$kitti"/training/image_2/*.png 2>/dev/null | head -5) "$bad"/png_*
seed fuzz_refine_json "$bad"/objects_*
printf '%s\n' '{"image_width": 1242, "image_height": 375, "objects": [{"id": "car_0", "template": 1,' \
  '"dims_hwl": [1.52, 1.63, 3.88], "keypoints": {"windshield_top_l": [612, 171.5, 0.9],' \
  '"windshield_bottom_l": [611, 190, 1]}, "alpha": 0.3, "box2d": [580, 160, 700, 230], "score": 0.9}]}' \
  >"$build/fuzz/seeds/fuzz_refine_json/good.json"
seed fuzz_templates_json "$src/cad_models/templates.json" "$bad"/templates_*
mesh_seeds="$build/fuzz/seeds/fuzz_mesh"
mkdir -p "$mesh_seeds"
for f in "$src"/cad_models/templates/*.obj "$bad"/mesh_*; do
  case "$f" in *.ply) ext='\001' ;; *) ext='\000' ;; esac  # first byte: the extension
  { printf "$ext"; head -c 65536 "$f"; } >"$mesh_seeds/$(basename "$f")"
done
[ "$network" = ON ] && "$build/fuzz/fuzz_model_file" -write_seeds="$build/fuzz/seeds/fuzz_model_file" \
  >/dev/null 2>&1

status=0
printf '%-20s %12s %9s %10s %8s\n' harness executions seconds exec/s crashes
for h in "${harnesses[@]}"; do
  corpus="$build/fuzz/corpus/$h"; artifacts="$build/fuzz/artifacts/$h"
  mkdir -p "$corpus" "$artifacts"
  log="$build/fuzz/$h.log"
  before=$(ls "$artifacts" | wc -l)
  LSAN_OPTIONS="suppressions=$src/fuzz/lsan.supp${LSAN_OPTIONS:+:$LSAN_OPTIONS}" \
  "$build/fuzz/$h" -max_total_time="$seconds" -timeout=10 -rss_limit_mb="$([ "$h" = fuzz_model_file ] && echo 4096 || echo 2048)" \
    -max_len="$([ "$h" = fuzz_model_file ] && echo 1048576 || echo 65536)" \
    -print_final_stats=1 -artifact_prefix="$artifacts/" "$corpus" "$build/fuzz/seeds/$h" \
    >"$log" 2>&1
  rc=$?
  crashes=$(( $(ls "$artifacts" | wc -l) - before ))
  runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  secs=$(sed -n 's/^Done [0-9]* runs in \([0-9]*\) second.*/\1/p' "$log" | tail -1)
  [ -n "$secs" ] || secs=$(sed -n 's/^stat::.*//p' "$log" >/dev/null; echo "$seconds")
  printf '%-20s %12s %9s %10s %8s\n' "$h" "${runs:-?}" "$secs" \
    "$([ -n "$runs" ] && [ "$secs" -gt 0 ] && echo $((runs / secs)) || echo '?')" "$crashes"
  if [ $rc -ne 0 ] || [ "$crashes" -gt 0 ]; then
    status=1
    echo "  $h: exit $rc; see $log and $artifacts/" >&2
  fi
done
exit $status
