# Prometheus for the fleet in a box (docker/compose.yaml): every replica's
# /metrics (pn4d-serve --metrics-port 9464), by service name on the
# project's network.
global:
  scrape_interval: 2s
  scrape_timeout: 1s
scrape_configs:
  - job_name: pn4d-serve
    static_configs:
      - targets: ["r0:9464", "r1:9464", "r2:9464"]
