# The demo of docker-compose.yml with authentication and the per-participant access control:
#
#   python -m chronos_py.security generate --participants 1-5 --out secrets.yaml   # once (mode 0600)
#   docker compose -f docker-compose.yml -f docker-compose.secure.yml up --build --exit-code-from server
#
# The secrets file is mounted as a Docker secret (never an environment variable or a command-line
# argument). The demo's synthetic humans read the same file and each logs in with its own
# participant's account; on real participant computers give each only its own account
# (python -m chronos_py.security extract secrets.yaml --participant N --out pN.yaml).
# Validated structurally by tests/deploy/test_compose.py (no Docker engine on the dev machines).

x-secret: &secret
  secrets:
    - source: chronos_secrets
      target: /run/secrets/chronos.yaml
      uid: "10001"
      mode: 0400

services:
  server:
    <<: *secret
    command: [chronos-server, --protocol, demo.yaml, --session, demo, --record, /recordings,
              --listen, tcp/0.0.0.0:7447, --no-multicast-scouting, --secrets, /run/secrets/chronos.yaml]
  synth-1:
    <<: *secret
    command: [chronos-synth, --participants, "1-1", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting,
              --secrets, /run/secrets/chronos.yaml]
  synth-2:
    <<: *secret
    command: [chronos-synth, --participants, "2-2", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting,
              --secrets, /run/secrets/chronos.yaml]
  synth-3:
    <<: *secret
    command: [chronos-synth, --participants, "3-3", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting,
              --secrets, /run/secrets/chronos.yaml]
  synth-4:
    <<: *secret
    command: [chronos-synth, --participants, "4-4", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting,
              --secrets, /run/secrets/chronos.yaml]
  synth-5:
    <<: *secret
    command: [chronos-synth, --participants, "5-5", --profile, ring5_uniform_4pm0.6, --seed, "7",
              --session, demo, --connect, "tcp/server:7447", --no-multicast-scouting,
              --secrets, /run/secrets/chronos.yaml]

secrets:
  chronos_secrets:
    file: ./secrets.yaml
