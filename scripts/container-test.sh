#!/usr/bin/env bash
# Builds and runs pn4d's container image here, with Debian's podman, as an
# operator would (docs/deploy.md), and checks it:
#   setup    podman, runc, podman-compose, buildah, debootstrap; their config
#            (runc, cgroupfs, vfs, no default ulimits); a debootstrap minbase
#            bookworm imported as debian:12 and debian:12-slim (no registry
#            is reachable from these machines). Idempotent.
#   image    podman build of docker/Dockerfile from this checkout (a host
#            build/ stays out: .dockerignore); what it adds above its base.
#   infer    `pn4d infer` on the shipped model inside the image (read-only
#            root, non-root) and outside it: the metrics agree within 0.2 pt.
#   compose  docker/compose.yaml inside a private network namespace: the
#            replicas, robots and Prometheus up; every frame labelled;
#            Prometheus scrapes the three and counts at least the labels; a
#            replica killed mid-run, labels go on (>= 80% of that run's
#            frames); restarted, it rejoins and every frame is labelled;
#            down.
#   kube     `podman kube play` of deploy/k8s/ (ConfigMap, discovery server,
#            the Deployment): /readyz 200, every frame labelled.
# With no step named, all of them in that order. Needs root.
#   scripts/container-test.sh [setup|image|infer|compose|kube]...
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
image="${PN4D_IMAGE:-localhost/pn4d:latest}"
state=/var/lib/pn4d-containers
bin="${PN4D_BUILD_DIR:-$root/build}/bin"
log() { echo "container-test: $*" >&2; }
fail() { echo "container-test: FAIL: $*" >&2; exit 1; }
now() { date +%s.%N; }
took() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.0f", b - a }'; }
export CONTAINERS_CONF="$state/containers.conf" CONTAINERS_STORAGE_CONF="$state/storage.conf"

setup() {
  # dnsname: containers on a compose project's network find each other by
  # service name (the discovery server, Prometheus's targets); catatonit:
  # the pause process of a pod's infra container (podman kube play).
  local packages=(podman runc podman-compose buildah debootstrap
    golang-github-containernetworking-plugin-dnsname catatonit) missing=()
  for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if [ ${#missing[@]} -gt 0 ]; then
    log "installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}"
  fi
  mkdir -p "$state"
  # crun and runc refuse podman's default nofile (1048576) above this
  # machine's hard limit. The settings are this script's own files, named
  # by CONTAINERS_CONF and CONTAINERS_STORAGE_CONF (exported above), which
  # podman-compose's plain `podman` calls inherit: /etc/containers is left
  # as the machine's operator has it.
  cat >"$CONTAINERS_CONF" <<'CONF'
# Written by pn4d scripts/container-test.sh
[containers]
default_ulimits = []
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
events_logger = "file"
tmp_dir = "/run/pn4d-containers/libpod"
CONF
  # Its own image store too (vfs: overlay does not nest in containers and
  # namespaces), so a machine whose podman uses another driver keeps its.
  cat >"$CONTAINERS_STORAGE_CONF" <<'CONF'
# Written by pn4d scripts/container-test.sh
[storage]
driver = "vfs"
runroot = "/run/pn4d-containers"
graphroot = "/var/lib/pn4d-containers/storage"
CONF
  if ! podman image exists docker.io/library/debian:12-slim; then
    local rootfs="$state/bookworm-minbase" start
    start=$(now)
    if [ ! -f "$rootfs/.complete" ]; then
      rm -rf "$rootfs"
      log "debootstrap --variant=minbase bookworm (a few minutes)"
      debootstrap --variant=minbase bookworm "$rootfs" http://deb.debian.org/debian >"$state/debootstrap.log" 2>&1 ||
        { tail -20 "$state/debootstrap.log"; fail "debootstrap"; }
      rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
      touch "$rootfs/.complete"
    fi
    tar -C "$rootfs" --exclude=./.complete -c . | podman import - docker.io/library/debian:12 >/dev/null
    podman tag docker.io/library/debian:12 docker.io/library/debian:12-slim
    log "base image debian:12 (= debian:12-slim) imported in $(took "$start") s"
  fi
}

image() {
  local start
  start=$(now)
  # --network host: apt inside the build reaches Debian's mirror.
  podman build --network host --pull=never -f docker/Dockerfile -t "$image" . \
    >"$state/build.log" 2>&1 || { tail -40 "$state/build.log"; fail "podman build"; }
  local base size
  base=$(podman image inspect --format '{{.Size}}' docker.io/library/debian:12-slim)
  size=$(podman image inspect --format '{{.Size}}' "$image")
  log "image $image built in $(took "$start") s: $((size / 1000000)) MB, $(((size - base) / 1000000)) MB above debian:12-slim ($((base / 1000000)) MB)"
  [ $((size - base)) -lt 120000000 ] || fail "the image adds $(((size - base) / 1000000)) MB, over 120 MB"
}

# podman run as the image runs in production: read-only root, its own user,
# no network of its own (inside a private namespace, its loopback).
run_ro() { podman run --rm --read-only --network host "$@"; }

infer() {
  [ -x "$bin/pn4d" ] || fail "no host build at $bin (scripts/build.sh)"
  local tmp
  tmp=$(mktemp -d)
  # The held-out split of the shipped models (scripts/run.sh).
  "$bin/pn4d" synth --out "$tmp/heldout.h5" --episodes 8 --seed 2026 --first-episode 504 \
    --frames 128 --points 1024 >/dev/null
  chmod -R a+rX "$tmp"
  # No --model: the shipped online model, found where it is installed.
  local args=(infer --mode online --json)
  "$bin/pn4d" "${args[@]}" --data "$tmp/heldout.h5" >"$tmp/host.txt"
  unshare -n podman run --rm --read-only --network none -v "$tmp:/data:ro" --entrypoint pn4d \
    "$image" "${args[@]}" --data /data/heldout.h5 >"$tmp/image.txt" 2>"$tmp/image.err" ||
    { cat "$tmp/image.err"; fail "pn4d infer in the image"; }
  python3 - "$tmp/host.txt" "$tmp/image.txt" <<'EOF'
import json, sys
host, image = (json.load(open(p)) for p in sys.argv[1:3])
hm, im = host["metrics"], image["metrics"]
worst = max(abs(hm[k] - im[k]) for k in hm)
labels = sum(len(e["labels"]) for e in host["episodes"])
differ = sum(a != b for he, ie in zip(host["episodes"], image["episodes"])
             for a, b in zip(he["labels"], ie["labels"]))
print("container-test: pn4d infer, host / image: " +
      ", ".join(f"{k} {hm[k]:.3f} / {im[k]:.3f}" for k in hm) +
      f"; largest difference {worst:.3f} pt; {differ} of {labels} frame labels differ",
      file=sys.stderr)
if worst > 0.2:
    sys.exit("container-test: FAIL: image and host differ by more than 0.2 pt")
EOF
  rm -rf "$tmp"
}

# In a private network namespace: only its loopback, multicast on.
in_netns() { unshare -n bash -c 'ip link set lo up && ip link set lo multicast on && exec "$@"' in_netns "$@"; }

# The total row of a `pn4d replay` table: "sent labelled".
replay_total() { awk -F'|' '$2 ~ /^ total / { gsub(/ /, "", $3); gsub(/ /, "", $4); print $3, $4 }' "$1"; }

wait_ready() {  # wait_ready ADDRESS:PORT...: every /readyz answers 200 within 90 s
  local p
  for p in "$@"; do
    for _ in $(seq 180); do
      [ "$(curl -s -o /dev/null -w '%{http_code}' "http://$p/readyz")" = 200 ] && continue 2
      sleep 0.5
    done
    return 1
  done
}

prom_query() {  # prom_query PROMQL: the single result's value, or empty
  curl -s -G "http://${prometheus:-127.0.0.1:9090}/api/v1/query" --data-urlencode "query=$1" | python3 -c '
import json, sys
r = json.load(sys.stdin)["data"]["result"]
print(r[0]["value"][1] if len(r) == 1 else "")'
}

compose() {
  podman image exists "$image" || fail "no image $image (run the image step)"
  if ! podman image exists localhost/pn4d-prometheus:latest; then
    local start
    start=$(now)
    podman build --network host --pull=never -f docker/prometheus.Dockerfile \
      -t localhost/pn4d-prometheus:latest . >"$state/build-prometheus.log" 2>&1 ||
      { tail -20 "$state/build-prometheus.log"; fail "podman build of docker/prometheus.Dockerfile"; }
    log "image pn4d-prometheus built in $(took "$start") s"
  fi
  in_netns bash "$root/scripts/container-test.sh" compose-in-netns
}

# The compose fleet, run by `compose` inside its private network namespace.
compose_in_netns() {
  local sent labelled
  # Globals: the EXIT trap runs after this function returns.
  p=pn4dbox
  tmp=$(mktemp -d)
  export PN4D_DOMAIN=0
  pc() { podman-compose -p "$p" -f docker/compose.yaml "$@"; }
  # Each container's log is kept in $state/compose-logs for a failed run.
  keep_logs() {
    rm -rf "$state/compose-logs" && mkdir -p "$state/compose-logs"
    local c
    for c in discovery r0 r1 r2 robots monitor prometheus; do
      podman logs "${p}_${c}_1" >"$state/compose-logs/$c.log" 2>&1 || true
    done
  }
  trap 'keep_logs; pc down -t 20 >/dev/null 2>&1 || true; rm -rf "$tmp"' EXIT
  # A network left from an earlier run may predate the dnsname plugin.
  podman network rm -f "${p}_default" >/dev/null 2>&1 || true
  pc up -d >"$tmp/up.log" 2>&1 || { cat "$tmp/up.log"; fail "podman-compose up"; }
  address() { podman inspect --format '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}' "${p}_$1_1"; }
  wait_ready "$(address r0):9464" "$(address r1):9464" "$(address r2):9464" ||
    { podman logs "${p}_r0_1" 2>&1 | tail -20 || true; fail "a replica never became ready"; }
  local prometheus
  prometheus="$(address prometheus):9090"
  # The robots' first run started with the replicas, before they settled:
  # it is not checked. Each later run is.
  podman wait "${p}_robots_1" >/dev/null
  run_robots() {  # run_robots NAME: one more run of the robots service; its table in $tmp/NAME
    podman start -a "${p}_robots_1" >"$tmp/$1" 2>"$tmp/$1.err" || true
    read -r sent labelled < <(replay_total "$tmp/$1") || true
    [ -n "${sent:-}" ] || { cat "$tmp/$1.err"; fail "robots ($1): no replay table"; }
  }
  local gaps0 lost0 gaps lost
  gaps0=$(prom_query 'sum(pn4d_seq_gaps_total)')
  lost0=$(prom_query 'sum(pn4d_dds_samples_lost_total)')
  run_robots all-three
  sleep 4  # a telemetry period and a scrape
  gaps=$(prom_query 'sum(pn4d_seq_gaps_total)')
  lost=$(prom_query 'sum(pn4d_dds_samples_lost_total)')
  log "compose: replicas saw $((${gaps:-0} - ${gaps0:-0})) seq gaps, DDS reported $((${lost:-0} - ${lost0:-0})) samples lost"
  [ "$sent" = "$labelled" ] || {
    cat "$tmp/all-three" "$tmp/all-three.err"
    for r in r0 r1 r2; do podman logs "${p}_${r}_1" 2>&1 | grep -v '\[info\]' | tail -5; done
    fail "three replicas: $labelled of $sent frames labelled"
  }
  log "compose: three replicas: $labelled of $sent frames labelled"
  local up="" processed=""
  for _ in $(seq 30); do
    up=$(prom_query 'count(up{job="pn4d-serve"} == 1)')
    [ "$up" = 3 ] && break
    sleep 1
  done
  [ "$up" = 3 ] || fail "Prometheus scrapes $up of 3 replicas"
  for _ in $(seq 30); do
    processed=$(prom_query 'sum(pn4d_frames_processed_total{job="pn4d-serve"})')
    [ -n "$processed" ] && [ "${processed%.*}" -ge "$labelled" ] && break
    sleep 1
  done
  [ -n "$processed" ] && [ "${processed%.*}" -ge "$labelled" ] ||
    fail "Prometheus's frames processed ($processed) below the $labelled the robots counted"
  log "compose: Prometheus scrapes 3 replicas; frames processed over all runs: $processed"
  # A replica dies in the middle of a run: its streams resume at the others
  # within the lease; the frames of that moment may go unlabelled. It dies
  # once the robots have matched all three and the replicas have processed
  # 20 of the run's frames (a second), not after a fixed time: under load,
  # discovery alone can outlast one, and a robot still waiting for three
  # replicas when one dies never starts.
  local before done_now
  before=$(prom_query 'sum(pn4d_frames_processed_total{job="pn4d-serve"})')
  podman start -a "${p}_robots_1" >"$tmp/kill" 2>"$tmp/kill.err" &
  local robots=$!
  for _ in $(seq 120); do
    done_now=$(prom_query 'sum(pn4d_frames_processed_total{job="pn4d-serve"})')
    [ -n "$done_now" ] && [ "${done_now%.*}" -ge $((${before%.*} + 20)) ] && break
    sleep 0.5
  done
  podman kill "${p}_r2_1" >/dev/null
  wait "$robots" || true
  read -r sent labelled < <(replay_total "$tmp/kill") || true
  [ -n "${sent:-}" ] && [ $((labelled * 10)) -ge $((sent * 8)) ] ||
    { cat "$tmp/kill" "$tmp/kill.err"; fail "replica killed mid-run: only $labelled of $sent frames labelled"; }
  log "compose: r2 killed mid-run: $labelled of $sent frames labelled"
  # The replica comes back (as a restarted pod would) and rejoins.
  podman start "${p}_r2_1" >/dev/null
  wait_ready "$(address r2):9464" || fail "r2 restarted but never ready"
  run_robots rejoined
  [ "$sent" = "$labelled" ] || { cat "$tmp/rejoined"; fail "r2 rejoined: $labelled of $sent frames labelled"; }
  log "compose: r2 restarted and rejoined: $labelled of $sent frames labelled"
  pc down -t 20 >"$tmp/down.log" 2>&1 || { cat "$tmp/down.log"; fail "podman-compose down"; }
}

kube() {
  podman image exists "$image" || fail "no image $image (run the image step)"
  [ -x "$bin/pn4d" ] || fail "no host build at $bin (scripts/build.sh)"
  local tmp
  tmp=$(mktemp -d)
  # podman kube play makes pods, not Services: the Services are left out,
  # and the service finds the discovery server's pod by its address, which
  # is known once it runs (kube_in_netns).
  /usr/bin/python3 - "$tmp" deploy/k8s/pn4d-config.yaml deploy/k8s/pn4d-discovery.yaml \
    deploy/k8s/pn4d-serve.yaml <<'PY'
import sys, yaml
docs = [d for f in sys.argv[2:] for d in yaml.safe_load_all(open(f)) if d and d["kind"] != "Service"]
discovery = [d for d in docs if d["metadata"]["name"] == "pn4d-discovery"]
serve = [d for d in docs if d["metadata"]["name"] != "pn4d-discovery"]
open(sys.argv[1] + "/discovery.yaml", "w").write(yaml.safe_dump_all(discovery))
open(sys.argv[1] + "/serve.yaml", "w").write(yaml.safe_dump_all(serve))
PY
  in_netns bash "$root/scripts/container-test.sh" kube-in-netns "$tmp"
  rm -rf "$tmp"
}

kube_in_netns() {
  kube_dir="$1"
  local dir="$1" sent labelled
  trap 'podman kube down "$kube_dir/serve.yaml" >/dev/null 2>&1 || true
        podman kube down "$kube_dir/discovery.yaml" >/dev/null 2>&1 || true' EXIT
  # Pods an interrupted run left behind.
  podman pod rm -f pn4d-discovery-pod-0 pn4d-serve-pod-0 >/dev/null 2>&1 || true
  # A pod network of its own, as a cluster's would be (dnsname on).
  podman network exists pn4d-kube || podman network create pn4d-kube >/dev/null
  pod_address() {
    podman inspect --format '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}' \
      "$(podman pod inspect --format '{{.InfraContainerID}}' "$1")"
  }
  podman kube play --network pn4d-kube "$dir/discovery.yaml" >"$dir/play.log" 2>&1 ||
    { cat "$dir/play.log"; fail "podman kube play (discovery)"; }
  local discovery serve
  discovery="$(pod_address pn4d-discovery-pod-0):11811"
  sed -i "s/pn4d-discovery:11811/$discovery/" "$dir/serve.yaml"
  podman kube play --network pn4d-kube "$dir/serve.yaml" >"$dir/play.log" 2>&1 ||
    { cat "$dir/play.log"; fail "podman kube play (pn4d-serve)"; }
  serve="$(pod_address pn4d-serve-pod-0)"
  wait_ready "$serve:9464" || { podman pod logs pn4d-serve-pod-0 2>&1 | tail -20 || true; fail "/readyz never 200"; }
  log "kube: the Deployment's pod is ready (/readyz 200 at $serve:9464)"
  timeout 120 "$bin/pn4d" replay --robots 3 --rate 10 --episodes 1 --frames 48 --points 1024 \
    --dds-profiles config/dds/pn4d_profiles.xml --dds-profile pn4d_udp \
    --discovery-server "$discovery" >"$dir/replay.md" 2>"$dir/replay.log" ||
    { cat "$dir/replay.log"; fail "replay against the kube pod"; }
  read -r sent labelled < <(replay_total "$dir/replay.md")
  [ "$sent" = "$labelled" ] || { cat "$dir/replay.md"; fail "kube: $labelled of $sent frames labelled"; }
  log "kube: $labelled of $sent frames labelled by the pod"
}

steps=("$@")
case "${steps[0]:-}" in
  compose-in-netns) compose_in_netns; exit 0 ;;
  kube-in-netns) kube_in_netns "${steps[1]}"; exit 0 ;;
esac
[ ${#steps[@]} -gt 0 ] || steps=(setup image infer compose kube)
for s in "${steps[@]}"; do
  case "$s" in
    setup | image | infer | compose | kube) t=$(now); "$s"; log "$s: $(took "$t") s" ;;
    *) echo "usage: container-test.sh [setup|image|infer|compose|kube]..." >&2; exit 2 ;;
  esac
done
