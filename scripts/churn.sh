#!/usr/bin/env bash
# Stream churn (issue 19 item 7, docs/performance.md "Stream churn"):
# pn4d-serve (a real process, `small` preset, idle_timeout_ms IDLE_MS)
# inside a private network namespace sees TOTAL distinct streams, WAVE at a
# time: each wave is one `pn4d loadgen` run (a participant of its own, as a
# robot that comes and goes) of WAVE new stream ids sending RATE Hz for
# WAVE_S seconds, then silent, so that the idle scan ends every one of them
# while the next waves run. Warm-up waves first pay the one-time costs:
# allocator arenas, DDS endpoints, and DDS's per-instance caches, which
# fill up to their bound (the service's endpoints track
# max(1024, 4 x max_sessions) instances, here 1,664) and are then reused;
# so the warm-up runs that many streams and one wave more, and the RSS
# once its streams are ended is the baseline. Checks, from /metrics and
# VmRSS:
#   - session count back to 0 after the last wave (pn4d_sessions_active),
#     and every stream ended by the idle scan exactly once
#     (pn4d_sessions_evicted_total = TOTAL + the warm-up's streams);
#   - RSS at the end within RSS_BOUND_PCT (5) of the baseline;
#   - every frame accounted for in every wave (loadgen: lost 0) and
#     every stream labelled;
#   - a clean exit on SIGTERM.
# Prints one markdown table; the RSS curve (rss.tsv), the per-wave rows
# (waves.tsv), the loadgen reports and the service log stay in OUT_DIR.
# Re-executes itself under scripts/netns-exec.sh.
#   scripts/churn.sh BUILD_DIR [OUT_DIR]
# Environment: TOTAL (10000) streams, WAVE (200) streams per loadgen run,
# RATE (2 Hz) x WAVE_S (1.5 s) of POINTS (256) points, IDLE_MS (1000),
# WORKERS (2), RSS_BOUND_PCT (5), DOMAIN (215), METRICS_PORT (9471),
# PROFILE (pn4d_default: UDP and shared memory; pn4d_udp: UDP only),
# WATCHER (1: a `pn4d monitor` label subscriber stays for the whole run),
# LOG_LEVEL (info: the service log ends with the count of label instances
# released).
set -euo pipefail
usage() {
  echo "usage: churn.sh BUILD_DIR [OUT_DIR]   (BUILD_DIR holding bin/pn4d, bin/pn4d-serve)" >&2
  exit 2
}
[ $# -ge 1 ] && [ $# -le 2 ] || usage
build=$1
out=${2:-$build/perf-results/churn-$(date -u +%Y%m%dT%H%M%SZ)}
for b in bin/pn4d bin/pn4d-serve; do
  [ -x "$build/$b" ] || { echo "churn.sh: $build/$b not built (ninja -C $build pn4d pn4d-serve)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 TOTAL="${TOTAL:-}" WAVE="${WAVE:-}" \
    RATE="${RATE:-}" WAVE_S="${WAVE_S:-}" POINTS="${POINTS:-}" IDLE_MS="${IDLE_MS:-}" \
    WORKERS="${WORKERS:-}" RSS_BOUND_PCT="${RSS_BOUND_PCT:-}" DOMAIN="${DOMAIN:-}" \
    METRICS_PORT="${METRICS_PORT:-}" WATCHER="${WATCHER:-}" PROFILE="${PROFILE:-}" \
    LOG_LEVEL="${LOG_LEVEL:-}" "$0" "$@"
fi
total=${TOTAL:-10000} wave=${WAVE:-200} rate=${RATE:-2} wave_s=${WAVE_S:-1.5}
points=${POINTS:-256} idle_ms=${IDLE_MS:-1000} workers=${WORKERS:-2}
rss_bound=${RSS_BOUND_PCT:-5} domain=${DOMAIN:-215} port=${METRICS_PORT:-9471}
for v in total wave points idle_ms workers domain port; do
  [[ "${!v}" =~ ^[0-9]+$ ]] && [ "${!v}" -gt 0 ] ||
    { echo "churn.sh: ${v^^} '${!v}' is not a positive integer" >&2; exit 2; }
done
[ $((total % wave)) -eq 0 ] || { echo "churn.sh: TOTAL ($total) must be a multiple of WAVE ($wave)" >&2; exit 2; }
waves=$((total / wave))
bin=$build/bin
mkdir -p "$out"
log() { echo "== $(date -u +%H:%M:%S) $*" >&2; }
profile=${PROFILE:-pn4d_default}
profiles=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile "$profile")
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(hostname), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "command: scripts/churn.sh $build $out (TOTAL=$total WAVE=$wave RATE=$rate WAVE_S=$wave_s POINTS=$points IDLE_MS=$idle_ms WORKERS=$workers PROFILE=$profile WATCHER=${WATCHER:-0})"
} > "$out/machine.txt"
cat "$out/machine.txt" >&2

"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
# Room for two waves at once (one sending, the one before not yet ended).
cat > "$out/serve.textproto" <<EOF
service_id: "pn4d-churn"
domain_id: $domain
dds_profiles_file: "config/dds/pn4d_profiles.xml"
dds_participant_profile: "$profile"
model: "$out/small.pn4d"
offline_model: ""
pipeline { workers: $workers max_points: $points max_sessions: $((2 * wave + 16)) idle_timeout_ms: $idle_ms }
telemetry_period_ms: 500
metrics { port: $port address: "127.0.0.1" }
EOF

serve="" sampler="" watcher=""
cleanup() {
  for p in $watcher $sampler $serve; do kill -KILL "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
"$bin/pn4d-serve" -c "$out/serve.textproto" --log-level "${LOG_LEVEL:-info}" > "$out/serve.log" 2>&1 &
serve=$!
source "$(dirname "${BASH_SOURCE[0]}")/lib/rss-sampler.bash"
sample_rss "$serve" "$out/rss.tsv"  # seconds since start, VmRSS KiB
sampler=$!

metric() {  # metric NAME: the sum of its series in /metrics, or empty
  curl -s --max-time 2 "http://127.0.0.1:$port/metrics" |
    awk -v n="$1" '$1 == n || index($1, n "{") == 1 { s += $NF; f = 1 } END { if (f) printf "%d\n", s }'
}
rss_kib() { awk '/^VmRSS:/ {print $2}' "/proc/$serve/status"; }
for _ in $(seq 100); do [ -n "$(metric pn4d_sessions_active)" ] && break; sleep 0.1; done
[ -n "$(metric pn4d_sessions_active)" ] || { echo "churn.sh: pn4d-serve's /metrics never answered:" >&2; cat "$out/serve.log" >&2; exit 1; }
rss_start=$(rss_kib)
if [ "${WATCHER:-0}" = 1 ]; then  # a label subscriber that stays for the whole run
  "$bin/pn4d" monitor --domain "$domain" "${profiles[@]}" --timeout 3600 > "$out/watcher.log" 2>&1 &
  watcher=$!
fi

# Waits until the service has no session (at most IDLE_MS + 10 s).
wait_sessions_zero() {
  local deadline=$(($(date +%s) + idle_ms / 1000 + 10))
  while [ "$(date +%s)" -le "$deadline" ]; do
    [ "$(metric pn4d_sessions_active)" = 0 ] && return 0
    sleep 0.25
  done
  return 1
}
run_wave() {  # run_wave NAME PREFIX: one loadgen run of WAVE new streams; prints its rc
  local rc=0
  "$bin/pn4d" loadgen --domain "$domain" "${profiles[@]}" --streams "$wave" --rate "$rate" \
    --points "$points" --duration "$wave_s" --pool-frames 16 --stream-prefix "$2" \
    --json "$out/$1.json" > "$out/$1.md" 2> "$out/$1.log" || rc=$?
  echo "$rc"
}

max_instances=$((4 * (2 * wave + 16) > 1024 ? 4 * (2 * wave + 16) : 1024))
warm_waves=$(((max_instances + wave - 1) / wave + 1))
log "warm-up: $warm_waves waves of $wave streams x $rate Hz for $wave_s s (DDS instance bound $max_instances)"
warm_rc=0
for w in $(seq 1 "$warm_waves"); do
  rc=$(run_wave "warmup-$w" "churn-warm$w-")
  [ "$rc" = 0 ] || warm_rc=$rc
  [ "$w" -eq 1 ] && { wait_sessions_zero || true; rss_first=$(rss_kib); }
done
wait_sessions_zero || { echo "churn.sh: the warm-up's sessions were never ended" >&2; exit 1; }
sleep 1
rss_base=$(rss_kib)
log "baseline RSS $((rss_base / 1024)) MiB (at start $((rss_start / 1024)) MiB, after one wave $((rss_first / 1024)) MiB); $waves waves of $wave streams"

printf 'wave\tstreams_done\tloadgen_rc\tsessions_active\tsessions_evicted\trss_kib\telapsed_s\n' > "$out/waves.tsv"
t_start=$(date +%s)
for w in $(seq 1 "$waves"); do
  rc=$(run_wave "wave-$w" "churn-$w-")
  printf '%d\t%d\t%d\t%s\t%s\t%s\t%d\n' "$w" $((w * wave)) "$rc" "$(metric pn4d_sessions_active)" \
    "$(metric pn4d_sessions_evicted_total)" "$(rss_kib)" $(($(date +%s) - t_start)) >> "$out/waves.tsv"
  if [ $((w % 5)) -eq 0 ] || [ "$w" -eq "$waves" ]; then
    log "wave $w/$waves: $((w * wave)) streams, sessions $(metric pn4d_sessions_active), RSS $(($(rss_kib) / 1024)) MiB, load $(cut -d' ' -f1 /proc/loadavg)"
  fi
done
churn_s=$(($(date +%s) - t_start))
sessions_end=-1
wait_sessions_zero && sessions_end=0 || sessions_end=$(metric pn4d_sessions_active)
sleep 1
rss_end=$(rss_kib)
{
  echo "sessions_active $sessions_end"
  for m in pn4d_sessions_evicted_total pn4d_frames_received_total pn4d_frames_processed_total \
    pn4d_frames_dropped_total pn4d_frames_refused_total pn4d_dds_samples_lost_total \
    pn4d_dds_samples_rejected_total; do
    echo "$m $(metric "$m")"
  done
} > "$out/final-metrics.txt"

log "SIGTERM to pn4d-serve"
kill -TERM "$serve"
serve_rc=-1
for _ in $(seq 1 300); do
  if ! kill -0 "$serve" 2>/dev/null; then
    set +e; wait "$serve"; serve_rc=$?; set -e
    break
  fi
  sleep 0.1
done
[ "$serve_rc" -ne -1 ] || kill -KILL "$serve" 2>/dev/null || true
serve=""
set +e; wait "$sampler"; set -e
sampler=""
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"

python3 - "$out" "$waves" "$wave" "$total" "$rss_start" "$rss_base" "$rss_end" "$rss_bound" \
  "$serve_rc" "$churn_s" "$warm_rc" "$warm_waves" "$rss_first" <<'PY'
import json, sys
out = sys.argv[1]
waves, wave, total, rss_start, rss_base, rss_end, bound, serve_rc, churn_s, warm_rc, warm_waves, rss_first = map(float, sys.argv[2:])
mib = lambda kib: kib / 1024
final = dict(l.split() for l in open(f"{out}/final-metrics.txt"))
final = {k: int(v) if v.lstrip("-").isdigit() else -1 for k, v in final.items()}
rss = [tuple(map(float, l.split())) for l in open(f"{out}/rss.tsv") if len(l.split()) == 2]
peak = max(k for _, k in rss) if rss else 0
failures = []
sent = labelled = dropped = refused = lost = 0
streams_unlabelled = 0
bad_rc = []
for w in [f"warmup-{i}" for i in range(1, int(warm_waves) + 1)] + [f"wave-{i}" for i in range(1, int(waves) + 1)]:
    try:
        s = json.load(open(f"{out}/{w}.json"))["steps"][0]
    except (OSError, ValueError, KeyError, IndexError) as e:
        failures.append(f"{w}: no loadgen report ({e})")
        continue
    sent += s["sent"]; labelled += s["labelled"]; lost += s["lost"]
    dropped += s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"]
    refused += sum(s["refused"].values())
    streams_unlabelled += s["streams"] - s["streams_with_labels"]
rows = [l.split("\t") for l in open(f"{out}/waves.tsv")][1:]
bad_rc = [r[0] for r in rows if r[2] != "0"] + (["warm-up"] if warm_rc != 0 else [])
evicted_want = int(total + warm_waves * wave)
if final["sessions_active"] != 0:
    failures.append(f"{final['sessions_active']} sessions left after the last wave (want 0)")
if final["pn4d_sessions_evicted_total"] != evicted_want:
    failures.append(f"pn4d_sessions_evicted_total {final['pn4d_sessions_evicted_total']}, want {evicted_want} (every stream ended by the idle scan)")
growth = 100 * (rss_end / rss_base - 1) if rss_base else 0
if rss_end > rss_base * (1 + bound / 100):
    failures.append(f"RSS {mib(rss_end):.1f} MiB at the end, {growth:+.1f}% over the baseline {mib(rss_base):.1f} MiB (bound {bound:.0f}%)")
if lost:
    failures.append(f"{lost} frames lost (neither labelled, refused nor reported dropped)")
if streams_unlabelled:
    failures.append(f"{streams_unlabelled} streams got no label")
if bad_rc:
    failures.append(f"loadgen exited non-zero in waves {', '.join(bad_rc)}")
if serve_rc != 0:
    failures.append(f"pn4d-serve exited {int(serve_rc)} on SIGTERM (expected 0)")
# The RSS after each wave, to see a slope that the end point alone hides.
tail = [float(r[5]) for r in rows]
half = len(tail) // 2
slope = ""
if half:
    first, second = sum(tail[:half]) / half, sum(tail[half:]) / (len(tail) - half)
    slope = f"; mean RSS after each wave {mib(first):.1f} MiB (first half) against {mib(second):.1f} MiB (second half)"
print()
print(f"| streams | waves x streams | churn s | RSS MiB: start, after one wave, baseline, peak, end (end vs baseline) | sessions at end | evicted | sent | labelled | dropped | refused | lost | SIGTERM |")
print("|---:|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---|")
print(f"| {int(total)} (+{int(warm_waves * wave)} warm-up) | {int(waves)} x {int(wave)} | {int(churn_s)} | {mib(rss_start):.1f}, {mib(rss_first):.1f}, {mib(rss_base):.1f}, {mib(peak):.1f}, {mib(rss_end):.1f} ({growth:+.1f}%) "
      f"| {final['sessions_active']} | {final['pn4d_sessions_evicted_total']} | {sent} | {labelled} | {dropped} | {refused} | {lost} | exit {int(serve_rc)} |")
print()
print("service /metrics at the end: " + ", ".join(f"{k} {v}" for k, v in final.items()) + slope)
print()
if failures:
    print("churn: FAIL")
    for f in failures:
        print(f"  - {f}")
    sys.exit(1)
print("churn: pass")
PY
