# Debian's Prometheus server, for the fleet in a box (docker/compose.yaml),
# built locally like the pn4d image (no registry needed). Elsewhere any
# Prometheus image will do: mount docker/prometheus.yml into it.
FROM debian:12-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends prometheus \
 && rm -rf /var/lib/apt/lists/* /usr/share/doc /usr/share/man
USER 65532:65532
ENTRYPOINT ["prometheus"]
CMD ["--config.file=/etc/prometheus/prometheus.yml", "--storage.tsdb.path=/prometheus"]
