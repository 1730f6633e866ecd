# pn4d-serve and the pn4d tools on Debian 12, built from this repository.
# Build:  docker build -f docker/Dockerfile -t pn4d:latest .
# Portable image: no -march=native (PN4D_NATIVE=OFF); no trainer.
FROM debian:12 AS build
WORKDIR /src
COPY scripts/install-deps.sh scripts/install-deps.sh
RUN apt-get update -qq && bash scripts/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . .
RUN cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPN4D_NATIVE=OFF \
      -DPN4D_BUILD_TRAIN=OFF \
 && ninja -C build pn4d-serve pn4d

FROM debian:12-slim
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libfastrtps2.9 libfastcdr1 libprotobuf32 libspdlog1.10 libgomp1 libhdf5-103-1 \
 && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/build/bin/pn4d-serve /src/build/bin/pn4d /usr/local/bin/
COPY config /opt/pn4d/config
COPY models /opt/pn4d/models
WORKDIR /opt/pn4d
# Presets, profiles and models: common/data_path.h searches here first.
ENV PN4D_DATA_PATH=/opt/pn4d
# Labels, telemetry and batch are DDS; nothing listens on a TCP port.
USER 65534:65534
ENTRYPOINT ["pn4d-serve"]
CMD ["--config", "config/serve.textproto"]
