#!/usr/bin/env bash
# An installed pn4d finds its data files with no source tree in sight:
# `cmake --install` into a fresh prefix, then from another folder the
# installed binary finds the preset and the shipped model in
# <prefix>/share/pn4d; --data-dir and PN4D_DATA_PATH take precedence, and a
# missing preset names the search path.
set -euo pipefail
build="$1"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
cmake --install "$build" --prefix "$tmp/prefix" >/dev/null
pn4d="$tmp/prefix/bin/pn4d"
[ -x "$pn4d" ] || { echo "FAIL: no $pn4d after cmake --install"; exit 1; }
[ -f "$tmp/prefix/share/pn4d/config/models/small.textproto" ] || { echo "FAIL: presets not installed"; exit 1; }
mkdir "$tmp/elsewhere" && cd "$tmp/elsewhere"

# The preset from the install prefix (no checkout is an ancestor of $tmp).
"$pn4d" init-model --preset tiny --out m.pn4d >/dev/null

# A root given by flag or environment wins: a preset only it holds is found.
mkdir -p "$tmp/extra/config/models"
cp "$tmp/prefix/share/pn4d/config/models/tiny.textproto" "$tmp/extra/config/models/tiny_wide.textproto"
"$pn4d" --data-dir "$tmp/extra" init-model --preset tiny_wide --out w.pn4d >/dev/null
PN4D_DATA_PATH="$tmp/extra" "$pn4d" init-model --preset tiny_wide --out w2.pn4d >/dev/null

# Unknown preset: one line naming the search path, non-zero exit.
if "$pn4d" init-model --preset no_such_preset --out x.pn4d 2>err.txt; then
  echo "FAIL: an unknown preset was accepted"; exit 1
fi
grep -q "no_such_preset" err.txt && grep -q "$tmp/prefix/share/pn4d" err.txt || {
  echo "FAIL: the error does not name the preset and the search path:"; cat err.txt; exit 1; }

# The shipped model, when the checkout has one, is the installed copy's default.
if [ -f "$tmp/prefix/share/pn4d/models/synth4d_small_online.pn4d" ]; then
  "$pn4d" synth --out d.h5 --episodes 1 --frames 16 --points 256 --seed 1 >/dev/null
  "$pn4d" infer --data d.h5 --mode online --json >out.json
  grep -q "$tmp/prefix/share/pn4d/models/synth4d_small_online.pn4d" out.json || {
    echo "FAIL: infer did not take the installed model"; head -c 300 out.json; exit 1; }
fi
echo "install: the installed pn4d finds its presets and models"
