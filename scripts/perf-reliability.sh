#!/usr/bin/env bash
# The reliable labels writer's timing (docs/topics.md, "Reliability
# timing"), measured against Fast DDS's own in the same run: for each of
# RUNS runs, each precision in PRECISIONS and each load in LOADS
# (STREAMSxHZ), a fresh pn4d-serve (2 workers, unbatched, a random `small`)
# per QoS in QOS ("nack0": labels_qos.nack_suppression_us 0, Fast DDS's
# default; "pn4d": config/serve.textproto as it is, 5000 us; "shm": that on
# the pn4d_shm profile, the load generator too), the order of the QoS
# reversed every other run, under `pn4d loadgen` for STEP_S seconds.
# Over a window from 4 s to STEP_S - 2 s it reads from /proc:
#   - the context switches of every pn4d-serve thread, voluntary (a wait)
#     and involuntary (preempted), per labelled frame;
#   - the CPU time (utime + stime) of pn4d-serve and of the load generator
#     per labelled frame;
#   - the UDP datagrams the namespace received per labelled frame
#     (/proc/net/snmp): which transport the frames took;
# and from the runs: the label write's own time (pn4d-serve's log at stop),
# the end-to-end p50 and p99 and the labelled frames/s (loadgen JSON).
# Ends with the medians and ranges over the runs, and the same-run ratios
# pn4d / nack0. Runs inside a private network namespace. From the
# repository root:
#   scripts/perf-reliability.sh [BUILD_DIR] [OUT_DIR]
# Environment: RUNS (3), PRECISIONS ("bf16 fp32"), LOADS ("64x10 64x20"),
# QOS ("nack0 pn4d"), STEP_S (12).
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/reliability-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve; do
  [ -x "$bin/$b" ] || { echo "perf-reliability.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 RUNS="${RUNS:-}" \
    PRECISIONS="${PRECISIONS:-}" LOADS="${LOADS:-}" QOS="${QOS:-}" STEP_S="${STEP_S:-}" \
    "$0" "$build" "$out"
fi
source scripts/lib/serve-qos.bash
runs=${RUNS:-3}
read -r -a precisions <<< "${PRECISIONS:-bf16 fp32}"
read -r -a loads <<< "${LOADS:-64x10 64x20}"
read -r -a qoses <<< "${QOS:-nack0 pn4d}"
step_s=${STEP_S:-12}
(( step_s >= 8 )) || { echo "perf-reliability.sh: STEP_S must be at least 8" >&2; exit 2; }
window_s=$(( step_s - 6 ))
domain=$(( 160 + $$ % 30 ))
mkdir -p "$out"
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
} > "$out/machine.txt"
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
for q in "${qoses[@]}"; do serve_config_for_qos "$q" "$out/serve_$q.textproto" || exit 2; done
# Sums over the threads of process $1: "voluntary involuntary".
switches() {
  cat /proc/"$1"/task/*/status 2>/dev/null |
    awk '/^voluntary_ctxt_switches/ {v += $2} /^nonvoluntary_ctxt_switches/ {n += $2} END {print v, n}'
}
cpu_ticks() { awk '{print $14 + $15}' /proc/"$1"/stat; }
udp_in() { awk '/^Udp:/ {n++; if (n == 2) print $2}' /proc/net/snmp; }
serve=
lg=
trap '[ -n "$lg" ] && kill $lg 2>/dev/null; [ -n "$serve" ] && kill -INT $serve 2>/dev/null; wait 2>/dev/null || true' EXIT
for run in $(seq 1 "$runs"); do
  order=("${qoses[@]}")
  if (( run % 2 == 0 )); then order=($(printf '%s\n' "${qoses[@]}" | tac)); fi
  dir="$out/run$run"
  mkdir -p "$dir"
  for p in "${precisions[@]}"; do
    for l in "${loads[@]}"; do
      for q in "${order[@]}"; do
        key="${p}_${l}_$q"
        echo "== run $run, $p, $l, $q" >&2
        "$bin/pn4d-serve" -c "$out/serve_$q.textproto" -m "$out/small.pn4d" --domain "$domain" \
          --workers 2 --max-batch 1 --precision "$p" --log-level info > "$dir/serve_$key.log" 2>&1 &
        serve=$!
        sleep 2
        mapfile -t client_args < <(serve_qos_client_args "$q")
        "$bin/pn4d" loadgen --domain "$domain" "${client_args[@]}" --streams "${l%x*}" --rate "${l#*x}" \
          --duration "$step_s" --stream-prefix "q$run-$key-" --json "$dir/load_$key.json" \
          > "$dir/load_$key.md" 2>/dev/null &
        lg=$!
        sleep 4
        read -r v0 n0 <<< "$(switches $serve)"
        s0=$(cpu_ticks $serve)
        l0=$(cpu_ticks $lg)
        u0=$(udp_in)
        t0=$(date +%s.%N)
        sleep "$window_s"
        read -r v1 n1 <<< "$(switches $serve)"
        s1=$(cpu_ticks $serve)
        l1=$(cpu_ticks $lg)
        u1=$(udp_in)
        t1=$(date +%s.%N)
        echo "$t0 $t1 $v0 $v1 $n0 $n1 $s0 $s1 $l0 $l1 $(getconf CLK_TCK) $u0 $u1" > "$dir/proc_$key.txt"
        wait $lg || true
        lg=
        kill -INT $serve
        wait $serve || true
        serve=
      done
    done
  done
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"
python3 - "$out" "$runs" "${precisions[*]}" "${loads[*]}" "${qoses[*]}" <<'EOF' | tee "$out/summary.md"
import json, os, re, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
precisions, loads, qoses = sys.argv[3].split(), sys.argv[4].split(), sys.argv[5].split()
write_re = re.compile(r"labels writer: (\d+) writes, .* the writes took ([\d.]+) ms in all")
def load(r, key):
    d = os.path.join(out, "run%d" % r)
    try:
        t0, t1, v0, v1, n0, n1, s0, s1, l0, l1, hz, u0, u1 = map(float, open(os.path.join(d, "proc_%s.txt" % key)).read().split())
        step = json.load(open(os.path.join(d, "load_%s.json" % key)))["steps"][0]
    except (OSError, ValueError, KeyError, IndexError):
        return None
    m = write_re.search(open(os.path.join(d, "serve_%s.log" % key)).read())
    frames = step["labelled_fps"] * (t1 - t0)
    if frames <= 0:
        return None
    return {
        "fps": step["labelled_fps"],
        "vol": (v1 - v0) / frames, "invol": (n1 - n0) / frames,
        "serve_ms": 1000.0 * (s1 - s0) / hz / frames, "lg_ms": 1000.0 * (l1 - l0) / hz / frames,
        "udp": (u1 - u0) / frames,
        "write_us": 1000.0 * float(m.group(2)) / int(m.group(1)) if m and int(m.group(1)) else None,
        "p50": step["latency"]["end_to_end"]["p50_ms"], "p99": step["latency"]["end_to_end"]["p99_ms"],
        "lost": step["lost"],
        "dropped": step["dropped_queue_full"] + step["dropped_duplicate"] + step["dropped_shutdown"],
    }
def mr(v, fmt="%.3g"):
    v = [x for x in v if x is not None]
    if not v:
        return "n/a"
    return (fmt + " (" + fmt + "–" + fmt + ")") % (statistics.median(v), min(v), max(v))
fields = [("fps", "labelled fps", "%.0f"), ("vol", "waits / frame", "%.2f"),
          ("invol", "preemptions / frame", "%.2f"), ("serve_ms", "pn4d-serve CPU ms / frame", "%.3f"),
          ("lg_ms", "loadgen CPU ms / frame", "%.3f"), ("udp", "UDP datagrams in / frame", "%.2f"),
          ("write_us", "label write us", "%.1f"),
          ("p50", "e2e p50 ms", "%.2f"), ("p99", "e2e p99 ms", "%.2f")]
print("Medians (min–max) over %d runs; context switches summed over pn4d-serve's threads.\n" % runs)
print("| precision | load | QoS | " + " | ".join(f[1] for f in fields) + " | dropped, lost |")
print("|---|---|---|" + "---:|" * (len(fields) + 1))
for p in precisions:
    for l in loads:
        for q in qoses:
            rows = [load(r, "%s_%s_%s" % (p, l, q)) for r in range(1, runs + 1)]
            rows = [x for x in rows if x]
            cells = [mr([x[k] for x in rows], f) for k, _, f in fields]
            dl = "%d, %d" % (sum(x["dropped"] for x in rows), sum(x["lost"] for x in rows))
            print("| %s | %s | %s | %s | %s |" % (p, l, q, " | ".join(cells), dl))
if len(qoses) == 2:
    base, new = qoses
    print("\nSame-run ratios, %s / %s, median (min–max):\n" % (new, base))
    keys = ["vol", "invol", "serve_ms", "lg_ms", "write_us", "p99"]
    print("| precision | load | " + " | ".join(k for k in keys) + " |")
    print("|---|---|" + "---:|" * len(keys))
    for p in precisions:
        for l in loads:
            ratios = {k: [] for k in keys}
            for r in range(1, runs + 1):
                a, b = load(r, "%s_%s_%s" % (p, l, new)), load(r, "%s_%s_%s" % (p, l, base))
                if not a or not b:
                    continue
                for k in keys:
                    if a[k] is not None and b[k]:
                        ratios[k].append(a[k] / b[k])
            print("| %s | %s | %s |" % (p, l, " | ".join(mr(ratios[k], "%.2f") for k in keys)))
EOF
