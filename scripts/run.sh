#!/usr/bin/env bash
# Sets up pn4d and runs its main job: installs the Debian packages, builds
# (Release), then
#  1. `pn4d infer` over a held-out Synth4D split with the shipped online
#     model: labels per episode, per-frame step time, the metrics;
#  2. the service demo inside a private network namespace: `pn4d-serve` on
#     the shipped model, four robots replaying the same split over DDS, the
#     live `pn4d monitor` table, the replay's online accuracy per robot, and
#     a clean SIGINT shutdown.
# PN4D_MODEL overrides the online model file.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/build.sh"
bin="${PN4D_BUILD_DIR:-$root/build}/bin"
out="$root/out"
mkdir -p "$out"
cd "$root"

model="${PN4D_MODEL:-$root/models/synth4d_small_online.pn4d}"
if [ ! -f "$model" ]; then
  echo "run.sh: no shipped model at $model; using an untrained one (labels are meaningless)"
  model="$out/untrained_small.pn4d"
  "$bin/pn4d" init-model --preset small --out "$model"
fi
# The held-out test split of the shipped small models (docs/results.md):
# Synth4D seed 2026, episodes from 504 on, 128 frames of 1024 points.
split=(--seed 2026 --first-episode 504 --frames 128 --points 1024)
data="$out/synth4d_heldout.h5"
"$bin/pn4d" synth --out "$data" --episodes 8 "${split[@]}"

echo
echo "== pn4d infer: online, frame by frame =="
"$bin/pn4d" infer --model "$model" --data "$data" --mode online

echo
echo "== service demo: pn4d-serve, 4 robots replaying over DDS, pn4d monitor =="
"$root/scripts/netns-exec.sh" bash -c '
  set -euo pipefail
  bin="$1"; model="$2"; shift 2
  P=(--dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_shm)
  "$bin/pn4d-serve" -c config/serve.textproto -m "$model" "${P[@]}" --log-level warn & serve=$!
  "$bin/pn4d" replay --robots 4 --rate 15 --episodes 2 "$@" "${P[@]}" >out/replay.md 2>out/replay.log & replay=$!
  "$bin/pn4d" monitor --count 6 "${P[@]}"
  wait "$replay"
  cat out/replay.md
  kill -INT "$serve"
  wait "$serve"
  echo "pn4d-serve exited cleanly"
' demo "$bin" "$model" "${split[@]}"
