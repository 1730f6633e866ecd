#!/usr/bin/env bash
# Does the one labels writer serialise the workers? (issue 21, "Publishing";
# docs/performance.md.) pn4d-serve's workers write every label through one
# DataWriter, behind one mutex (service/instance_releaser.h). The service
# counts, for each label, whether its write found that mutex held and how
# long it waited, and how long the writes took; it logs the totals when it
# stops ("labels writer: ..."). For each of RUNS runs and each configuration
# in CONFIGS (max_batch and precision: "1fp32" is the unbatched fp32
# default), at each load in LOADS (streams x Hz), a fresh pn4d-serve
# (2 workers, a random `small` model) under `pn4d loadgen` for STEP_S
# seconds. The order of the configurations is reversed every other run.
# The summary gives, per configuration and load, the median (min-max) over
# the runs of: the share of writes that waited, the wait per labelled frame,
# that wait as a share of the two workers' time, and the write's own time.
# Runs inside a private network namespace (re-executes itself under
# scripts/netns-exec.sh). From the repository root:
#   scripts/perf-publish.sh [BUILD_DIR] [OUT_DIR]
# Environment: RUNS (3), STEP_S (10), CONFIGS ("1fp32 8fp32 1bf16 8bf16"),
# LOADS ("64x10 64x14 64x24": 64 x 10 Hz, and near the fp32 and bf16
# 64-stream capacities of docs/performance.md).
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/publish-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve; do
  [ -x "$bin/$b" ] || { echo "perf-publish.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 RUNS="${RUNS:-}" \
    STEP_S="${STEP_S:-}" CONFIGS="${CONFIGS:-}" LOADS="${LOADS:-}" "$0" "$build" "$out"
fi
runs=${RUNS:-3}
step_s=${STEP_S:-10}
read -r -a configs <<< "${CONFIGS:-1fp32 8fp32 1bf16 8bf16}"
read -r -a loads <<< "${LOADS:-64x10 64x14 64x24}"
domain=$(( 150 + $$ % 30 ))
mkdir -p "$out"
echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)" > "$out/machine.txt"
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
serve=
trap '[ -n "$serve" ] && kill -INT $serve 2>/dev/null; wait 2>/dev/null || true' EXIT
for run in $(seq 1 "$runs"); do
  order=("${configs[@]}")
  if (( run % 2 == 0 )); then
    order=()
    for (( i=${#configs[@]}-1; i>=0; i-- )); do order+=("${configs[$i]}"); done
  fi
  dir="$out/run$run"
  mkdir -p "$dir"
  for c in "${order[@]}"; do
    batch=${c%%[a-z]*}
    precision=${c#"$batch"}
    for l in "${loads[@]}"; do
      streams=${l%x*}
      hz=${l#*x}
      echo "== run $run, $c, $streams streams x $hz Hz" >&2
      "$bin/pn4d-serve" -c config/serve.textproto -m "$out/small.pn4d" --domain "$domain" \
        --workers 2 --max-batch "$batch" --precision "$precision" --log-level info \
        > "$dir/serve_${c}_$l.log" 2>&1 &
      serve=$!
      "$bin/pn4d" loadgen --domain "$domain" --streams "$streams" --rate "$hz" --duration "$step_s" \
        --stream-prefix "p$run-$c-$l-" --json "$dir/load_${c}_$l.json" > "$dir/load_${c}_$l.md" 2>/dev/null || true
      kill -INT $serve; wait $serve || true; serve=
    done
  done
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"
python3 - "$out" "$runs" "$step_s" "${configs[*]}" "${loads[*]}" <<'EOF' | tee "$out/summary.md"
import json, os, re, statistics, sys
out, runs, step_s = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
configs, loads = sys.argv[4].split(), sys.argv[5].split()
line = re.compile(r"labels writer: (\d+) writes, (\d+) \([\d.]+%\) waited for the write lock, "
                  r"([\d.]+) ms in all \(longest ([\d.]+) ms\); the writes took ([\d.]+) ms")
def med(v):
    return "%s (%s–%s)" % tuple(fmt(x) for x in (statistics.median(v), min(v), max(v))) if v else "n/a"
def fmt(x):
    return "%.3g" % x
print("| configuration | load | labelled fps | writes that waited, % | wait per frame, us | wait, % of 2 workers' time | longest wait, ms | write, us each |")
print("|---|---|---:|---:|---:|---:|---:|---:|")
for c in configs:
    for l in loads:
        fps, share, per, frac, longest, write = [], [], [], [], [], []
        for r in range(1, runs + 1):
            d = os.path.join(out, "run%d" % r)
            try:
                m = line.search(open(os.path.join(d, "serve_%s_%s.log" % (c, l))).read())
                s = json.load(open(os.path.join(d, "load_%s_%s.json" % (c, l))))["steps"][0]
            except (OSError, ValueError, KeyError, IndexError):
                m = None
            if not m:
                continue
            writes, waited = int(m.group(1)), int(m.group(2))
            wait_ms, long_ms, write_ms = float(m.group(3)), float(m.group(4)), float(m.group(5))
            if writes == 0:
                continue
            fps.append(s["labelled_fps"])
            share.append(100.0 * waited / writes)
            per.append(1000.0 * wait_ms / writes)
            frac.append(100.0 * wait_ms / (2 * 1000.0 * step_s))
            longest.append(long_ms)
            write.append(1000.0 * write_ms / writes)
        print("| %s | %s | %s | %s | %s | %s | %s | %s |" % (c, l, med(fps), med(share), med(per),
                                                         med(frac), med(longest), med(write)))
EOF
