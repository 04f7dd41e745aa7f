# markerfilld plus a replay of the bundled sample, a recorder of the smoothed stream and the 3D
# viewer (http://127.0.0.1:8080/). The daemon binds 0.0.0.0 inside its container, so it runs
# with CURVE (docker/markerfilld.json). Everything runs as the image's user markerfill (uid
# 10001); the keys live in the named volume `keys`, made once by that same user with the image's
# own CLI (no key on the host, none in the build context or an image layer):
#   docker compose -f docker/compose.yaml build
#   for n in server replay record view; do
#     docker compose -f docker/compose.yaml run --rm markerfill keygen /etc/markerfill/keys/$n
#   done
#   docker compose -f docker/compose.yaml run --rm --entrypoint sh markerfill -c \
#     'cd /etc/markerfill/keys && cat replay.pub record.pub view.pub > clients.pub'
#   docker compose -f docker/compose.yaml up
# The filled recording ends up in the `recordings` volume as out.csv; the same `markerfill`
# service runs any other command there, e.g.
#   docker compose -f docker/compose.yaml run --rm markerfill fill \
#     /usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d /data/filled.c3d
# and `--entrypoint python3 markerfill` gives the Python package.
name: markerfill

services:
  markerfilld:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: markerfill:latest
    volumes:
      - ./markerfilld.json:/etc/markerfill/markerfilld.json:ro
      - keys:/etc/markerfill/keys:ro
    ports:
      - "127.0.0.1:5555:5555"
      - "127.0.0.1:5556:5556"
    stop_signal: SIGTERM
    stop_grace_period: 5s

  # The CLI for one-off commands (`docker compose run --rm markerfill …`); not started by `up`.
  markerfill:
    image: markerfill:latest
    profiles: ["tools"]
    entrypoint: ["markerfill"]
    command: ["--help"]
    volumes:
      - keys:/etc/markerfill/keys
      - recordings:/data

  record:
    image: markerfill:latest
    depends_on:
      - markerfilld
    entrypoint: ["markerfill"]
    command: ["record", "--from", "tcp://markerfilld:5556", "--stream", "serve",
              "--topic", "smoothed", "--out", "/data/out.csv", "--timeout-ms", "60000",
              "--curve-server", "/etc/markerfill/keys/server.pub",
              "--curve-key", "/etc/markerfill/keys/record.key"]
    volumes:
      - recordings:/data
      - keys:/etc/markerfill/keys:ro

  view:
    image: markerfill:latest
    depends_on:
      - markerfilld
    entrypoint: ["markerfill"]
    command: ["view", "--from", "tcp://markerfilld:5556", "--stream", "serve",
              "--http", "0.0.0.0:8080",
              "--curve-server", "/etc/markerfill/keys/server.pub",
              "--curve-key", "/etc/markerfill/keys/view.key"]
    ports:
      - "127.0.0.1:8080:8080"
    volumes:
      - keys:/etc/markerfill/keys:ro

  replay:
    image: markerfill:latest
    depends_on:
      - markerfilld
      - record
    # The recorder subscribes first; a subscriber that joins late misses the first frames.
    entrypoint: ["/bin/sh", "-c"]
    command: ["sleep 2 && exec markerfill replay /usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d --to tcp://markerfilld:5555 --status-from tcp://markerfilld:5556 --stream serve --rate realtime --curve-server /etc/markerfill/keys/server.pub --curve-key /etc/markerfill/keys/replay.key"]
    volumes:
      - keys:/etc/markerfill/keys:ro

volumes:
  keys:
  recordings:
