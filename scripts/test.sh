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
# Opt-in: each libFuzzer harness for this many seconds (scripts/fuzz.sh;
# a clang build of its own, docs/design/hostile-input.md has the cost).
if [ -n "${PN4D_CI_FUZZ_SECONDS:-}" ]; then "$root/scripts/fuzz.sh" "$PN4D_CI_FUZZ_SECONDS"; fi
