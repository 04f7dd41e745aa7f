# markerfilld plus a replay of the bundled sample and a recorder of the smoothed stream.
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
              "--topic", "smoothed", "--out", "/data/out.csv", "--timeout-ms", "60000"]
    volumes:
      - recordings:/data

  replay:
    image: markerfill:latest
    depends_on:
      - markerfilld
      - record
    # The recorder subscribes first; a subscriber that joins late misses the first frames.
    entrypoint: ["/bin/sh", "-c"]
    command: ["sleep 2 && exec markerfill replay /usr/share/markerfill/samples/ktk_derrick_tennis-serve-nan.c3d --to tcp://markerfilld:5555 --stream serve --rate realtime"]

volumes:
  recordings:
