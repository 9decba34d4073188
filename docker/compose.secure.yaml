# Variant: the secured profile (TLS with client certificates, user/password, router ACL).
#   redbot-hil certs --out docker/certs --router-host router --refer-dir /certs
#   sudo chown -R 10001 docker/certs        # the image's non-root user reads its key
#   docker compose -f docker/compose.yaml -f docker/compose.secure.yaml up --build
# Every role uses its own certificate and password (docker/certs/<role>-1.toml); the router
# refuses anyone else, and only controller-1 may publish redbot/1/servo/cmd.
x-certs: &certs
  volumes: ["./certs:/certs:ro"]

services:
  router:
    <<: *certs
    command: ["router", "--config", "/certs/router.toml"]
    environment: {ROLE: router, REDBOT_CONNECT: "tls/router:7447", REDBOT_CONFIG: /certs/supervisor-1.toml}
  plant:
    <<: *certs
    command: ["plant", "--config", "/certs/plant-1.toml"]
    environment: {ROLE: plant, REDBOT_CONNECT: "tls/router:7447", REDBOT_CONFIG: /certs/plant-1.toml}
  controller:
    <<: *certs
    command: ["controller", "--config", "/certs/controller-1.toml"]
    environment: {ROLE: controller, REDBOT_CONNECT: "tls/router:7447", REDBOT_CONFIG: /certs/controller-1.toml}
  supervisor:
    volumes: ["./certs:/certs:ro", "./data:/data"]
    command: ["supervisor", "--config", "/certs/supervisor-1.toml", "--report", "/data/report.json"]
    environment: {ROLE: supervisor, REDBOT_CONNECT: "tls/router:7447", REDBOT_CONFIG: /certs/supervisor-1.toml}
