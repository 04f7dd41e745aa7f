# syntax=docker/dockerfile:1
# markerfill: build with the same script and CMake options as CI, run as the non-root user
# markerfill (uid 10001). The runtime image has markerfilld, the markerfill CLI (keygen, fill,
# replay, record, view with its page) and the Python package.
#   docker build -f docker/Dockerfile -t markerfill .                 (from the repository root)
#   docker build -f docker/Dockerfile --target test .                 (also runs the test suite)
# Keys and configuration are never part of the build context (Dockerfile.dockerignore) or of an
# image layer: make the keys into the `keys` volume with the image itself (docker/compose.yaml).
# Config: /etc/markerfill/markerfilld.json; it binds 0.0.0.0 with CURVE, keys in
# /etc/markerfill/keys (server.key, clients.pub), or mount a config with "insecure": true.

FROM debian:12 AS build
WORKDIR /src
# Dependencies first, so editing sources does not reinstall them.
COPY scripts/install-deps scripts/install-deps
RUN scripts/install-deps && rm -rf /var/lib/apt/lists/*
COPY . .
# Now with the sources: the npm packages of the viewer's page (three.js), from the lock file.
RUN scripts/install-deps
# An image runs on other machines than the one that built it: generic CPU, not -march=native
# (override with --build-arg NATIVE=ON when building where it runs).
ARG NATIVE=OFF
RUN scripts/build -DMARKERFILL_BUILD_BENCHMARKS=OFF -DMARKERFILL_BUILD_TESTS=OFF \
      -DMARKERFILL_NATIVE="$NATIVE" \
 && DESTDIR=/out cmake --install build --prefix /usr/local >/dev/null \
 && install -D -m 0644 docker/markerfilld.json /out/etc/markerfill/markerfilld.json \
 && install -D -m 0644 tests/data/ktk_derrick_tennis-serve-nan.c3d \
      /out/usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d \
 && install -D -m 0644 tests/data/LICENSES/* -t /out/usr/share/markerfill/samples/LICENSES/ \
 && install -D -m 0644 server/markerfilld.example.json \
      /out/usr/share/markerfill/markerfilld.example.json

# Not part of the default build: `docker build --target test` builds the test suite (browser
# test included) and runs it, as CI does.
FROM build AS test
ARG NATIVE=OFF
RUN scripts/build -DMARKERFILL_BUILD_BENCHMARKS=OFF -DMARKERFILL_BUILD_TESTS=ON \
      -DMARKERFILL_NATIVE="$NATIVE" \
 && ctest --test-dir build --output-on-failure -j"$(nproc)"

FROM debian:12-slim AS runtime
# Shared libraries (Eigen, Boost.Asio, cppzmq, CLI11 and nlohmann_json are header-only) and the
# Python package's interpreter, numpy, pyzmq and redis-py (for redis:// endpoints).
RUN apt-get update \
 && apt-get install -y --no-install-recommends libzmq5 libspdlog1.10 libfmt9 liblo7 \
      libhiredis0.14 python3 python3-numpy python3-zmq python3-redis \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --user-group --home-dir /nonexistent --shell /usr/sbin/nologin markerfill \
 && mkdir -p /data /etc/markerfill/keys \
 && chown markerfill:markerfill /data /etc/markerfill/keys \
 && chmod 0700 /etc/markerfill/keys
COPY --from=build /out/ /
# A new named volume takes the ownership of the image's folder: /etc/markerfill/keys and /data
# are the markerfill user's, so keys it makes there are readable by the daemon it runs.
VOLUME ["/etc/markerfill/keys", "/data"]
USER markerfill:markerfill
WORKDIR /data
# 5555 input, 5556 output, 8080 for `markerfill view --http 0.0.0.0:8080`.
EXPOSE 5555 5556 8080
ENTRYPOINT ["markerfilld"]
CMD ["--config", "/etc/markerfill/markerfilld.json"]
