#!/usr/bin/env bash
# Fails when a folder includes one it must not stand on (docs/design.md has
# the map): clients/ never includes service/ (both stand on wire/), datasets/
# never includes engine/, train/ or the DDS layers (it stands on common/
# alone), common/ includes no other pn4d folder, the engine knows nothing of
# DDS, the service nothing of libtorch.
# Usage: check-layout.sh [ROOT]   (ROOT: a git work tree; default this one)
set -euo pipefail
cd "${1:-$(dirname "${BASH_SOURCE[0]}")/..}"

# folder:forbidden-include-prefixes
rules=(
  "clients:service/"
  "datasets:engine/ train/ service/ wire/ clients/"
  "common:engine/ datasets/ train/ service/ wire/ clients/ cli/"
  "engine:datasets/ train/ service/ wire/ clients/"
  "wire:engine/ datasets/ train/ service/ clients/"
  "service:train/ clients/"
)
failed=0
for rule in "${rules[@]}"; do
  folder=${rule%%:*}
  for prefix in ${rule#*:}; do
    hits=$(git grep -nE "^#include \"${prefix}" -- "${folder}/" || true)
    if [ -n "$hits" ]; then
      echo "check-layout: ${folder}/ must not include ${prefix} (docs/design.md, the folder map):"
      echo "$hits" | sed 's/^/  /'
      failed=1
    fi
  done
done
# Generated DDS types are wire/'s; only wire/, service/, clients/, bench/ and tests/ see them.
hits=$(git grep -nE '^#include "(pn4d_(frames|labels|telemetry|batch)|sensor_msgs_pointcloud2)' -- engine/ datasets/ common/ train/ || true)
if [ -n "$hits" ]; then
  echo "check-layout: DDS types included outside the DDS layers:"
  echo "$hits" | sed 's/^/  /'
  failed=1
fi
if [ "$failed" -ne 0 ]; then exit 1; fi
echo "check-layout: ${#rules[@]} folder rules hold"
