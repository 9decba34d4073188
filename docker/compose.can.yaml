# Variant: the real robot (or a vcan0 test bus) on the host's SocketCAN, through the bridge.
#   docker compose -f docker/compose.yaml -f docker/compose.can.yaml up --build
# The bridge shares the host's network namespace (SocketCAN interfaces live there) and reaches
# the router on the host's loopback port published by compose.yaml; the simulated plant is not
# started (profile "sim"): the robot on can0 answers the commands. Use --channel vcan0 to test.
services:
  plant:
    profiles: ["sim"]

  bridge:
    image: redbot-hil:latest
    network_mode: host
    command: ["bridge", "--robot-id", "1", "--channel", "can0", "--interface", "socketcan",
              "--zenoh-mode", "client", "--connect", "tcp/127.0.0.1:7447"]
    environment: {ROLE: router, REDBOT_ROBOT_ID: "1", REDBOT_CONNECT: "tcp/127.0.0.1:7447"}
    restart: unless-stopped
    depends_on:
      router:
        condition: service_healthy
