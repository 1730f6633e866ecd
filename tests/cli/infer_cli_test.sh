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

# The label hysteresis: the engine's labels at a margin equal the script's
# replay of the same margin over the probabilities that --json-probs gives
# (scripts/label-hysteresis.py, an independent implementation of the rule).
# The shipped tiny model, whose labels change along an episode (a random
# one's stay on one class).
tiny="$(dirname "$0")/../../models/synth4d_tiny_online.pn4d"
"$pn4d" infer --model "$tiny" --data "$tmp/d.h5" --label-margin 0 --json --json-probs \
  > "$tmp/probs.json"
# A margin at the median gap of the arg max's switches, so that some hold.
margin="$(python3 - "$tmp/probs.json" <<'PY'
import json, sys
gaps = []
for e in json.load(open(sys.argv[1]))["episodes"]:
    l, p = e["labels"], e["probs"]
    gaps += [p[t][l[t]] - p[t][l[t - 1]] for t in range(1, len(l)) if l[t] != l[t - 1]]
assert len(gaps) >= 4, "the random model's labels must change for the check to mean anything"
print("%.6f" % sorted(gaps)[len(gaps) // 2])
PY
)"
"$pn4d" infer --model "$tiny" --data "$tmp/d.h5" --label-margin "$margin" --json \
  > "$tmp/margin.json"
python3 - "$tmp/probs.json" "$tmp/margin.json" "$(dirname "$0")/../../scripts/label-hysteresis.py" "$margin" <<'PY'
import importlib.util, json, sys
spec = importlib.util.spec_from_file_location("lh", sys.argv[3])
lh = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lh)
raw = json.load(open(sys.argv[1]))["episodes"]
filtered = json.load(open(sys.argv[2]))["episodes"]
held = 0
for r, f in zip(raw, filtered):
    assert len(r["probs"]) == 20 and all(abs(sum(p) - 1) < 1e-4 for p in r["probs"]), r
    assert r["labels"] == [lh.argmax(p) for p in r["probs"]], r
    assert f["labels"] == lh.margin_filter(r["probs"], float(sys.argv[4])), (f["labels"], r["labels"])
    held += sum(a != b for a, b in zip(f["labels"], r["labels"]))
assert held > 0, "no label held: the check would pass without the hysteresis"
PY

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
expect_fail "it needs --json" "$pn4d" infer --model "$tmp/online.pn4d" --data "$tmp/d.h5" --json-probs
expect_fail "expected a probability margin in \[0, 1)" \
  "$pn4d" infer --model "$tmp/online.pn4d" --data "$tmp/d.h5" --label-margin 1.5
expect_fail "for causal (online) models" \
  "$pn4d" infer --model "$tmp/offline.pn4d" --data "$tmp/d.h5" --mode offline --label-margin 0.2
# The lag table against hand-counted figures: one episode of 8 frames, a
# change after frame 2, the model right everywhere. Late by 1, 2 and 3
# frames the true labels miss 1, 2 and 3 of 8; frames 0, 1, 3 and 4 are the
# first two of their segments.
lag="$(python3 "$(dirname "$0")/../../scripts/error-analysis.py" <(echo \
  '{"episodes": [{"labels": [0,0,0,1,1,1,1,1], "truth": [0,0,0,1,1,1,1,1]}]}'))"
for want in "1 frame(s) late at every change | 87.5%" "2 frame(s) late at every change | 75.0%" \
  "3 frame(s) late at every change | 62.5%" "those are 50.0% of the frames) | 100.0%"; do
  grep -qF -- "$want" <<<"$lag" || { echo "missing '$want' in: $lag"; exit 1; }
done
echo "infer CLI: ok"
