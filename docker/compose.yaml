# The service, a simulated swarm and a Zenoh router, all on this host's loopback.
#
#   docker compose -f docker/compose.yaml up --build
#
# Every container uses the host's network (network_mode: host), so everything binds and
# talks on 127.0.0.1 as it does outside Docker (the service refuses other addresses, and
# nothing here is reachable from other machines); this needs Docker Engine on Linux, or
# Docker Desktop 4.34+ with host networking turned on. Configure with environment
# variables (or an .env file beside this one):
#
#   SERVICE_PORT       the HTTP API and dashboard, http://127.0.0.1:SERVICE_PORT (8000)
#   ZENOH_PORT         the router, tcp/127.0.0.1:ZENOH_PORT (7447)
#   MAVLINK_BASE_PORT  drone i's autopilot on UDP 127.0.0.1:MAVLINK_BASE_PORT + i (14540)
#   SWARM_DRONES, SWARM_SEED, SWARM_SCENARIO, SWARM_SPEEDUP, SWARM_DURATION
#                      the swarm: team size (5), scenario seed (0), its name in the Zenoh
#                      keys (default), sim seconds per wall second (10), smoke simulated
#                      ahead (600 sim s)
#   ZENOH_VERSION      the eclipse/zenoh image tag (1.10.2, as the Python package)
#   MISSION_SERVICE_TOKEN  the bearer token; unset, the service prints a generated one
#
# Then create the swarm's scenario (same seed and team size) and run it on the swarm:
# see README.md, "Docker".
name: wildfire

x-mission-service: &mission-service
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: wildfire-ergodic:local
  network_mode: host
  init: true
  restart: unless-stopped

services:
  zenoh:
    image: eclipse/zenoh:${ZENOH_VERSION:-1.10.2}
    network_mode: host
    init: true
    restart: unless-stopped
    command: ["--listen", "tcp/127.0.0.1:${ZENOH_PORT:-7447}", "--no-multicast-scouting"]

  service:
    <<: *mission-service
    command: ["serve", "--host", "127.0.0.1", "--port", "${SERVICE_PORT:-8000}", "--data-dir", "/data"]
    environment:
      - MISSION_SERVICE_TOKEN
      - MISSION_SERVICE_SWARM_ZENOH=tcp/127.0.0.1:${ZENOH_PORT:-7447}
      - MISSION_SERVICE_SWARM_MAVLINK_HOST=127.0.0.1
      - MISSION_SERVICE_SWARM_MAVLINK_BASE_PORT=${MAVLINK_BASE_PORT:-14540}
      - MISSION_SERVICE_SWARM_SCENARIO=${SWARM_SCENARIO:-default}
    volumes:
      - mission-data:/data
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:${SERVICE_PORT:-8000}/readyz')"]
      interval: 5s
      timeout: 3s
      retries: 24
    depends_on:
      - zenoh

  swarm:
    <<: *mission-service
    command: ["swarm", "--drones", "${SWARM_DRONES:-5}", "--seed", "${SWARM_SEED:-0}",
              "--scenario", "${SWARM_SCENARIO:-default}", "--zenoh", "tcp/127.0.0.1:${ZENOH_PORT:-7447}",
              "--mavlink-host", "127.0.0.1", "--mavlink-base-port", "${MAVLINK_BASE_PORT:-14540}",
              "--speedup", "${SWARM_SPEEDUP:-10}", "--duration", "${SWARM_DURATION:-600}"]
    depends_on:
      - zenoh

volumes:
  mission-data:
