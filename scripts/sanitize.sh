#!/usr/bin/env bash
# Builds pn4d under sanitizers (without the libtorch trainer) and runs tests
# under them, timing each part:
#   asan  ASan + UBSan (build-asan/) over the unit tests and the service tests
#   tsan  TSan (build-tsan/) over the pipeline unit tests and the service tests
# A sanitizer report fails the test binary it happens in, also one from a
# child process (the e2e tests' pn4d-serve): every process writes its
# reports to <build>/sanitize-logs/<test>.report.<pid> (log_path), and any
# such file fails the binary even when its exit code was 0. The summary
# table names each step's time and result; each binary's output stays in
# <build>/sanitize-logs/<test>.log. Third-party findings are suppressed,
# narrowly and with the reason, in scripts/sanitizers/*.supp.
#
# Usage: scripts/sanitize.sh [asan|tsan|all]
#   PN4D_JOBS              build parallelism (nproc)
#   PN4D_SANITIZE_TESTS    run only these test binaries (space-separated)
#   PN4D_SANITIZE_TIMEOUT  seconds a binary may run before it is stopped and
#                          counted as a timeout (1800)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
which="${1:-all}"
case "$which" in asan | tsan | all) ;; *)
  echo "sanitize.sh: '$which', expected asan, tsan or all" >&2
  exit 2
  ;;
esac
jobs="${PN4D_JOBS:-$(nproc)}"
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache); fi

# Unit tests, and the service tests (pipeline, batch, end to end, fleet,
# Cyclone interop, hostile input); each runs as its binary, the DDS ones in
# a private network namespace. The trainer's tests need libtorch, which is
# not instrumented: left out.
asan_unit=(common_unit_test engine_tests datasets_metrics_test datasets_raycast_test
  datasets_synth4d_test datasets_hoi4d_h5_test datasets_recording_test datasets_augment_test
  service_unit_test fleet_unit_test clients_unit_test)
asan_netns=(serve_e2e_test hostile_input_e2e_test fleet_e2e_test cyclone_interop_test
  instance_releaser_test security_e2e_test)
# The pipeline's threads (service_unit_test holds the pipeline and batch
# tests, fleet_unit_test the hand-over) and the daemon end to end.
tsan_unit=(service_unit_test fleet_unit_test)
tsan_netns=(serve_e2e_test hostile_input_e2e_test)

supp="$root/scripts/sanitizers"
asan_options="detect_leaks=1:abort_on_error=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
ubsan_options="print_stacktrace=1:halt_on_error=1:suppressions=$supp/ubsan.supp${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"
lsan_options="suppressions=$supp/lsan.supp:print_suppressions=0${LSAN_OPTIONS:+:$LSAN_OPTIONS}"
tsan_options="halt_on_error=1:second_deadlock_stack=1:suppressions=$supp/tsan.supp${TSAN_OPTIONS:+:$TSAN_OPTIONS}"
# Fast DDS 2.9 (Debian's libfastrtps.so.2.9, not instrumented) deletes the
# 64-byte members block that StatisticsReaderImpl allocates as a 56-byte
# type in ~RTPSReader: ASan's new-delete-type-mismatch, in every process
# that deletes a DDS reader. ASan's suppression files cannot name this
# check, so it is turned off, and only for the binaries that open a DDS
# participant (the netns ones, and the pn4d-serve they start); the unit
# tests keep it.
# security_e2e_test runs one robot under faketime, which LD_PRELOADs
# libfaketime ahead of the ASan runtime; ASan refuses to start such a
# process unless told not to check the order (it works: faketime only
# wraps the clock calls).
# And the slow unwinder on malloc: the fast one stops in libcrypto (no
# frame pointers), so a leak's stack would end at CRYPTO_zalloc and the
# PKIDH suppression in lsan.supp could not match it.
asan_dds_options="new_delete_type_mismatch=0:verify_asan_link_order=0:fast_unwind_on_malloc=0"
timeout_s="${PN4D_SANITIZE_TIMEOUT:-1800}"
selected() { [ -z "${PN4D_SANITIZE_TESTS:-}" ] || printf '%s\n' $PN4D_SANITIZE_TESTS | grep -qx "$1"; }
# The engine's OpenMP (libgomp) is not instrumented: its barriers are
# invisible to TSan, so TSan runs the engine single-threaded.
tsan_env=(OMP_NUM_THREADS=1)

summary=()
failed=0
run() {  # name build-dir sanitizers unit-array netns-array [env...]
  local name=$1 dir=$2 sanitizers=$3
  local -n unit=$4 netns=$5
  shift 5
  local env=("$@") t0 t1 t rc logdir
  t0=$(date +%s)
  cmake -S "$root" -B "$dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DPN4D_BUILD_TRAIN=OFF \
    -DPN4D_NATIVE=OFF -DPN4D_WERROR=ON -DPN4D_SANITIZE="$sanitizers" "${launcher[@]}" >/dev/null
  cmake --build "$dir" -j "$jobs" --target pn4d-serve pn4d "${unit[@]}" "${netns[@]}"
  t1=$(date +%s)
  summary+=("| $name | build | $((t1 - t0)) | done |")
  logdir="$dir/sanitize-logs"
  mkdir -p "$logdir"
  for test in "${unit[@]}" "${netns[@]}"; do
    selected "$test" || continue
    [ -x "$dir/tests/$test" ] || { summary+=("| $name | $test | 0 | not built |"); continue; }
    local wrap=() asan_extra=""
    if printf '%s\n' "${netns[@]}" | grep -qx "$test"; then
      wrap=("$root/scripts/netns-exec.sh")
      asan_extra=":$asan_dds_options"
    fi
    t=$(date +%s)
    rm -f "$logdir/$test".report.*
    local report="log_path=$logdir/$test.report"
    set +e
    (cd "$root" && env ASAN_OPTIONS="$asan_options$asan_extra:$report" UBSAN_OPTIONS="$ubsan_options:$report" \
      LSAN_OPTIONS="$lsan_options" TSAN_OPTIONS="$tsan_options:$report" "${env[@]}" \
      timeout -k 10 "$timeout_s" "${wrap[@]}" "$dir/tests/$test") >"$logdir/$test.log" 2>&1
    rc=$?
    set -e
    local reports first
    reports=$(find "$logdir" -maxdepth 1 -name "$test.report.*" -size +0 | sort)
    # shellcheck disable=SC2086 # one path a line, none with spaces
    first=$(cat /dev/null $reports "$logdir/$test.log" |
      grep -m1 -oE '(ERROR|WARNING): [A-Za-z]+Sanitizer: [^(]+|runtime error: .{0,80}|\[  FAILED  \] [^ ]+' || true)
    if [ $rc -eq 0 ] && [ -z "$reports" ]; then
      summary+=("| $name | $test | $(($(date +%s) - t)) | pass |")
    elif [ $rc -eq 124 ] || [ $rc -eq 137 ]; then
      failed=1
      summary+=("| $name | $test | $(($(date +%s) - t)) | TIMEOUT after ${timeout_s} s ($logdir/$test.log) |")
    else
      failed=1
      summary+=("| $name | $test | $(($(date +%s) - t)) | FAIL rc $rc, $(echo "$reports" | grep -c . || true) report file(s): $first ($logdir/$test.log) |")
    fi
  done
}
if [ "$which" != tsan ]; then
  run "ASan+UBSan" "${PN4D_ASAN_BUILD_DIR:-$root/build-asan}" address,undefined asan_unit asan_netns
fi
if [ "$which" != asan ]; then
  run "TSan" "${PN4D_TSAN_BUILD_DIR:-$root/build-tsan}" thread tsan_unit tsan_netns "${tsan_env[@]}"
fi

echo
echo "| sanitizers | step | seconds | result |"
echo "|---|---|---:|---|"
printf '%s\n' "${summary[@]}"
exit $failed
