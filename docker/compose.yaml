# A fleet in a box (docs/deploy.md): a Fast DDS discovery server, three
# pn4d-serve replicas sharing the streams, robots replaying Synth4D, the
# live monitor, and Prometheus scraping every replica's /metrics.
#   docker compose -f docker/compose.yaml up --build     (Docker)
#   podman-compose -f docker/compose.yaml up -d          (podman, after
#       podman build -f docker/Dockerfile -t pn4d:latest .; see
#       scripts/container-test.sh, which runs it inside a private network
#       namespace)
# Every service shares the host's network stack (network_mode: host), so
# that DDS and the metrics ports meet on one loopback whatever the compose
# implementation does with networks (podman-compose 1.0.3 gives each
# service a bridge of its own). The DDS profile is pn4d_udp, UDP without
# shared memory: containers have separate IPC namespaces, which shared
# memory cannot cross. Discovery goes through the discovery server, not
# multicast. PN4D_DOMAIN picks the DDS domain (0).
x-pn4d: &pn4d
  image: pn4d:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  network_mode: host
  read_only: true
  tmpfs: [/tmp]

services:
  discovery:
    <<: *pn4d
    entrypoint: ["pn4d"]
    command: ["discovery", "--id", "0", "--listen", "127.0.0.1:11811",
              "--domain", "${PN4D_DOMAIN:-0}"]

  r0: &replica
    <<: *pn4d
    depends_on: [discovery]
    # SIGTERM: the replica hands its streams over, drains, exits 0.
    stop_signal: SIGTERM
    stop_grace_period: 15s
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r0",
              "--metrics-port", "9464", "--dds-profile", "pn4d_udp",
              "--discovery-server", "127.0.0.1:11811", "--domain", "${PN4D_DOMAIN:-0}"]
  r1:
    <<: *replica
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r1",
              "--metrics-port", "9465", "--dds-profile", "pn4d_udp",
              "--discovery-server", "127.0.0.1:11811", "--domain", "${PN4D_DOMAIN:-0}"]
  r2:
    <<: *replica
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r2",
              "--metrics-port", "9466", "--dds-profile", "pn4d_udp",
              "--discovery-server", "127.0.0.1:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  # Six robots replay 64-frame Synth4D episodes; the table at the end says
  # how many frames each sent and how many were labelled. Run it again with
  # `docker compose start robots` (podman: `podman start -a` its container).
  robots:
    <<: *pn4d
    depends_on: [r0, r1, r2]
    entrypoint: ["pn4d"]
    command: ["replay", "--robots", "6", "--rate", "10", "--episodes", "2", "--frames", "64",
              "--points", "1024", "--dds-profile", "pn4d_udp",
              "--discovery-server", "127.0.0.1:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  monitor:
    <<: *pn4d
    depends_on: [r0, r1, r2]
    entrypoint: ["pn4d"]
    command: ["monitor", "--timeout", "600", "--dds-profile", "pn4d_udp",
              "--discovery-server", "127.0.0.1:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  prometheus:
    image: pn4d-prometheus:latest
    build:
      context: ..
      dockerfile: docker/prometheus.Dockerfile
    network_mode: host
    read_only: true
    tmpfs: [/prometheus]
    volumes: ["./prometheus.yml:/etc/prometheus/prometheus.yml:ro"]
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus",
              "--web.listen-address=127.0.0.1:9090"]
