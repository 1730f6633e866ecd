#!/usr/bin/env bash
# Sets up pn4d and runs its main job: installs the Debian packages, builds
# (Release), generates a held-out Synth4D split and runs `pn4d infer` over it
# with the shipped online action-segmentation model, printing labels,
# per-frame timing and the metrics.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/build.sh"
bin="${PN4D_BUILD_DIR:-$root/build}/bin"
out="$root/out"
mkdir -p "$out"
data="$out/synth4d_demo.h5"
model="$root/models/action_seg_online_small.pn4d"
if [ ! -f "$model" ]; then
  echo "run.sh: no shipped model at $model; using an untrained one (labels are meaningless)"
  model="$out/untrained_small.pn4d"
  "$bin/pn4d" init-model --preset small --out "$model"
fi
"$bin/pn4d" synth --out "$data" --episodes 4 --frames 150 --points 1024 --seed 20261213
"$bin/pn4d" infer --model "$model" --data "$data" --mode online
