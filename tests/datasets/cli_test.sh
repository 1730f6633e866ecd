#!/usr/bin/env bash
# End-to-end check of `pn4d synth` and `pn4d view`: a small dataset is made,
# read back and drawn, a ROS 2 bag written and relabelled; misuse exits
# non-zero with one line. Usage: cli_test.sh PN4D
set -euo pipefail
pn4d="$1"
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

fail() { echo "FAIL: $*" >&2; exit 1; }

"$pn4d" synth --out "$dir/d.h5" --episodes 3 --frames 16 --points 128 --seed 4 --quiet \
  || fail "synth to HDF5"
[ -s "$dir/d.h5" ] || fail "no HDF5 file written"
"$pn4d" synth --out "$dir/d.pn4drec" --episodes 1 --frames 9 --points 64 --quiet \
  || fail "synth to a recording"
[ -s "$dir/d.pn4drec" ] || fail "no recording written"

# A ROS 2 bag: rosbag2's sqlite3 layout, read by the sqlite3 CLI, relabelled
# offline by `pn4d batch --bag` (built with the service) in 3 windows.
"$pn4d" synth --bag "$dir/bag" --episodes 2 --frames 16 --points 128 --quiet || fail "synth --bag"
[ "$(sqlite3 "$dir/bag/bag_0.db3" "SELECT COUNT(*) FROM messages;")" = 64 ] \
  || fail "the bag does not hold 2 x 16 clouds and 2 x 16 ground-truth labels"
grep -q "storage_identifier: sqlite3" "$dir/bag/metadata.yaml" || fail "no metadata.yaml"
if "$pn4d" batch --help >/dev/null 2>&1; then
  "$pn4d" batch --bag "$dir/bag" --window 8 --overlap 2 --labels-out "$dir/labels" \
    >"$dir/batch.md" 2>/dev/null || fail "batch --bag"
  grep -q "^| /synth4d_1/points | 16 | 3 |" "$dir/batch.md" || fail "batch --bag table: $(cat "$dir/batch.md")"
  [ "$(sqlite3 "$dir/labels/labels_0.db3" "SELECT COUNT(*) FROM messages;")" = 32 ] \
    || fail "the labels bag does not hold one label per frame"
fi

"$pn4d" view --data "$dir/d.h5" --episode 2 --out "$dir/v.png" 2>/dev/null || fail "view"
# A PNG starts with \x89PNG.
[ "$(head -c 4 "$dir/v.png" | tail -c 3)" = "PNG" ] || fail "view did not write a PNG"

expect_misuse() {
  local out rc=0
  out=$("$@" 2>&1) || rc=$?
  [ "$rc" -ne 0 ] || fail "exit 0 on misuse: $*"
  [ "$(printf '%s\n' "$out" | grep -c .)" -le 2 ] || fail "more than one line of complaint: $out"
}
expect_misuse "$pn4d" synth --episodes 2
expect_misuse "$pn4d" synth --out "$dir/y.h5" --bag "$dir/ybag"
expect_misuse "$pn4d" synth --bag "$dir/bag" --episodes 1
expect_misuse "$pn4d" synth --out "$dir/x.h5" --frames 3
expect_misuse "$pn4d" synth --out "$dir/x.h5" --tasks juggle
expect_misuse "$pn4d" synth --out "$dir/x.h5" --lidar --points 0
expect_misuse "$pn4d" view --data "$dir/d.h5" --episode 3 --out "$dir/y.png"
expect_misuse "$pn4d" view --data "$dir/absent.h5" --out "$dir/y.png"
"$pn4d" synth --help | grep -q -- "--lidar" || fail "synth --help"
"$pn4d" view --help | grep -q -- "--episode" || fail "view --help"
echo "cli_test: ok"
