# The router, the service, the world and five drones, each a container of its own on this
# stack's private network (no host networking): the swarm lives on "other hosts".
#
#   make compose-demo            # builds what is missing, runs a search, writes out/compose-demo
#   docker/secrets.sh build/secrets && docker-compose -p wildfire -f docker/compose.yaml up -d
#
# Only the service's HTTPS port is published, on the host's 127.0.0.1. The service listens
# on the network over TLS with its token; Zenoh's router takes only the identities in its
# user:password dictionary and lets drone i publish only under wildfire/<scenario>/drone/i
# (protocols/zenoh/access.py); the autopilots take only MAVLink signed with the stack's key,
# and the service takes the clock and target events only sealed with the world's key; the
# secrets are files compose mounts under /run/secrets, never part of an image. Variables (or
# an .env file beside this one):
#
#   SECRETS_DIR        folder of docker/secrets.sh (../build/secrets)
#   SERVICE_PORT       the HTTPS API and dashboard at https://127.0.0.1:SERVICE_PORT (8443)
#   APP_IMAGE          the project's image (wildfire-ergodic:local); BASE_IMAGE and WHEELS are
#                      its build arguments (python:3.11-slim from PyPI; docker/images.sh
#                      builds it offline instead)
#   ZENOH_ROUTER_IMAGE the router's image: ours, running `mission-service zenoh-router`;
#                      with eclipse/zenoh add docker/compose.zenohd.yaml (ZENOH_ROUTER=zenohd
#                      for make compose-demo)
#   SWARM_SEED, SWARM_SCENARIO, SWARM_SPEEDUP, SWARM_DURATION
#                      the swarm: scenario seed (0), its name in the Zenoh keys (default),
#                      sim seconds per wall second (10), smoke simulated ahead (300 sim s)
#
# A run on this swarm needs its scenario: the same seed and 5 drones (see README.md, Docker).

x-app: &app
  image: ${APP_IMAGE:-wildfire-ergodic:local}
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: ${BASE_IMAGE:-python:3.11-slim}
      WHEELS: ${WHEELS:-}
  init: true
  user: "1000:1000"
  networks: [swarm]

x-swarm: &swarm
  <<: *app
  depends_on:
    zenoh: {condition: service_healthy}
  # the swarm's options, shared by the world and every drone; each adds its own
  entrypoint: ["mission-service", "swarm", "--drones", "5", "--seed", "${SWARM_SEED:-0}",
               "--scenario", "${SWARM_SCENARIO:-default}", "--zenoh", "tcp/zenoh:7447",
               "--zenoh-config", "/run/secrets/zenoh.json5", "--speedup", "${SWARM_SPEEDUP:-10}",
               "--duration", "${SWARM_DURATION:-300}", "--alive-file", "/tmp/alive",
               "--mavlink-host", "0.0.0.0", "--mavlink-base-port", "14540",
               "--mavlink-signing-key-file", "/run/secrets/mavlink_key",
               "--world-key-file", "/run/secrets/world_key"]
  healthcheck:
    test: ["CMD", "python3", "-c",
           "import os, sys, time; sys.exit(time.time() - os.path.getmtime('/tmp/alive') > 5)"]
    interval: 2s
    timeout: 3s
    retries: 5
    start_period: 120s

services:
  zenoh:
    <<: *app
    image: ${ZENOH_ROUTER_IMAGE:-wildfire-ergodic:local}
    restart: on-failure
    command: ["zenoh-router", "--listen", "tcp/0.0.0.0:7447", "--users", "/run/secrets/zenoh_users",
              "--scenario", "${SWARM_SCENARIO:-default}", "--drones", "5"]
    secrets: [zenoh_users]
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 2).close()"]
      interval: 1s
      timeout: 3s
      retries: 30

  service:
    <<: *app
    restart: on-failure
    command: ["serve", "--host", "0.0.0.0", "--port", "8443", "--data-dir", "/data",
              "--tls-certfile", "/run/secrets/tls_cert.pem", "--tls-keyfile", "/run/secrets/tls_key.pem"]
    environment:
      MISSION_SERVICE_TOKEN_FILE: /run/secrets/api_token
      MISSION_SERVICE_SWARM_ZENOH: tcp/zenoh:7447
      MISSION_SERVICE_SWARM_ZENOH_CONFIG: /run/secrets/zenoh.json5
      MISSION_SERVICE_SWARM_MAVLINK_HOST: "drone{id}"
      MISSION_SERVICE_SWARM_MAVLINK_BASE_PORT: "14540"
      MISSION_SERVICE_SWARM_SCENARIO: ${SWARM_SCENARIO:-default}
      MISSION_SERVICE_SWARM_MAVLINK_KEY_FILE: /run/secrets/mavlink_key
      MISSION_SERVICE_SWARM_WORLD_KEY_FILE: /run/secrets/world_key
    secrets:
      - api_token
      - tls_cert.pem
      - tls_key.pem
      - ca.pem
      - {source: zenoh_service, target: zenoh.json5}
      - mavlink_key
      - world_key
    ports: ["127.0.0.1:${SERVICE_PORT:-8443}:8443"]
    volumes: ["mission-data:/data"]
    healthcheck:
      test: ["CMD", "python3", "-c",
             "import ssl, urllib.request; urllib.request.urlopen('https://localhost:8443/readyz', timeout=3,
              context=ssl.create_default_context(cafile='/run/secrets/ca.pem'))"]
      interval: 2s
      timeout: 5s
      retries: 60
    depends_on:
      zenoh: {condition: service_healthy}

  world:
    <<: *swarm
    restart: on-failure
    command: ["--ids", ""]
    secrets: [{source: zenoh_world, target: zenoh.json5}, mavlink_key, world_key]
  drone0:
    <<: *swarm
    command: ["--ids", "0", "--no-world"]
    secrets: [{source: zenoh_drone_0, target: zenoh.json5}, mavlink_key, world_key]
  drone1:
    <<: *swarm
    command: ["--ids", "1", "--no-world"]
    secrets: [{source: zenoh_drone_1, target: zenoh.json5}, mavlink_key, world_key]
  drone2:
    <<: *swarm
    command: ["--ids", "2", "--no-world"]
    secrets: [{source: zenoh_drone_2, target: zenoh.json5}, mavlink_key, world_key]
  drone3:
    <<: *swarm
    command: ["--ids", "3", "--no-world"]
    secrets: [{source: zenoh_drone_3, target: zenoh.json5}, mavlink_key, world_key]
  drone4:
    <<: *swarm
    command: ["--ids", "4", "--no-world"]
    secrets: [{source: zenoh_drone_4, target: zenoh.json5}, mavlink_key, world_key]

networks:
  swarm: {}

volumes:
  mission-data: {}

secrets:
  api_token: {file: "${SECRETS_DIR:-../build/secrets}/api_token"}
  mavlink_key: {file: "${SECRETS_DIR:-../build/secrets}/mavlink_key"}
  world_key: {file: "${SECRETS_DIR:-../build/secrets}/world_key"}
  ca.pem: {file: "${SECRETS_DIR:-../build/secrets}/ca.pem"}
  tls_cert.pem: {file: "${SECRETS_DIR:-../build/secrets}/tls_cert.pem"}
  tls_key.pem: {file: "${SECRETS_DIR:-../build/secrets}/tls_key.pem"}
  zenoh_users: {file: "${SECRETS_DIR:-../build/secrets}/zenoh_users"}
  zenoh_service: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/service.json5"}
  zenoh_world: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/world.json5"}
  zenoh_drone_0: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/drone-0.json5"}
  zenoh_drone_1: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/drone-1.json5"}
  zenoh_drone_2: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/drone-2.json5"}
  zenoh_drone_3: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/drone-3.json5"}
  zenoh_drone_4: {file: "${SECRETS_DIR:-../build/secrets}/zenoh/drone-4.json5"}
