#!/usr/bin/env bash
# Cross-stream batching (docs/design/batching.md), measured against the
# unbatched service in the same run: for each of RUNS runs, and for each
# pipeline.max_batch in MODES (1 = today's unbatched path, the baseline) and
# each malloc arena setting in ARENAS ("1": pn4d-serve's single arena, the
# baseline; "default": MALLOC_ARENA_MAX=8, glibc's own for these two cores),
# the order of the configurations reversed every other run, on the same two
# cores:
#   1. the engine alone, 64 sessions, that batch (pn4d-bench-capacity), with
#      glibc's default arenas and with MALLOC_ARENA_MAX=1 (pn4d-serve's
#      setting);
#   2. pn4d-serve (2 workers) with that batch under `pn4d loadgen`:
#      a ramp over stream count, STREAMS streams at 10 Hz (p99, drops,
#      lost per step; the knee is the last step with p99 <= P99_TARGET_MS,
#      no drop and no loss), then a capacity ramp at 64 streams (rate x1.25
#      from 2 Hz per stream, two failures stop it, two bisection steps);
#   3. the service's CPU per labelled frame (utime + stime of pn4d-serve
#      from /proc over a CPU_STREAMS x 10 Hz step of 10 s, a load it
#      carries), against the engine alone's CPU per frame: on a shared
#      machine, what each costs whatever share of the cores it got.
# PHASES ("engine streams capacity cpu") picks the phases to run.
# A mode may end in "bf16" ("8bf16": max_batch 8 with both the service and
# the engine alone in bf16, docs/design/precision.md).
# QOS ("pn4d") is a third axis: "pn4d" runs config/serve.textproto as it is;
# "nackN" sets labels_qos.nack_suppression_us to N (nack0: Fast DDS's own
# timing, docs/topics.md "Reliability timing"); "shm" puts pn4d-serve and
# the load generator on the pn4d_shm profile (docs/performance.md,
# "Transport"). BASELINE names the
# configuration the same-run ratios divide by (batch1_arena1).
# Ends with scripts/perf-batching-summary.py: medians and ranges over the
# runs, and the same-run ratios batched / unbatched.
# Runs inside a private network namespace (re-executes itself under
# scripts/netns-exec.sh). Run from the repository root:
#   scripts/perf-batching.sh [BUILD_DIR] [OUT_DIR]
# Environment: RUNS (3), MODES ("1 8"), ARENAS ("1"), STEP_S (5, seconds
# per loadgen step), STREAMS ("8 16 32 64 128 256"), P99_TARGET_MS (25),
# CPU_STREAMS (16), PHASES, REFINE (2: the capacity ramp's bisection steps
# between the highest passing and the lowest failing rate; each halves the
# interval on a log scale, so 2 leave it 5.7% wide and 4 1.4%, and the
# capacity reported is its lower end).
set -euo pipefail
build=${1:-build}
out=${2:-$build/perf-results/batching-$(date -u +%Y%m%dT%H%M%SZ)}
bin=$build/bin
for b in pn4d pn4d-serve pn4d-bench-capacity; do
  [ -x "$bin/$b" ] || { echo "perf-batching.sh: $bin/$b not built (ninja -C $build $b)" >&2; exit 2; }
done
if [ -z "${PN4D_IN_NETNS:-}" ]; then
  PN4D_IN_NETNS=1 exec scripts/netns-exec.sh env PN4D_IN_NETNS=1 RUNS="${RUNS:-}" \
    MODES="${MODES:-}" ARENAS="${ARENAS:-}" STEP_S="${STEP_S:-}" STREAMS="${STREAMS:-}" \
    P99_TARGET_MS="${P99_TARGET_MS:-}" CPU_STREAMS="${CPU_STREAMS:-}" PHASES="${PHASES:-}" \
    QOS="${QOS:-}" BASELINE="${BASELINE:-}" REFINE="${REFINE:-}" \
    "$0" "$build" "$out"
fi
source scripts/lib/serve-qos.bash
runs=${RUNS:-3}
modes=(${MODES:-1 8})
arenas=(${ARENAS:-1})
qoses=(${QOS:-pn4d})
configs=()
for b in "${modes[@]}"; do for a in "${arenas[@]}"; do for q in "${qoses[@]}"; do
  configs+=("$b:$a:$q")
done; done; done
step_s=${STEP_S:-5}
streams=(${STREAMS:-8 16 32 64 128 256})
target=${P99_TARGET_MS:-25}
cpu_streams=${CPU_STREAMS:-16}
phases=" ${PHASES:-engine streams capacity cpu} "
has() { [[ "$phases" == *" $1 "* ]]; }
# CPU seconds (utime + stime) of a process, from /proc.
cpu_s() { awk -v t="$(getconf CLK_TCK)" '{printf "%.3f", ($14 + $15) / t}' "/proc/$1/stat"; }
domain=$(( 200 + $$ % 30 ))
mkdir -p "$out"
log() { echo "== $*" >&2; }
{
  echo "date: $(date -u +%Y-%m-%dT%H:%M:%SZ)"
  echo "commit: $(git rev-parse --short HEAD 2>/dev/null || echo unknown)$(git diff --quiet 2>/dev/null || echo -dirty)"
  echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
  top -bn1 | sed -n '8,14p'
} > "$out/machine.txt"
"$bin/pn4d" init-model --preset small --seed 1 --out "$out/small.pn4d" >/dev/null
serve=
trap '[ -n "$serve" ] && kill -INT $serve 2>/dev/null; wait 2>/dev/null || true' EXIT
for run in $(seq 1 "$runs"); do
  order=("${configs[@]}")
  if (( run % 2 == 0 )); then order=($(printf '%s\n' "${configs[@]}" | tac)); fi
  for config in "${order[@]}"; do
    IFS=: read -r batch arena qos <<< "$config"
    precision=fp32
    if [[ "$batch" == *bf16 ]]; then precision=bf16; fi
    n_batch=${batch%bf16}
    dir="$out/run$run/batch${batch}_arena$arena"
    serve_config="$out/serve_$qos.textproto"
    [ "$qos" = pn4d ] || dir="${dir}_qos$qos"
    serve_config_for_qos "$qos" "$serve_config" || exit 2
    mkdir -p "$dir"
    # pn4d-serve keeps one arena unless MALLOC_ARENA_MAX is set (common/process_memory.cc).
    if [ "$arena" = default ]; then arena_env=(env MALLOC_ARENA_MAX=8); else arena_env=(env); fi
    if has engine; then
      log "run $run, max_batch $batch, arena $arena: engine alone"
      "$bin/pn4d-bench-capacity" --preset small --streams 64 --batch "$n_batch" --seconds "$step_s" \
        --precision "$precision" --json "$dir/engine.json" > "$dir/engine.md"
      # The same with one malloc arena, as pn4d-serve runs (common/process_memory.cc).
      MALLOC_ARENA_MAX=1 "$bin/pn4d-bench-capacity" --preset small --streams 64 --batch "$n_batch" \
        --precision "$precision" --seconds "$step_s" --json "$dir/engine_arena1.json" \
        > "$dir/engine_arena1.md"
    fi
    log "run $run, max_batch $batch, arena $arena: pn4d-serve"
    "${arena_env[@]}" "$bin/pn4d-serve" -c "$serve_config" -m "$out/small.pn4d" --domain "$domain" \
      --workers 2 --max-sessions 320 --idle-timeout-ms 2000 --max-batch "$n_batch" \
      --precision "$precision" --log-level warn > "$dir/serve.log" 2>&1 &
    serve=$!
    mapfile -t client_args < <(serve_qos_client_args "$qos")
    lg() { "$bin/pn4d" loadgen --domain "$domain" "${client_args[@]}" "$@"; }
    if has cpu; then
      # Engine alone's CPU per frame, then the service's at a load it carries.
      "${arena_env[@]}" "$bin/pn4d-bench-capacity" --preset small --streams 64 --batch "$n_batch" \
        --precision "$precision" --seconds "$step_s" --json "$dir/engine_cpu.json" \
        > "$dir/engine_cpu.md"
      cpu0=$(cpu_s $serve)
      lg --streams "$cpu_streams" --rate 10 --duration 10 --stream-prefix "u$run-b$batch-" \
        --json "$dir/cpu.json" > "$dir/cpu.md" 2>/dev/null || true
      echo "$cpu0 $(cpu_s $serve)" > "$dir/serve_cpu.txt"
      sleep 2
    fi
    if has streams; then
      for m in "${streams[@]}"; do
        lg --streams "$m" --rate 10 --duration "$step_s" --stream-prefix "r$run-b$batch-m$m-" \
          --json "$dir/streams$m.json" > "$dir/streams$m.md" 2>/dev/null || true
        sleep 2  # the step's sessions end (idle timeout) before the next
      done
    fi
    if has capacity; then
      log "run $run, max_batch $batch, arena $arena: pn4d-serve, capacity ramp at 64 streams"
      lg --streams 64 --ramp --ramp-start 2 --ramp-factor 1.25 --ramp-max 100 \
        --p99-target-ms "$target" --failures-to-stop 2 --ramp-refine "${REFINE:-2}" --duration "$step_s" \
        --stream-prefix "c$run-b$batch-" --json "$dir/capacity.json" > "$dir/capacity.md" \
        2>/dev/null || true
    fi
    kill -INT $serve; wait $serve || true; serve=
  done
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)" >> "$out/machine.txt"
python3 scripts/perf-batching-summary.py "$out" "$target" "${BASELINE:-batch1_arena1}" | tee "$out/summary.md"
