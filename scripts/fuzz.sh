#!/usr/bin/env bash
# Builds the libFuzzer harnesses (tests/fuzz; clang, ASan + UBSan) into
# build-fuzz/ and runs each for SECONDS (default 60) on a corpus seeded from
# the tests' writers and the checked-in configs, then prints one markdown
# table: executions, coverage (libFuzzer's cov and ft counts), corpus size
# and the outcome. Exits non-zero if any harness crashed, leaked, ran out of
# memory or timed out; the reproducer is kept in build-fuzz/fuzz-artifacts/.
#
# Usage: scripts/fuzz.sh [SECONDS] [HARNESS...]
#   PN4D_FUZZ_BUILD_DIR  build directory (build-fuzz)
#   PN4D_FUZZ_RSS_MB     libFuzzer -rss_limit_mb and -malloc_limit_mb (2048)
#   PN4D_JOBS            build parallelism (nproc)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds="${1:-60}"
shift || true
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || [ "$seconds" -lt 1 ]; then
  echo "fuzz.sh: SECONDS must be a positive integer, got '$seconds'" >&2
  exit 2
fi
all=(fuzz_pointcloud2 fuzz_point_frame fuzz_batch_request fuzz_model_file fuzz_model_config
  fuzz_serve_config fuzz_train_config fuzz_hoi4d_h5 fuzz_recording fuzz_stamps)
harnesses=("$@")
if [ ${#harnesses[@]} -eq 0 ]; then harnesses=("${all[@]}"); fi
for h in "${harnesses[@]}"; do
  if ! printf '%s\n' "${all[@]}" | grep -qx "$h"; then
    echo "fuzz.sh: unknown harness '$h', expected one of: ${all[*]}" >&2
    exit 2
  fi
done

build="${PN4D_FUZZ_BUILD_DIR:-$root/build-fuzz}"
rss="${PN4D_FUZZ_RSS_MB:-2048}"
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache); fi
t_start=$(date +%s)
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DPN4D_FUZZ=ON -DPN4D_BUILD_TRAIN=OFF -DPN4D_NATIVE=OFF -DPN4D_WERROR=ON "${launcher[@]}" >/dev/null
cmake --build "$build" -j "${PN4D_JOBS:-$(nproc)}" --target pn4d_fuzzers
build_s=$(($(date +%s) - t_start))

work="$build/fuzz-work"
artifacts="$build/fuzz-artifacts"
rm -rf "$work/seeds"
mkdir -p "$work" "$artifacts"
"$build/fuzz/pn4d-fuzz-seeds" "$work/seeds"
mkdir -p "$work/seeds/fuzz_model_config" "$work/seeds/fuzz_serve_config" "$work/seeds/fuzz_train_config"
cp "$root"/config/models/*.textproto "$work/seeds/fuzz_model_config/"
cp "$root"/config/serve.textproto "$work/seeds/fuzz_serve_config/"
cp "$root"/config/train/*.textproto "$root"/tests/train/data/*.textproto "$work/seeds/fuzz_train_config/"

echo
echo "| harness | seconds | executions | exec/s | cov | ft | corpus | result |"
echo "|---|---:|---:|---:|---:|---:|---:|---|"
failed=0
for h in "${harnesses[@]}"; do
  corpus="$work/corpus/$h"
  mkdir -p "$corpus"
  log="$work/$h.log"
  # libhdf5 leaks on some corrupt files (LeakSanitizer, a calloc inside
  # libhdf5_serial with no pn4d frame: docs/design/hostile-input.md, not
  # fixed); that harness runs without leak checks, every other with them.
  leaks=1
  if [ "$h" = fuzz_hoi4d_h5 ]; then leaks=0; fi
  set +e
  "$build/fuzz/$h" "$corpus" "$work/seeds/$h" -max_total_time="$seconds" \
    -rss_limit_mb="$rss" -malloc_limit_mb="$rss" -timeout=10 -print_final_stats=1 \
    -detect_leaks=$leaks -artifact_prefix="$artifacts/$h-" >"$log" 2>&1
  rc=$?
  set -e
  # The last status line: "#N  DONE  cov: C ft: F corp: K/..." (or the last
  # pulse/new line before a crash).
  last=$(grep -E '^#[0-9]+' "$log" | tail -1 || true)
  runs=$(grep -oE 'stat::number_of_executed_units: [0-9]+' "$log" | grep -oE '[0-9]+$' || true)
  [ -n "$runs" ] || runs=$(echo "$last" | grep -oE '^#[0-9]+' | tr -d '#')
  cov=$(echo "$last" | grep -oE 'cov: [0-9]+' | grep -oE '[0-9]+' || echo "?")
  ft=$(echo "$last" | grep -oE 'ft: [0-9]+' | grep -oE '[0-9]+' || echo "?")
  corp=$(echo "$last" | grep -oE 'corp: [0-9]+' | grep -oE '[0-9]+' || echo "?")
  rate=$(( ${runs:-0} / seconds ))
  if [ $rc -eq 0 ]; then
    result="ok"
    [ $leaks -eq 1 ] || result="ok (leaks not checked)"
  else
    result="FAILED (rc $rc): $(grep -m1 -oE 'ERROR: [A-Za-z]+: [^ ]+( [^ ]+)?|==[0-9]+== ERROR: [^:]+: [a-z-]+|SUMMARY: [^ ]+ [^ ]+' "$log" | head -1), log $log"
    failed=1
  fi
  echo "| $h | $seconds | ${runs:-?} | $rate | $cov | $ft | $corp | $result |"
done
echo
echo "fuzz.sh: build (configure + harnesses) ${build_s} s, seeds and runs $(($(date +%s) - t_start - build_s)) s;" \
  "load average $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores"
exit $failed
