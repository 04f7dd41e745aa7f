# syntax=docker/dockerfile:1
# markerfill: build with the same script and CMake options as CI, run markerfilld as non-root.
#   docker build -f docker/Dockerfile -t markerfill .        (from the repository root)
#   docker run --rm -p 5555:5555 -p 5556:5556 -v $PWD/docker/keys:/etc/markerfill/keys:ro markerfill
# Config: /etc/markerfill/markerfilld.json (a volume; mount your own to change it). It binds
# 0.0.0.0 with CURVE: mount the keys at /etc/markerfill/keys (server.key, clients.pub; see
# docker/compose.yaml for making them), or mount a config with "insecure": true instead.

FROM debian:12 AS build
ARG RUN_TESTS=1
WORKDIR /src
# Dependencies first, so editing sources does not reinstall them.
COPY scripts/install-deps scripts/install-deps
RUN scripts/install-deps && rm -rf /var/lib/apt/lists/*
COPY . .
# scripts/build = cmake -G Ninja -DCMAKE_BUILD_TYPE=Release -DMARKERFILL_WERROR=ON into build/.
# An image runs on other machines than the one that built it: generic CPU, not -march=native
# (override with --build-arg NATIVE=ON when building where it runs).
ARG NATIVE=OFF
RUN scripts/build -DMARKERFILL_BUILD_BENCHMARKS=OFF -DMARKERFILL_NATIVE="$NATIVE"
RUN if [ "$RUN_TESTS" = 1 ]; then ctest --test-dir build --output-on-failure -j"$(nproc)"; fi
RUN install -D -m 0755 build/server/markerfilld /out/usr/local/bin/markerfilld \
 && install -D -m 0755 build/clients/markerfill /out/usr/local/bin/markerfill \
 && install -D -m 0644 docker/markerfilld.json /out/etc/markerfill/markerfilld.json \
 && install -D -m 0644 tests/data/ktk_derrick_tennis-serve-nan.c3d \
      /out/usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d \
 && install -D -m 0644 tests/data/LICENSES/* -t /out/usr/share/markerfill/samples/LICENSES/ \
 && install -D -m 0644 server/markerfilld.example.json \
      /out/usr/share/markerfill/markerfilld.example.json

FROM debian:12-slim AS runtime
# Shared libraries only (Eigen, Boost.Asio, cppzmq, CLI11 and nlohmann_json are header-only).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libzmq5 libspdlog1.10 libfmt9 liblo7 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --home-dir /nonexistent --shell /usr/sbin/nologin markerfill \
 && mkdir -p /data && chown markerfill:markerfill /data
COPY --from=build /out/ /
VOLUME ["/etc/markerfill", "/data"]
USER markerfill:markerfill
EXPOSE 5555 5556
ENTRYPOINT ["markerfilld"]
CMD ["--config", "/etc/markerfill/markerfilld.json"]
