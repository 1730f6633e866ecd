#!/usr/bin/env bash
# Runs one training step of the pn4d-train binary with OMP_WAIT_POLICY set to
# $3 ("" = unset) and checks that it succeeds and logs policy $2.
# Usage: openmp_wait_test.sh PN4D_TRAIN EXPECTED_POLICY [USER_POLICY] (from the repository root)
set -euo pipefail
bin=$1 expected=$2 user=${3:-}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
if [[ -z $user ]]; then policy=(-u OMP_WAIT_POLICY); else policy=("OMP_WAIT_POLICY=$user"); fi
log=$(env "${policy[@]}" "$bin" train --quiet --config tests/train/data/one_step.textproto \
  --out "$out/run" 2>&1) || { echo "$log"; echo "FAIL: pn4d-train exited non-zero"; exit 1; }
echo "$log"
if ! grep -q "OpenMP wait policy $expected\$" <<<"$log"; then
  echo "FAIL: expected the log line 'OpenMP wait policy $expected'"
  exit 1
fi
