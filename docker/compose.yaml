# The demo: the service, three replaying robots and a monitor, on one host.
# DDS over shared memory needs a shared IPC namespace and /dev/shm; the
# pn4d_shm profile keeps every participant off the network.
#   docker compose -f docker/compose.yaml up
x-pn4d: &pn4d
  image: pn4d:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  ipc: shareable
  shm_size: 512m

services:
  serve:
    <<: *pn4d
    command: ["--config", "config/serve.textproto", "--dds-profile", "pn4d_shm",
              "--model", "models/synth4d_small_online.pn4d",
              "--offline-model", "models/synth4d_small_offline.pn4d"]
    stop_signal: SIGTERM
    stop_grace_period: 10s

  robots:
    <<: *pn4d
    ipc: "service:serve"
    depends_on: [serve]
    entrypoint: ["pn4d"]
    command: ["replay", "--robots", "3", "--rate", "15", "--episodes", "20",
              "--dds-profile", "pn4d_shm"]

  monitor:
    <<: *pn4d
    ipc: "service:serve"
    depends_on: [serve]
    entrypoint: ["pn4d"]
    command: ["monitor", "--dds-profile", "pn4d_shm"]
    tty: true
