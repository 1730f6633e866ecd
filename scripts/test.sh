#!/usr/bin/env bash
# Sets up and runs every test: installs the Debian packages, builds
# (Release, -Wall -Wextra -Werror), checks formatting, runs ctest. Tests that
# open DDS participants run inside private network namespaces (ctest wraps
# them with scripts/netns-exec.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/check-format.sh"
"$root/scripts/check-layout.sh"
"$root/scripts/build.sh"
cd "${PN4D_BUILD_DIR:-$root/build}"
ctest --output-on-failure -j "${PN4D_TEST_JOBS:-2}" --timeout 600
