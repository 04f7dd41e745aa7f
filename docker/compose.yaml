# markerfilld plus a replay of the bundled sample and a recorder of the smoothed stream.
# The daemon binds 0.0.0.0 inside its container, so it runs with CURVE (docker/markerfilld.json):
# make the keys once, on the host, into docker/keys/ (mounted read-only at /etc/markerfill/keys;
# the containers run as uid 10001, which must be able to read the secret keys):
#   mkdir -p docker/keys && for n in server replay record; do markerfill keygen docker/keys/$n; done
#   cat docker/keys/replay.pub docker/keys/record.pub > docker/keys/clients.pub
#   sudo chown 10001:10001 docker/keys/*.key
#   docker compose -f docker/compose.yaml up --build
# The filled recording ends up in the `recordings` volume as out.csv.
name: markerfill

services:
  markerfilld:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: markerfill:latest
    volumes:
      - ./markerfilld.json:/etc/markerfill/markerfilld.json:ro
      - ./keys:/etc/markerfill/keys:ro
    ports:
      - "127.0.0.1:5555:5555"
      - "127.0.0.1:5556:5556"
    stop_signal: SIGTERM
    stop_grace_period: 5s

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
      - ./keys:/etc/markerfill/keys:ro

  replay:
    image: markerfill:latest
    depends_on:
      - markerfilld
      - record
    # The recorder subscribes first; a subscriber that joins late misses the first frames.
    entrypoint: ["/bin/sh", "-c"]
    command: ["sleep 2 && exec markerfill replay /usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d --to tcp://markerfilld:5555 --status-from tcp://markerfilld:5556 --stream serve --rate realtime --curve-server /etc/markerfill/keys/server.pub --curve-key /etc/markerfill/keys/replay.key"]
    volumes:
      - ./keys:/etc/markerfill/keys:ro

volumes:
  recordings:
