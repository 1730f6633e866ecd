# A fleet in a box (docs/deploy.md): a Fast DDS discovery server, three
# pn4d-serve replicas sharing the streams, robots replaying Synth4D, the
# live monitor, and Prometheus scraping every replica's /metrics.
#   docker compose -f docker/compose.yaml up --build     (Docker)
#   podman-compose -f docker/compose.yaml up -d          (podman, after
#       podman build -f docker/Dockerfile -t pn4d:latest .; see
#       scripts/container-test.sh, which runs it inside a private network
#       namespace)
# Every service is on the project's network (a bridge: Docker's default,
# and podman-compose 1.0.3's, which cannot do host networking), each with
# its own address, found by its service name. So the DDS profile is
# pn4d_udp, UDP without shared memory (containers do not share IPC), and
# discovery goes through the discovery server by name, not multicast.
# PN4D_DOMAIN picks the DDS domain (0). From the host, reach a replica's
# /metrics at its container address, or add `ports:`.
x-pn4d: &pn4d
  image: pn4d:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
  read_only: true
  tmpfs: [/tmp]

services:
  discovery:
    <<: *pn4d
    entrypoint: ["pn4d"]
    command: ["discovery", "--id", "0", "--listen", "0.0.0.0:11811",
              "--domain", "${PN4D_DOMAIN:-0}"]

  r0: &replica
    <<: *pn4d
    depends_on: [discovery]
    # SIGTERM: the replica hands its streams over, drains, exits 0.
    stop_signal: SIGTERM
    stop_grace_period: 15s
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r0",
              "--metrics-port", "9464", "--dds-profile", "pn4d_udp",
              "--discovery-server", "discovery:11811", "--domain", "${PN4D_DOMAIN:-0}"]
  r1:
    <<: *replica
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r1",
              "--metrics-port", "9464", "--dds-profile", "pn4d_udp",
              "--discovery-server", "discovery:11811", "--domain", "${PN4D_DOMAIN:-0}"]
  r2:
    <<: *replica
    command: ["--config", "/usr/local/share/pn4d/config/serve.textproto", "--replica", "r2",
              "--metrics-port", "9464", "--dds-profile", "pn4d_udp",
              "--discovery-server", "discovery:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  # Four robots replay a 64-frame Synth4D episode each, once all three
  # replicas have matched (--replicas 3); the table at the end says how many
  # frames each sent and how many were labelled. Run it again with
  # `docker compose start robots` (podman: `podman start -a` its container).
  robots:
    <<: *pn4d
    depends_on: [r0, r1, r2]
    entrypoint: ["pn4d"]
    command: ["replay", "--robots", "4", "--rate", "5", "--episodes", "1", "--frames", "64",
              "--points", "1024", "--replicas", "3", "--dds-profile", "pn4d_udp",
              "--discovery-server", "discovery:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  monitor:
    <<: *pn4d
    depends_on: [r0, r1, r2]
    entrypoint: ["pn4d"]
    command: ["monitor", "--timeout", "600", "--dds-profile", "pn4d_udp",
              "--discovery-server", "discovery:11811", "--domain", "${PN4D_DOMAIN:-0}"]

  prometheus:
    image: pn4d-prometheus:latest
    build:
      context: ..
      dockerfile: docker/prometheus.Dockerfile
    read_only: true
    tmpfs: [/prometheus]
    volumes: ["./prometheus.yml:/etc/prometheus/prometheus.yml:ro"]
    command: ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus",
              "--web.listen-address=0.0.0.0:9090"]
