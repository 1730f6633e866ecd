#!/usr/bin/env bash
# Which transport a same-host client's frames take, and what it costs: for
# each of RUNS runs and each participant profile in PROFILES (both sides:
# pn4d-serve's dds_participant_profile and loadgen's --dds-profile; order
# reversed every other run), a fresh pn4d-serve (2 workers, unbatched, a
# random `small`, PRECISION) under `pn4d loadgen` at LOAD (STREAMSxHZ) for
# 12 s. Over 6 s from /proc: pn4d-serve's and loadgen's CPU per labelled
# frame, and the UDP datagrams this namespace received per frame
# (/proc/net/snmp); from loadgen's JSON the e2e p99 and lost. Ends with the
# median (min-max) per profile. Runs inside a private network namespace
# (re-executes itself under scripts/netns-exec.sh). From the repository root:
#   scripts/perf-transport.sh [BUILD_DIR] [OUT_DIR]
# Environment: RUNS (3), PROFILES ("pn4d_default pn4d_shm"), LOAD (64x10),
# PRECISION (bf16).
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/transport-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve; do
  [ -x "$bin/$b" ] || { echo "perf-transport.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 RUNS="${RUNS:-}" PROFILES="${PROFILES:-}" \
    LOAD="${LOAD:-}" PRECISION="${PRECISION:-}" "$0" "$build" "$out"
fi
runs=${RUNS:-3}
read -r -a profiles <<< "${PROFILES:-pn4d_default pn4d_shm}"
load=${LOAD:-64x10}
precision=${PRECISION:-bf16}
mkdir -p "$out"
echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), load average $(cut -d' ' -f1-3 /proc/loadavg)" > "$out/machine.txt"
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
udp_in() { awk '/^Udp:/ {n++; if (n == 2) print $2}' /proc/net/snmp; }
ticks() { awk '{print $14 + $15}' /proc/"$1"/stat; }
serve=
lg=
trap '[ -n "$lg" ] && kill $lg 2>/dev/null; [ -n "$serve" ] && kill -INT $serve 2>/dev/null; wait 2>/dev/null || true' EXIT
for run in $(seq 1 "$runs"); do
  order=("${profiles[@]}")
  if (( run % 2 == 0 )); then order=($(printf '%s\n' "${profiles[@]}" | tac)); fi
  for p in "${order[@]}"; do
    key="run${run}_$p"
    sed "s/^dds_participant_profile: .*/dds_participant_profile: \"$p\"/" config/serve.textproto > "$out/serve_$p.textproto"
    "$bin/pn4d-serve" -c "$out/serve_$p.textproto" -m "$out/small.pn4d" --domain 77 --workers 2 \
      --max-batch 1 --precision "$precision" > "$out/serve_$key.log" 2>&1 &
    serve=$!
    sleep 2
    "$bin/pn4d" loadgen --domain 77 --dds-profiles config/dds/pn4d_profiles.xml --dds-profile "$p" \
      --streams "${load%x*}" --rate "${load#*x}" --duration 12 --stream-prefix "$key-" \
      --json "$out/load_$key.json" > /dev/null 2>&1 &
    lg=$!
    sleep 4
    echo "$(ticks $serve) $(ticks $lg) $(udp_in) $(date +%s.%N)" > "$out/proc_$key.txt"
    sleep 6
    echo "$(ticks $serve) $(ticks $lg) $(udp_in) $(date +%s.%N)" >> "$out/proc_$key.txt"
    wait $lg || true
    lg=
    kill -INT $serve
    wait $serve || true
    serve=
  done
done
python3 - "$out" "$runs" "${profiles[*]}" "$(getconf CLK_TCK)" "$load" "$precision" <<'PY' | tee "$out/summary.md"
import json, os, statistics, sys
out, runs, profiles, hz, load, precision = sys.argv[1], int(sys.argv[2]), sys.argv[3].split(), float(sys.argv[4]), sys.argv[5], sys.argv[6]
def mr(v, f):
    return (f + " (" + f + "–" + f + ")") % (statistics.median(v), min(v), max(v))
print("%s, %s; median (min–max) of %d runs.\n" % (precision, load, runs))
print("| profile | labelled fps | pn4d-serve CPU ms / frame | loadgen CPU ms / frame | UDP datagrams in / frame | e2e p99 ms | lost |")
print("|---|---:|---:|---:|---:|---:|---:|")
for p in profiles:
    rows = []
    for r in range(1, runs + 1):
        key = "run%d_%s" % (r, p)
        (s0, l0, u0, t0), (s1, l1, u1, t1) = [list(map(float, l.split())) for l in open(os.path.join(out, "proc_%s.txt" % key))]
        st = json.load(open(os.path.join(out, "load_%s.json" % key)))["steps"][0]
        n = st["labelled_fps"] * (t1 - t0)
        rows.append((st["labelled_fps"], 1000 * (s1 - s0) / hz / n, 1000 * (l1 - l0) / hz / n, (u1 - u0) / n,
                     st["latency"]["end_to_end"]["p99_ms"], st["lost"]))
    c = list(zip(*rows))
    print("| %s | %s | %s | %s | %s | %s | %d |" % (p, mr(c[0], "%.0f"), mr(c[1], "%.3f"), mr(c[2], "%.3f"),
          mr(c[3], "%.2f"), mr(c[4], "%.2f"), max(c[5])))
PY
