#!/usr/bin/env bash
# The service overhead at half capacity in fp32 and in bf16
# (docs/performance.md, "Reduced precision"), measured as the service
# record defines it: loadgen's `non_compute` p99 (end-to-end minus the
# engine step) minus the raw Fast DDS round trip p50 of a 1024-point frame
# (pn4d-bench-dds). For each of RUNS runs, in the order fp32, bf16 (reversed
# every other run): a fresh pn4d-serve (2 workers, unbatched) on a random
# `small` model, 8 streams at half of that precision's capacity for STEP_S
# seconds; then the DDS round trip once per run.
# Half capacity comes from the environment (frames/s, the 64-stream
# capacities of scripts/perf-batching.sh halved): HALF_FPS_FP32 (504),
# HALF_FPS_BF16 (833).
# Runs inside a private network namespace (re-executes itself under
# scripts/netns-exec.sh). From the repository root:
#   scripts/perf-overhead.sh [BUILD_DIR] [OUT_DIR]
# Environment: RUNS (3), STEP_S (10), LOADGEN_NICE (0: the load generator's
# niceness), CLIENTS ("shared fifo"): how the load generator is scheduled,
# each in every run:
#   shared  at its niceness, on the cores the service's workers keep busy:
#           a label's delivery waits until the scheduler gives the client a
#           core, up to a worker's time slice;
#   fifo    SCHED_FIFO (chrt -f 10): the client gets a core the moment a
#           label arrives, as a subscriber on its own machine would, and as
#           the DDS round-trip baseline's two idle processes do.
# QOS ("pn4d"): "pn4d" runs config/serve.textproto as it is; "nackN" sets
# labels_qos.nack_suppression_us to N (docs/topics.md, "Reliability
# timing"); "shm" puts pn4d-serve and the load generator on the pn4d_shm
# profile (docs/performance.md, "Transport"); each in every run, their
# order reversed every other run.
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/overhead-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve pn4d-bench-dds; do
  [ -x "$bin/$b" ] || { echo "perf-overhead.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 RUNS="${RUNS:-}" \
    STEP_S="${STEP_S:-}" LOADGEN_NICE="${LOADGEN_NICE:-}" CLIENTS="${CLIENTS:-}" QOS="${QOS:-}" HALF_FPS_FP32="${HALF_FPS_FP32:-}" HALF_FPS_BF16="${HALF_FPS_BF16:-}" \
    "$0" "$build" "$out"
fi
source scripts/lib/serve-qos.bash
runs=${RUNS:-3}
step_s=${STEP_S:-10}
read -r -a clients <<< "${CLIENTS:-shared fifo}"
read -r -a qoses <<< "${QOS:-pn4d}"
declare -A half=([fp32]=${HALF_FPS_FP32:-504} [bf16]=${HALF_FPS_BF16:-833})
domain=$(( 120 + $$ % 30 ))
mkdir -p "$out"
{
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "loadgen niceness: ${LOADGEN_NICE:-0}"
  echo "clients: ${clients[*]}"
} > "$out/machine.txt"
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
for q in "${qoses[@]}"; do serve_config_for_qos "$q" "$out/serve_$q.textproto" || exit 2; done
serve=
trap '[ -n "$serve" ] && kill -INT $serve 2>/dev/null; wait 2>/dev/null || true' EXIT
for run in $(seq 1 "$runs"); do
  order=(fp32 bf16)
  if (( run % 2 == 0 )); then order=(bf16 fp32); fi
  dir="$out/run$run"
  mkdir -p "$dir"
  for p in "${order[@]}"; do
    qorder=("${qoses[@]}")
    if (( run % 2 == 0 )); then qorder=($(printf '%s\n' "${qoses[@]}" | tac)); fi
    for q in "${qorder[@]}"; do
    for c in "${clients[@]}"; do
      case $c in
        shared) sched=() ;;
        fifo) sched=(chrt -f 10) ;;
        *) echo "perf-overhead.sh: CLIENTS: '$c' is neither shared nor fifo" >&2; exit 2 ;;
      esac
      key=$p; [ "$c" = shared ] || key=$key-$c; [ "$q" = pn4d ] || key=$key-$q
      echo "== run $run, $p, $c client, QoS $q: 8 streams at ${half[$p]} frames/s" >&2
      "$bin/pn4d-serve" -c "$out/serve_$q.textproto" -m "$out/small.pn4d" --domain "$domain" \
        --workers 2 --max-batch 1 --precision "$p" --log-level warn > "$dir/serve_$key.log" 2>&1 &
      serve=$!
      rate=$(python3 -c "print(${half[$p]} / 8)")
      mapfile -t client_args < <(serve_qos_client_args "$q")
      "${sched[@]}" nice -n "${LOADGEN_NICE:-0}" "$bin/pn4d" loadgen --domain "$domain" "${client_args[@]}" --streams 8 --rate "$rate" \
        --duration "$step_s" --stream-prefix "o$run-$key-" --json "$dir/half_$key.json" > "$dir/half_$key.md" 2>/dev/null || true
      kill -INT $serve; wait $serve || true; serve=
    done
    done
  done
  "$bin/pn4d-bench-dds" --points 1024 --reps 2000 --domain "$domain" \
    --json "$dir/dds.json" > "$dir/dds.md" 2>/dev/null || true
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"
python3 - "$out" "$runs" "${clients[*]}" "${qoses[*]}" <<'EOF' | tee "$out/summary.md"
import json, os, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
keys = [p + ("" if c == "shared" else "-" + c) + ("" if q == "pn4d" else "-" + q)
        for p in ("fp32", "bf16") for q in sys.argv[4].split() for c in sys.argv[3].split()]
def load(p):
    try:
        return json.load(open(p))
    except (OSError, ValueError):
        return None
parts = ("transport_in", "queue_wait", "publish", "return_path")
print("| precision, client | run | offered fps | labelled fps | non_compute p99 ms | return_path p99 ms | DDS round trip p50 ms | overhead p99 ms | slowest 1%: frames whose largest part is " + " / ".join(parts) + " | dropped | lost |")
print("|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|")
over = {k: [] for k in keys}
for p in keys:
    for r in range(1, runs + 1):
        h = load(os.path.join(out, "run%d" % r, "half_%s.json" % p))
        d = load(os.path.join(out, "run%d" % r, "dds.json"))
        if not h or not h.get("steps") or not d:
            print("| %s | %d | n/a |" % (p, r))
            continue
        s = h["steps"][0]
        nc = s["latency"]["non_compute"]["p99_ms"]
        rt = d["rtt_p50_ms"]
        over[p].append(nc - rt)
        dropped = s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"]
        tail = s.get("tail", {})
        largest = " / ".join(str(tail.get(x + "_largest", "?")) for x in parts)
        print("| %s | %d | %.0f | %.0f | %.3f | %.3f | %.3f | %.3f | %s | %d | %d |" % (
            p, r, s["offered_fps"], s["labelled_fps"], nc, s["latency"]["return_path"]["p99_ms"],
            rt, nc - rt, largest, dropped, s["lost"]))
for p, v in over.items():
    if v:
        print("\n%s: overhead p99 median %.3f ms (%.3f–%.3f)" % (p, statistics.median(v), min(v), max(v)))
EOF
