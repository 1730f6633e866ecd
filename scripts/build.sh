#!/usr/bin/env bash
# Configures and builds pn4d (Release, -Werror) into build/. Binaries land in
# build/bin/. Extra arguments go to cmake, e.g. -DPN4D_NATIVE=OFF for a
# portable build.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${PN4D_BUILD_DIR:-$root/build}"
jobs="${PN4D_JOBS:-$(nproc)}"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DPN4D_WERROR=ON "$@"
cmake --build "$build" -j "$jobs"
