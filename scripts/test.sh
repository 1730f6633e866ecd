#!/usr/bin/env bash
# Sets up and runs every test: installs the Debian packages, builds
# (Release, -Wall -Wextra -Werror), checks formatting, runs ctest, and
# with PN4D_CONTAINER_TEST=1 builds and runs the container image. Tests that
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
# PN4D_CONTAINER_TEST=1: then the container image, built from this checkout
# and run as an operator would (docs/deploy.md, section 7): the compose
# fleet, a replica killed and restarted, the Kubernetes Deployment under
# podman. About 10 minutes cold on a quiet machine; on in CI (.ci/run).
if [ "${PN4D_CONTAINER_TEST:-0}" = 1 ]; then "$root/scripts/container-test.sh"; fi
# PN4D_CI_FUZZ_SECONDS=N: each libFuzzer harness for N seconds
# (scripts/fuzz.sh; a clang build of its own, docs/design/hostile-input.md
# has the cost); CI sets 20. Every harness but fuzz_hoi4d_h5: libhdf5 1.10
# itself overflows and hangs on some corrupt files, which pn4d cannot fix
# (docs/design/hostile-input.md, "Found and not fixed"), so it would fail
# runs at random; scripts/fuzz.sh runs it when asked.
if [ -n "${PN4D_CI_FUZZ_SECONDS:-}" ]; then
  "$root/scripts/fuzz.sh" "$PN4D_CI_FUZZ_SECONDS" fuzz_pointcloud2 fuzz_point_frame \
    fuzz_batch_request fuzz_model_file fuzz_model_config fuzz_serve_config fuzz_train_config \
    fuzz_recording fuzz_stamps
fi
