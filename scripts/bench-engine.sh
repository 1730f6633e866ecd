#!/usr/bin/env bash
# Builds (Release, -march=native) and runs the engine benchmark: every case
# 5 times, reporting medians and the ratio to the same run's SGEMM. Prints
# Google Benchmark's table, then one markdown table for docs/performance.md.
# Extra arguments go to pn4d-bench-engine (e.g. --benchmark_filter=small).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/build.sh" -DPN4D_NATIVE=ON >/dev/null
bin="${PN4D_BUILD_DIR:-$root/build}/bin"
echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; date: $(date -u +%F)"
exec "$bin/pn4d-bench-engine" --benchmark_repetitions=5 --benchmark_min_time=0.5 \
  --benchmark_report_aggregates_only=true --benchmark_color=false "$@"
