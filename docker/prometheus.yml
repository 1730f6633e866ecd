# Prometheus for the fleet in a box (docker/compose.yaml): every replica's
# /metrics (pn4d-serve --metrics-port), on the shared host network.
global:
  scrape_interval: 2s
  scrape_timeout: 1s
scrape_configs:
  - job_name: pn4d-serve
    static_configs:
      - targets: ["127.0.0.1:9464", "127.0.0.1:9465", "127.0.0.1:9466"]
