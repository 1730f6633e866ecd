# pn4d-serve and the pn4d tools on Debian 12, built from this repository
# (docs/deploy.md). The same file builds with Docker, podman or buildah:
#   docker build -f docker/Dockerfile -t pn4d:latest .
#   podman build --network host -f docker/Dockerfile -t pn4d:latest .
# Portable (PN4D_NATIVE=OFF: no -march=native); no trainer, no libtorch, no
# Cyclone DDS. .dockerignore keeps a host build/ out of the context.

FROM debian:12 AS build
# Build-time only: the compiler, fastddsgen and the Java it runs on, the -dev
# packages of the service and the tools (scripts/install-deps.sh lists what
# a full checkout needs: the trainer's libtorch, the tests' GoogleTest and
# Cyclone DDS, none of which the image builds).
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      g++ cmake ninja-build pkg-config \
      libeigen3-dev protobuf-compiler libprotobuf-dev libspdlog-dev libcli11-dev libhdf5-dev \
      libsqlite3-dev libfastrtps-dev fastddsgen default-jre-headless libconcurrentqueue-dev prometheus-cpp-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# The build folder is outside the sources, so no CMake cache from elsewhere
# can meet it; `cmake --install` lays out /usr/local/bin and
# /usr/local/share/pn4d (presets, DDS profiles, config, shipped models),
# where the binaries look for them (common/data_path.h).
RUN cmake -S . -B /tmp/build -G Ninja -DCMAKE_BUILD_TYPE=Release -DPN4D_NATIVE=OFF \
      -DPN4D_BUILD_TRAIN=OFF -DPN4D_BUILD_TESTS=OFF -DPN4D_WERROR=OFF -DCMAKE_INSTALL_PREFIX=/usr/local \
 && ninja -C /tmp/build pn4d-serve pn4d \
 && DESTDIR=/install cmake --install /tmp/build --strip

FROM debian:12-slim
# Run-time libraries only. Not gnuplot: with the image codecs its libgd pulls
# in, it would add 80 MB, so `pn4d loadgen --plots` is for a host (in the
# image, loadgen's tables and CSV work; --plots says gnuplot failed).
RUN apt-get update -qq \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
      libfastrtps2.9 libprotobuf32 libspdlog1.10 libgomp1 libhdf5-103-1 libsqlite3-0 \
      libprometheus-cpp-pull1.0 libprometheus-cpp-core1.0 libcivetweb1 \
 && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin /var/log/apt /var/log/dpkg.log \
      /usr/share/doc /usr/share/man /usr/share/info
COPY --from=build /install/usr/local /usr/local
# Not root; nothing is written inside the image (--read-only works): DDS
# shared memory lives in /dev/shm, loadgen writes where --out points.
USER 65532:65532
WORKDIR /tmp
# /healthz, /readyz, /metrics when --metrics-port (or metrics.port) is set.
EXPOSE 9464
ENTRYPOINT ["pn4d-serve"]
CMD ["--config", "/usr/local/share/pn4d/config/serve.textproto"]
