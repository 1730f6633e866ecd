#!/usr/bin/env bash
# Installs every Debian 12 package pn4d needs, and only those that are missing.
# Idempotent: a second run installs nothing. Needs root (or sudo).
set -euo pipefail

packages=(
  # toolchain
  g++ cmake ninja-build clang-format pkg-config git python3
  # engine
  libeigen3-dev protobuf-compiler libprotobuf-dev libspdlog-dev libcli11-dev
  # tests and benchmarks
  libgtest-dev libgmock-dev libbenchmark-dev
  # datasets and plots; ROS 2 bags (rosbag2's sqlite3 layout) and their tests' sqlite3 CLI
  libhdf5-dev gnuplot-nox libsqlite3-dev sqlite3
  # trainer: libtorch falls back to the reference BLAS without OpenBLAS (12x slower)
  libtorch-dev libopenblas0-pthread
  # service
  libfastrtps-dev fastddsgen default-jre-headless libconcurrentqueue-dev iproute2 util-linux
  # service: /healthz, /readyz, /metrics; its test scrapes with a real Prometheus
  prometheus-cpp-dev prometheus curl
  # deployment: the Kubernetes manifests checked against the API schema
  python3-yaml python3-kubernetes
  # service tests: a second DDS vendor for interop; iptables for the loss
  # rules of the reliability tests (in their own network namespace)
  cyclonedds-dev cyclonedds-tools iptables
  # DDS Security: scripts/pki.sh makes the PKI, wire/ verifies credentials,
  # the security test runs a robot with its clock back
  openssl libssl-dev faketime
  # fuzzing (scripts/fuzz.sh): clang with libFuzzer and its OpenMP
  clang libclang-rt-dev libomp-dev
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
