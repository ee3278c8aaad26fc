# A whole demo session in containers: the coordinator with its embedded Zenoh router, five
# synthetic humans (each its own container, i.e. its own host on the compose network, connected
# over TCP), and a named volume that keeps the MCAP recordings.
#
#   docker compose up --build --exit-code-from server     # runs protocols/demo.yaml, then stops
#   docker compose run --rm server ls -l /recordings       # the recording(s)
#   docker compose down                                    # (add -v to delete the recordings volume)
#
# The server's port is published on the host's loopback only (127.0.0.1:7447): this demo runs
# UNAUTHENTICATED (closed network; the server prints a loud banner saying so). For a lab network
# with passwords and the per-participant ACL, see docs/security.md ("Access control").
# No Docker engine runs on the machines this project is developed on: this file is validated
# structurally by tests/deploy/test_compose.py (services, real CLI flags, volume, ports).

name: chronos-demo

x-synthetic-human: &synthetic-human
  image: chronos-py:latest
  depends_on:
    server:
      condition: service_healthy
  restart: "no"
  networks: [lab]
  environment:
    OMP_NUM_THREADS: "1"

services:
  server:
    build:
      context: .
      dockerfile: Dockerfile
    image: chronos-py:latest
    command:
      - chronos-server
      - --protocol
      - demo.yaml
      - --session
      - demo
      - --record
      - /recordings
      - --listen
      - tcp/0.0.0.0:7447
      - --no-multicast-scouting
    ports:
      - "127.0.0.1:7447:7447"
    volumes:
      - recordings:/recordings
    networks: [lab]
    stop_signal: SIGTERM        # finishes the recording cleanly
    stop_grace_period: 20s
    healthcheck:
      # the router is up once its TCP port accepts connections
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 1).close()"]
      interval: 2s
      timeout: 2s
      retries: 30
      start_period: 5s

  synth-1:
    <<: *synthetic-human
    command: [chronos-synth, --participants, "1-1", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting]
  synth-2:
    <<: *synthetic-human
    command: [chronos-synth, --participants, "2-2", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting]
  synth-3:
    <<: *synthetic-human
    command: [chronos-synth, --participants, "3-3", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting]
  synth-4:
    <<: *synthetic-human
    command: [chronos-synth, --participants, "4-4", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting]
  synth-5:
    <<: *synthetic-human
    command: [chronos-synth, --participants, "5-5", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting]

volumes:
  recordings: {}

networks:
  lab: {}
