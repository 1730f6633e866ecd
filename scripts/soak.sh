#!/usr/bin/env bash
# Overload soak (issue 19, docs/performance.md "Overload soak"): pn4d-serve
# under a sustained offered load above its capacity (`pn4d loadgen`) mixed
# with hostile input (tests/service/hostile_peer.cc: oversized, invalid and
# malformed frames and clouds, and a 48 MiB frame every HUGE_EVERY_S) for
# MINUTES, then SIGTERM. A second load at about half capacity (BASE_STREAMS x
# BASE_RATE, its own streams) starts LEAD_S before the overload ends and
# runs RECOVERY_S after it, so the load drops from overload to half capacity
# at once, as a fleet's would. Checks:
#   - RSS bounded: VmRSS sampled every second; the last sample of the
#     overload alone (before the half-capacity load brings its own streams)
#     within 5% of the first one after WARMUP_S (and the least-squares slope
#     reported);
#   - every legitimate stream labelled in both steps, and every frame
#     accounted for: labelled, reported dropped or refused on a label, or
#     lost in DDS before the take and counted in the service's telemetry
#     (loadgen's lost <= dds_samples_lost);
#   - drops counted: the overload step drops frames (dropped_queue_full > 0,
#     else the load was not above capacity), and the service's telemetry
#     counts the hostile samples (samples_oversized, samples_malformed);
#   - recovery: the half-capacity load's end-to-end p99, per RECOVERY_WINDOW_S
#     window of send time (loadgen --window-s), is at most P99_TARGET_MS in
#     every window that starts RECOVER_WITHIN_S or later after the overload's
#     last send;
#   - a clean exit on SIGTERM (exit code 0, the final telemetry report sent).
# Prints one markdown table; the RSS curve (rss.tsv), the loadgen and peer
# reports and the service log stay in OUT_DIR. Runs inside a private
# network namespace (re-executes itself under scripts/netns-exec.sh).
#   scripts/soak.sh BUILD_DIR MINUTES [OUT_DIR]
# Environment: STREAMS (16) x RATE (100 Hz) of POINTS (1024) points: 1600
# frames/s, about 2x the 788 frames/s capacity of docs/performance.md on an
# idle 2-core machine (more on a loaded one); HOSTILE_RATE (20 samples/s),
# HUGE_EVERY_S (30; 0: none), WARMUP_S (30), RECOVERY_S (10), WORKERS (2),
# DOMAIN (214); BASE_STREAMS (4) x BASE_RATE (100 Hz), LEAD_S (10),
# RECOVERY_WINDOW_S (0.25), P99_TARGET_MS (25, loadgen's ramp target),
# RECOVER_WITHIN_S (2).
set -euo pipefail
usage() {
  echo "usage: soak.sh BUILD_DIR MINUTES [OUT_DIR]   (BUILD_DIR holding bin/pn4d, bin/pn4d-serve, tests/pn4d-hostile-peer)" >&2
  exit 2
}
[ $# -ge 2 ] && [ $# -le 3 ] || usage
build=$1 minutes=$2
[[ "$minutes" =~ ^[0-9]+([.][0-9]+)?$ ]] || { echo "soak.sh: MINUTES '$minutes' is not a number" >&2; exit 2; }
out=${3:-$build/perf-results/soak-$(date -u +%Y%m%dT%H%M%SZ)}
for b in bin/pn4d bin/pn4d-serve tests/pn4d-hostile-peer; do
  [ -x "$build/$b" ] || { echo "soak.sh: $build/$b not built (ninja -C $build pn4d pn4d-serve pn4d-hostile-peer)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 STREAMS="${STREAMS:-}" RATE="${RATE:-}" \
    POINTS="${POINTS:-}" HOSTILE_RATE="${HOSTILE_RATE:-}" HUGE_EVERY_S="${HUGE_EVERY_S:-}" \
    WARMUP_S="${WARMUP_S:-}" RECOVERY_S="${RECOVERY_S:-}" WORKERS="${WORKERS:-}" \
    DOMAIN="${DOMAIN:-}" BASE_STREAMS="${BASE_STREAMS:-}" BASE_RATE="${BASE_RATE:-}" \
    LEAD_S="${LEAD_S:-}" RECOVERY_WINDOW_S="${RECOVERY_WINDOW_S:-}" \
    P99_TARGET_MS="${P99_TARGET_MS:-}" RECOVER_WITHIN_S="${RECOVER_WITHIN_S:-}" "$0" "$@"
fi
streams=${STREAMS:-16} rate=${RATE:-100} points=${POINTS:-1024}
hostile_rate=${HOSTILE_RATE:-20} huge_every=${HUGE_EVERY_S:-30}
warmup=${WARMUP_S:-30} recovery=${RECOVERY_S:-10} workers=${WORKERS:-2} domain=${DOMAIN:-214}
base_streams=${BASE_STREAMS:-4} base_rate=${BASE_RATE:-100} lead=${LEAD_S:-10}
window=${RECOVERY_WINDOW_S:-0.25} p99_target=${P99_TARGET_MS:-25} within=${RECOVER_WITHIN_S:-2}
soak_s=$(python3 -c "print(int(round($minutes * 60)))")
[ "$soak_s" -gt "$warmup" ] || { echo "soak.sh: MINUTES must be longer than WARMUP_S ($warmup s)" >&2; exit 2; }
[ "$soak_s" -gt "$lead" ] || { echo "soak.sh: MINUTES must be longer than LEAD_S ($lead s)" >&2; exit 2; }
bin=$build/bin
mkdir -p "$out"
log() { echo "== $(date -u +%H:%M:%S) $*" >&2; }
profiles=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_default)
cloud_topic=pn4d/soak/lidar
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "host: $(hostname), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "command: scripts/soak.sh $build $minutes $out (STREAMS=$streams RATE=$rate POINTS=$points HOSTILE_RATE=$hostile_rate HUGE_EVERY_S=$huge_every WARMUP_S=$warmup RECOVERY_S=$recovery WORKERS=$workers BASE_STREAMS=$base_streams BASE_RATE=$base_rate LEAD_S=$lead RECOVERY_WINDOW_S=$window P99_TARGET_MS=$p99_target RECOVER_WITHIN_S=$within)"
} > "$out/machine.txt"
cat "$out/machine.txt" >&2

"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
cat > "$out/serve.textproto" <<EOF
service_id: "pn4d-soak"
domain_id: $domain
dds_profiles_file: "config/dds/pn4d_profiles.xml"
dds_participant_profile: "pn4d_default"
model: "$out/small.pn4d"
offline_model: "$out/small.pn4d"
topics { pointcloud2: "$cloud_topic" }
pipeline { workers: $workers max_points: $points max_sessions: 128 }
# The recovery check reads labels 10 s after the overload's last frame.
telemetry_period_ms: 1000
EOF

serve="" sampler="" peer=""
cleanup() {
  for p in $peer $sampler $serve; do kill -KILL "$p" 2>/dev/null || true; done
}
trap cleanup EXIT
"$bin/pn4d-serve" -c "$out/serve.textproto" --log-level warn > "$out/serve.log" 2>&1 &
serve=$!
source "$(dirname "${BASH_SOURCE[0]}")/lib/rss-sampler.bash"
sample_rss "$serve" "$out/rss.tsv"  # seconds since start, VmRSS KiB
sampler=$!
sleep 2
kill -0 "$serve" 2>/dev/null || { echo "soak.sh: pn4d-serve did not start:" >&2; cat "$out/serve.log" >&2; exit 1; }

log "hostile peer: $hostile_rate samples/s for $soak_s s, a 48 MiB frame every ${huge_every}s"
"$build/tests/pn4d-hostile-peer" --domain "$domain" "${profiles[@]}" --duration "$soak_s" \
  --rate "$hostile_rate" --max-points "$points" --cloud-topic "$cloud_topic" \
  --huge-every-s "$huge_every" --wait-final-s $((soak_s + recovery + 120)) --require-final \
  > "$out/peer.json" 2> "$out/peer.log" &
peer=$!

log "overload: $streams streams x $rate Hz of $points points for $soak_s s"
set +e
"$bin/pn4d" loadgen --domain "$domain" "${profiles[@]}" --streams "$streams" --rate "$rate" \
  --points "$points" --duration "$soak_s" --stream-prefix soak- --json "$out/overload.json" \
  > "$out/overload.md" 2> "$out/overload.log" &
overload=$!
# The half-capacity load: started LEAD_S before the overload's end (its
# participant matches in well under that), running RECOVERY_S past it.
sleep $((soak_s - lead))
log "recovery load: $base_streams streams x $base_rate Hz for $((lead + recovery)) s, from $lead s before the overload ends"
"$bin/pn4d" loadgen --domain "$domain" "${profiles[@]}" --streams "$base_streams" \
  --rate "$base_rate" --points "$points" --duration "$((lead + recovery))" --stream-prefix base- \
  --window-s "$window" --json "$out/recovery.json" > "$out/recovery.md" 2> "$out/recovery.log"
recovery_rc=$?
wait "$overload"
overload_rc=$?
set -e

log "SIGTERM to pn4d-serve"
t0=$(date +%s.%N)
kill -TERM "$serve"
serve_rc=-1
for _ in $(seq 1 300); do
  if ! kill -0 "$serve" 2>/dev/null; then
    set +e; wait "$serve"; serve_rc=$?; set -e
    break
  fi
  sleep 0.1
done
stop_s=$(python3 -c "print(f'{$(date +%s.%N) - $t0:.1f}')")
[ "$serve_rc" -ne -1 ] || kill -KILL "$serve" 2>/dev/null || true
serve=""
set +e; wait "$sampler"; wait "$peer"; peer_rc=$?; set -e
sampler="" peer=""

# RSS samples count from pn4d-serve's start, 2 s before the overload's.
rss_until=$((2 + soak_s - lead))
python3 - "$out" "$warmup" "$overload_rc" "$recovery_rc" "$serve_rc" "$stop_s" "$peer_rc" "$p99_target" "$within" "$rss_until" <<'PY'
import json, sys
out, warmup = sys.argv[1], float(sys.argv[2])
rss_until = float(sys.argv[10])
overload_rc, recovery_rc, serve_rc, stop_s, peer_rc = sys.argv[3], sys.argv[4], int(sys.argv[5]), sys.argv[6], int(sys.argv[7])
p99_target, within = float(sys.argv[8]), float(sys.argv[9])
rss = [tuple(map(float, l.split())) for l in open(f"{out}/rss.tsv") if len(l.split()) == 2]
after = [(t, kib) for t, kib in rss if warmup <= t < rss_until]
failures = []
def mib(kib): return kib / 1024
if len(after) < 2:
    failures.append("fewer than two RSS samples after the warm-up")
    start = end = peak = slope = 0.0
else:
    start, end = after[0][1], after[-1][1]
    peak = max(k for _, k in after)
    n = len(after); mt = sum(t for t, _ in after) / n; mk = sum(k for _, k in after) / n
    slope = sum((t - mt) * (k - mk) for t, k in after) / max(1e-9, sum((t - mt) ** 2 for t, _ in after)) * 60
    if end > 1.05 * start:
        failures.append(f"RSS grew {100 * (end / start - 1):.1f}% from the warm-up to the overload's end (bound 5%)")
first = rss[0][1] if rss else 0
def step(name):
    try:
        return json.load(open(f"{out}/{name}.json"))["steps"][0]
    except (OSError, ValueError, KeyError, IndexError) as e:
        failures.append(f"{name}: no loadgen report ({e})")
        return None
peer = {}
try:
    peer = json.load(open(f"{out}/peer.json"))
except (OSError, ValueError) as e:
    failures.append(f"hostile peer: no report ({e})")
if peer:
    sent, tel = peer["sent"], peer["telemetry"]
    sent_oversized = sent["oversized_frames"] + sent["oversized_clouds"] + sent["huge_frames"]
    sent_malformed = sent["malformed_frames"] + sent["malformed_clouds"]
    if not tel["final_report"]:
        failures.append("no final telemetry report on SIGTERM")
    if tel["samples_oversized"] == 0 or tel["samples_oversized"] > sent_oversized:
        failures.append(f"samples_oversized {tel['samples_oversized']}, sent {sent_oversized}")
    if tel["samples_malformed"] == 0 or tel["samples_malformed"] > sent_malformed:
        failures.append(f"samples_malformed {tel['samples_malformed']}, sent {sent_malformed}")
dds_lost = peer["telemetry"]["dds_samples_lost"] if peer else 0
lost_total = 0
rows = []
steps = {}
for name, rc in (("overload", overload_rc), ("recovery", recovery_rc)):
    s = step(name)
    if s is None:
        continue
    steps[name] = s
    refused = sum(s["refused"].values())
    dropped = s["dropped_queue_full"] + s["dropped_duplicate"] + s["dropped_shutdown"]
    e2e = s["latency"]["end_to_end"]
    rows.append(f"| {name} | {s['offered_fps']} | {s['sent_fps']} | {s['labelled_fps']} | {s['sent']} | {s['labelled']} | {dropped} | {refused} | {s['lost']} | {s['streams_with_labels']}/{s['streams']} | {e2e['p50_ms']} | {e2e['p99_ms']} | {rc} |")
    if s["streams_with_labels"] != s["streams"]:
        failures.append(f"{name}: {s['streams'] - s['streams_with_labels']} streams got no label")
    # A frame DDS lost before the service took it (best-effort input, a
    # reader history or transport full) has no label to carry its count: the
    # service reports those in telemetry (dds_samples_lost), not per stream.
    lost_total += s["lost"]
    if name == "overload" and dropped == 0:
        failures.append("overload: no frame dropped: the offered load was not above capacity")
# Recovery: from the overload's last send, the half-capacity load's p99 per
# window of send time; recovered at the start of the first window after
# which every window is within the target.
recovery_line = "recovery: not measured"
if "overload" in steps and "recovery" in steps and steps["recovery"].get("windows") and \
        "last_send_wall_ns" in steps["overload"]:
    end_ns = steps["overload"]["last_send_wall_ns"]
    wins = steps["recovery"]["windows"]
    after_end = [w for w in wins if w["start_wall_ns"] >= end_ns]
    before_end = [w for w in wins if w["start_wall_ns"] < end_ns]
    if not after_end:
        failures.append("recovery: no labelled frame sent after the overload ended")
    else:
        recovered_s = None
        for i, w in enumerate(after_end):
            if all(x["p99_ms"] <= p99_target for x in after_end[i:]):
                recovered_s = (w["start_wall_ns"] - end_ns) / 1e9
                break
        worst_before = max((w["p99_ms"] for w in before_end), default=0)
        curve = ", ".join(f"{(w['start_wall_ns'] - end_ns) / 1e9:+.2f} s: {w['p99_ms']:.1f}"
                          for w in wins if -1.5e9 <= w["start_wall_ns"] - end_ns <= 4e9)
        recovery_line = (f"recovery: p99 within {p99_target:g} ms from {recovered_s:.2f} s after the overload's last send"
                         if recovered_s is not None else f"recovery: p99 never back within {p99_target:g} ms") + \
                        (f" (bound {within:g} s; worst window before it {worst_before:.1f} ms; "
                         f"p99 ms per window of send time, from the overload's end: {curve})")
        if recovered_s is None or recovered_s > within:
            failures.append(f"recovery: p99 not within {p99_target:g} ms {within:g} s after the overload ended")
if lost_total > dds_lost:
    failures.append(f"{lost_total} frames lost, {dds_lost} of them reported by the service (dds_samples_lost)")
if serve_rc != 0:
    failures.append(f"pn4d-serve exited {serve_rc} on SIGTERM (expected 0)")
if peer_rc != 0:
    failures.append(f"hostile peer exited {peer_rc} (see {out}/peer.log)")
print()
print(f"RSS (MiB): first {mib(first):.1f}, at the end of the {warmup:.0f} s warm-up {mib(start):.1f}, "
      f"max after it {mib(peak):.1f}, at {rss_until:.0f} s (the overload alone) {mib(end):.1f} "
      f"({100 * (end / start - 1) if start else 0:+.1f}%), slope {slope / 1024:+.2f} MiB/min over "
      f"{len(after)} samples; at the end of the run {mib(rss[-1][1]) if rss else 0:.1f}")
by_minute = {}
for t, kib in rss:
    by_minute.setdefault(int(t // 60), []).append(kib)
print("RSS by minute (MiB, max in each): " + ", ".join(f"{m}: {mib(max(v)):.0f}" for m, v in sorted(by_minute.items())))
print()
print("| step | offered fps | sent fps | labelled fps | sent | labelled | dropped | refused | lost | streams labelled | e2e p50 ms | e2e p99 ms | loadgen rc |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
print("\n".join(rows))
if peer:
    print()
    print(f"hostile peer sent: {sent_oversized} oversized ({sent['oversized_frames']} frames, {sent['oversized_clouds']} clouds, "
          f"{sent['huge_frames']} of 48 MiB), {sent['invalid_frames']} over max_points, {sent_malformed} malformed; "
          f"service telemetry ({'final' if tel['final_report'] else 'last'} report): samples_oversized {tel['samples_oversized']}, "
          f"samples_malformed {tel['samples_malformed']}, rejected_invalid {tel['rejected_invalid']}, "
          f"dropped_queue_full {tel['dropped_queue_full']}, frames_in {tel['frames_in']}, processed {tel['frames_processed']}, "
          f"dds_samples_lost {tel['dds_samples_lost']}, dds_samples_rejected {tel['dds_samples_rejected']}")
print(recovery_line)
print(f"SIGTERM: pn4d-serve exited {serve_rc} after {stop_s} s")
print()
if failures:
    print("soak: FAIL")
    for f in failures:
        print(f"  - {f}")
    sys.exit(1)
print("soak: pass")
PY
