#!/usr/bin/env bash
# Secure against plain pn4d-serve in one run (docs/design/security.md,
# docs/performance.md): for 1024-point frames and for LiDAR-size frames,
# REPS rounds that each measure a plain service and then a secure one
# (scripts/pki.sh PKI, the default governance) under `pn4d loadgen`:
#   1. a capacity ramp (the highest rate with no drop and p99 under the
#      target), 8 streams of 1024 points, or 2 LiDAR streams;
#   2. half of that round's *plain* capacity, offered to both, for p50/p99
#      end to end at the same load.
# Prints one markdown table (median and range over the rounds, and the
# secure/plain ratios). Runs inside a private network namespace (re-executes
# itself under scripts/netns-exec.sh), on DDS domain 213.
#   scripts/perf-security.sh [BUILD_DIR] [OUT_DIR]
# Environment: REPS (3), STEP_S (4, seconds per loadgen step),
# P99_TARGET_MS (25; LIDAR_P99_TARGET_MS 100), FRAMES_PROTECTION (encrypt: pki.sh --frames-protection),
# SIZES ("1024 lidar"; one of them reruns that size into an OUT_DIR holding
# the other's results).
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/security-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve; do
  [ -x "$bin/$b" ] || { echo "perf-security.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 REPS="${REPS:-}" \
    STEP_S="${STEP_S:-}" P99_TARGET_MS="${P99_TARGET_MS:-}" LIDAR_P99_TARGET_MS="${LIDAR_P99_TARGET_MS:-}" \
    FRAMES_PROTECTION="${FRAMES_PROTECTION:-}" SIZES="${SIZES:-}" "$0" "$build" "$out"
fi
reps=${REPS:-3}; step_s=${STEP_S:-4}; target=${P99_TARGET_MS:-25}
domain=213
mkdir -p "$out"
log() { echo "== $*" >&2; }
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(hostname), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "command: scripts/perf-security.sh $build $out (REPS=$reps STEP_S=$step_s P99_TARGET_MS=$target)"
} >> "$out/machine.txt"
cat "$out/machine.txt" >&2
[ -d "$out/pki" ] || scripts/pki.sh "$out/pki" --frames-protection "${FRAMES_PROTECTION:-encrypt}" \
  pn4d-serve:service loadgen:robot+operator 2>/dev/null
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null

serve=""
start_serve() {  # start_serve plain|secure
  local sec=()
  [ "$1" = secure ] && sec=(--security "$out/pki")
  "$bin/pn4d-serve" -c config/serve.textproto -m "$out/small.pn4d" --offline-model "$out/small.pn4d" \
    --domain "$domain" --workers 2 --max-sessions 128 "${sec[@]}" --log-level warn \
    >> "$out/serve_$1.log" 2>&1 &
  serve=$!
  sleep 2
}
stop_serve() { kill -INT "$serve" 2>/dev/null || true; wait "$serve" 2>/dev/null || true; serve=""; }
trap 'stop_serve' EXIT
lg() {  # lg plain|secure ARGS...
  local mode=$1; shift
  local sec=()
  [ "$mode" = secure ] && sec=(--security "$out/pki" --identity loadgen)
  "$bin/pn4d" loadgen --domain "$domain" "${sec[@]}" "$@" || true
}
capacity() { python3 -c "import json; print(json.load(open('$1'))['capacity_fps'])"; }

for size in ${SIZES:-1024 lidar}; do
  if [ "$size" = 1024 ]; then
    shape=(--streams 8 --points 1024); ramp=(--ramp-start 10 --ramp-factor 1.5 --ramp-max 400)
    p99=$target
  else
    # A LiDAR frame takes ~10 ms to step on its own: its bound is looser.
    shape=(--streams 2 --lidar --pool-frames 16); ramp=(--ramp-start 1 --ramp-factor 1.5 --ramp-max 40)
    p99=${LIDAR_P99_TARGET_MS:-100}
  fi
  for r in $(seq 1 "$reps"); do
    for mode in plain secure; do
      log "$size, round $r, $mode: capacity ramp"
      start_serve "$mode"
      lg "$mode" "${shape[@]}" --ramp "${ramp[@]}" --p99-target-ms "$p99" --failures-to-stop 2 \
        --ramp-refine 2 --duration "$step_s" --stream-prefix "ramp-$mode-$r-" \
        --json "$out/${size}_${mode}_ramp_$r.json" > "$out/${size}_${mode}_ramp_$r.md"
      stop_serve
    done
    plain_cap=$(capacity "$out/${size}_plain_ramp_$r.json")
    n=${shape[1]}
    half=$(python3 -c "print(max($plain_cap, 2.0) / 2 / $n)")
    for mode in plain secure; do
      log "$size, round $r, $mode: half the plain capacity ($half Hz x $n streams)"
      start_serve "$mode"
      lg "$mode" "${shape[@]}" --rate "$half" --duration "$step_s" --stream-prefix "half-$mode-$r-" \
        --json "$out/${size}_${mode}_half_$r.json" > "$out/${size}_${mode}_half_$r.md"
      stop_serve
    done
  done
done
trap - EXIT
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"

python3 - "$out" "$reps" <<'PY' | tee "$out/summary.md"
import json, os, statistics, sys
out, reps = sys.argv[1], int(sys.argv[2])
def load(size, mode, kind, r):
    path = f"{out}/{size}_{mode}_{kind}_{r}.json"
    return json.load(open(path)) if os.path.exists(path) else None
def e2e(j, q):
    lat = j["steps"][-1]["latency"]
    return lat[next(k for k in lat if "end" in k)][f"{q}_ms"]
def fmt(v):
    if not v:
        return "-"
    return f"{statistics.median(v):.2f} [{min(v):.2f}, {max(v):.2f}] (n={len(v)})"
print(open(f"{out}/machine.txt").read())
print("| frames | figure | plain | secure | secure/plain |")
print("|---|---|---:|---:|---:|")
figures = {
    "capacity fps": ("ramp", lambda j: j["capacity_fps"]),
    "p50 e2e ms at half capacity": ("half", lambda j: e2e(j, "p50")),
    "p99 e2e ms at half capacity": ("half", lambda j: e2e(j, "p99")),
    "labelled/sent at half capacity": ("half", lambda j: j["steps"][-1]["labelled"] /
                                       max(1, j["steps"][-1]["sent"])),
}
for size, label in (("1024", "1024 points, 8 streams"), ("lidar", "LiDAR size, 2 streams")):
    for name, (kind, f) in figures.items():
        p, s, ratio = [], [], []
        for r in range(1, reps + 1):
            a, b = load(size, "plain", kind, r), load(size, "secure", kind, r)
            if a is not None: p.append(f(a))
            if b is not None: s.append(f(b))
            if a is not None and b is not None and f(a) > 0: ratio.append(f(b) / f(a))
        print(f"| {label} | {name} | {fmt(p)} | {fmt(s)} | {fmt(ratio)} |")
print(f"\nmedian [min, max] (n = rounds with a result) over {reps} rounds; ratios per round "
      "where both ran, then their median and range. A missing round: its loadgen failed "
      "(its .md says why).")
PY
