# Router + controller + plant + supervisor, one container each, all Zenoh clients of the router.
#   docker compose -f docker/compose.yaml up --build
# The router's port is published on the host's loopback only; to serve other hosts change
# "127.0.0.1:7447:7447" to the address you mean. Secured variant: see docs/deployment.md.
name: redbot-hil

x-role: &role
  image: redbot-hil:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      BASE: python:3.11-slim-bookworm
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 5s
  networks: [redbot]
  depends_on:
    router:
      condition: service_healthy

services:
  router:
    image: redbot-hil:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        BASE: python:3.11-slim-bookworm
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    environment:
      ROLE: router
      REDBOT_CONNECT: tcp/127.0.0.1:7447
    ports: ["127.0.0.1:7447:7447"]
    networks: [redbot]
    restart: unless-stopped

  plant:
    <<: *role
    command: ["plant", "--robot-id", "1", "--zenoh-mode", "client", "--connect", "tcp/router:7447"]
    environment: {ROLE: plant, REDBOT_ROBOT_ID: "1", REDBOT_CONNECT: "tcp/router:7447"}

  controller:
    <<: *role
    command: ["controller", "--robot-id", "1", "--zenoh-mode", "client", "--connect", "tcp/router:7447"]
    environment: {ROLE: controller, REDBOT_ROBOT_ID: "1", REDBOT_CONNECT: "tcp/router:7447"}

  supervisor:
    <<: *role
    command: ["supervisor", "--robot-id", "1", "--zenoh-mode", "client", "--connect", "tcp/router:7447",
              "--report", "/data/report.json"]
    environment: {ROLE: supervisor, REDBOT_ROBOT_ID: "1", REDBOT_CONNECT: "tcp/router:7447"}
    volumes: ["./data:/data"]

networks:
  redbot: {}
