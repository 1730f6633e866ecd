# The service config of every pn4d-serve pod (docs/deploy.md), in the
# protobuf text format of config/serve.textproto (schema:
# idl/serve_config.proto); fields left out take their defaults.
# Sized for the pod's memory limit (docs/deploy.md, "Memory"):
#   limit >= max_sessions x B_stream
#          + (batch.workers + batch.queue_capacity) x batch.max_frames x (12 B x max_points + 64 B)
#          + the two model files + 256 MiB (DDS, threads, heap slack)
# B_stream is the per-stream bound the daemon logs at start ("<= N KiB per
# stream"): ring_capacity x (12 B x max_points + ~200 B) + history_max_bytes
# + engine state. Here: 64 x 13.7 MiB (13997 KiB logged) + 3 x 128 x 1.14 MiB
# + 41 MiB + 256 MiB
# = 1.6 GiB; the pods ask for 2 GiB.
apiVersion: v1
kind: ConfigMap
metadata:
  name: pn4d-serve-config
  labels: {app.kubernetes.io/part-of: pn4d}
data:
  serve.textproto: |
    # Models and DDS profiles are found in the image's /usr/local/share/pn4d.
    model: "models/synth4d_small_online.pn4d"
    offline_model: "models/synth4d_small_offline.pn4d"
    dds_profiles_file: "config/dds/pn4d_profiles.xml"
    # UDP, no shared memory: pods never share an IPC namespace.
    dds_participant_profile: "pn4d_udp"
    # Multicast rarely crosses a pod network: the discovery server does.
    discovery_servers: "pn4d-discovery:11811"
    pipeline {
      workers: 2
      max_points: 100000
      max_sessions: 64
      ring_capacity: 8
      history_max_bytes: 4194304
    }
    batch { workers: 1 queue_capacity: 2 max_frames: 128 }
    # /healthz and /readyz for the probes, /metrics for Prometheus.
    metrics { port: 9464 address: "0.0.0.0" }
    drain_timeout_ms: 5000
