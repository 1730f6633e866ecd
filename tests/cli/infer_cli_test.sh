#!/usr/bin/env bash
# End-to-end check of `pn4d infer` as a user runs it: generate a Synth4D
# split, write an (untrained) model, run online and offline inference, and
# check the JSON output's shape; then the misuse paths exit non-zero with a
# message.
set -euo pipefail
pn4d="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

"$pn4d" synth --out "$tmp/d.h5" --episodes 2 --frames 20 --points 300 --seed 3 >/dev/null
"$pn4d" init-model --preset tiny --out "$tmp/online.pn4d" >/dev/null
"$pn4d" init-model --preset tiny --direction bidirectional --out "$tmp/offline.pn4d" >/dev/null

for mode in online offline; do
  "$pn4d" infer --model "$tmp/$mode.pn4d" --data "$tmp/d.h5" --mode "$mode" --json > "$tmp/$mode.json"
  python3 - "$tmp/$mode.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
assert len(r["episodes"]) == 2, r
assert len(r["classes"]) == 12 and all(isinstance(c, str) and c for c in r["classes"]), r
for e in r["episodes"]:
    assert len(e["labels"]) == 20 and len(e["frame_ms"]) == 20, e
    assert all(0 <= l < 12 for l in e["labels"]), e
    assert 0 <= e["accuracy"] <= 100
    # init-model's random file runs every head it holds, the clip head too.
    assert 0 <= e["clip_label"] < 6 and 0 <= e["clip_truth"] < 6, e
assert set(r["metrics"]) == {"acc", "edit", "f1@10", "f1@25", "f1@50", "clip_acc"}, r
PY
  # The error breakdown reads that output and names the classes.
  analysis="$(python3 "$(dirname "$0")/../../scripts/error-analysis.py" "$tmp/$mode.json")"
  grep -q "frames since the true boundary" <<<"$analysis" || { echo "$analysis"; exit 1; }
  grep -q "| class_0 |" <<<"$analysis" || { echo "no class names in: $analysis"; exit 1; }  # init-model's names
done

expect_fail() {
  local want="$1"; shift
  if out="$("$@" 2>&1)"; then echo "expected failure: $*"; exit 1; fi
  grep -q -- "$want" <<<"$out" || { echo "missing '$want' in: $out"; exit 1; }
}
expect_fail "needs a bidirectional" "$pn4d" infer --model "$tmp/online.pn4d" --data "$tmp/d.h5" --mode offline
expect_fail "cannot open model file" "$pn4d" infer --model "$tmp/none.pn4d" --data "$tmp/d.h5"
head -c 100 "$tmp/online.pn4d" > "$tmp/cut.pn4d"
expect_fail "truncated" "$pn4d" infer --model "$tmp/cut.pn4d" --data "$tmp/d.h5"
expect_fail "has no episode with true labels" python3 "$(dirname "$0")/../../scripts/error-analysis.py" <(echo '{"episodes": []}')
echo "infer CLI: ok"
