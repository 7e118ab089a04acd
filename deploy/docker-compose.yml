# The four robotteam services from one image (deploy/Dockerfile), with their state in named
# volumes, bearer tokens from a secret file, health checks and published ports. docs/deploy.md
# has the whole story; in short, from deploy/:
#
#   openssl rand -hex 24 > service-token            # the services' own admin token
#   { echo "$(cat service-token) admin"; echo "$(openssl rand -hex 24) demonstrator"; } > tokens
#   chmod 0644 tokens service-token                 # read by uid 10001 inside the containers
#   docker compose up -d --build
#   docker compose ps            # "healthy" once its health check passes (the predictor: once
#                                # a model has been promoted)
#
# Inside the containers every service listens on 0.0.0.0 (by flag) so that the others and the
# published ports reach it; the ports are published on the host's loopback unless
# ROBOTTEAM_PUBLISH_HOST says otherwise (serve beyond one machine only with TLS: docs/operations.md).
# trainer, predictor and gateway call other services with the token in ./service-token, which
# must also be an admin line of ./tokens. Validate without an engine (the files need not exist):
#   docker-compose -f deploy/docker-compose.yml config

x-robotteam-service: &robotteam-service
  image: ${ROBOTTEAM_IMAGE:-robotteam:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  restart: unless-stopped
  # The services drain in-flight calls for up to --shutdown-grace (10 s) after SIGTERM.
  stop_signal: SIGTERM
  stop_grace_period: 15s
  secrets:
    - robotteam_tokens

# The services that call others also get the service token, read from its secret into the
# environment variable the service reads (never on the command line, where `ps` would show it).
x-client-service: &client-service
  <<: *robotteam-service
  secrets:
    - robotteam_tokens
    - robotteam_service_token

# Every health check is `rtctl health SERVICE` against the container's own port: it calls
# grpc.health.v1.Health/Check (no token needed) and exits 0 only when the service is SERVING.
x-healthcheck: &healthcheck
  interval: 10s
  timeout: 8s
  retries: 3
  start_period: 20s

services:
  demostore:
    <<: *robotteam-service
    command:
      - demostore
      - --listen=0.0.0.0:50051
      - --db=/var/lib/robotteam/demostore/demostore.db
      - --token-file=/run/secrets/robotteam_tokens
    volumes:
      - demostore-db:/var/lib/robotteam/demostore
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50051:50051"
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "rtctl", "--store", "127.0.0.1:50051", "health", "store"]

  trainer:
    <<: *client-service
    # Its calls to the store (replay, model uploads) need an admin token.
    command:
      - sh
      - -c
      - >-
        export ROBOTTEAM_TRAINER_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
        exec trainer --listen=0.0.0.0:50052 --store=demostore:50051
        --data-dir=/var/lib/robotteam/trainer --token-file=/run/secrets/robotteam_tokens
    volumes:
      - trainer-data:/var/lib/robotteam/trainer
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50052:50052"
    depends_on:
      demostore:
        condition: service_healthy
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "rtctl", "--trainer", "127.0.0.1:50052", "health", "trainer"]

  predictor:
    <<: *client-service
    # Healthy only once it serves a model: NOT_SERVING until one has been promoted.
    command:
      - sh
      - -c
      - >-
        export ROBOTTEAM_PREDICTOR_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
        exec predictor --listen=0.0.0.0:50053 --store=demostore:50051
        --token-file=/run/secrets/robotteam_tokens
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50053:50053"
    depends_on:
      demostore:
        condition: service_healthy
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "rtctl", "--predictor", "127.0.0.1:50053", "health", "predictor"]

  gateway:
    <<: *client-service
    command:
      - sh
      - -c
      - >-
        export ROBOTTEAM_GATEWAY_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)"
        ROBOTTEAM_GATEWAY_PREDICTOR_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
        exec gateway --listen=0.0.0.0:50054 --store=demostore:50051 --predictor=predictor:50053
        --data-dir=/var/lib/robotteam/gateway --token-file=/run/secrets/robotteam_tokens
    volumes:
      - gateway-data:/var/lib/robotteam/gateway
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50054:50054"
    depends_on:
      demostore:
        condition: service_healthy
      # Started, not healthy: the predictor is NOT_SERVING (so "unhealthy") until a model has been
      # trained and promoted, and the gateway must run before that.
      predictor:
        condition: service_started
    healthcheck:
      <<: *healthcheck
      test: ["CMD", "rtctl", "--gateway", "127.0.0.1:50054", "health", "gateway"]

volumes:
  # The SQLite database (WAL mode: back it up with sqlite3 .backup, docs/operations.md).
  demostore-db:
  # The trainer's job records (a job running at shutdown is re-queued and starts over).
  trainer-data:
  # The gateway's manual sessions (drafts survive restarts).
  gateway-data:

secrets:
  # `TOKEN ROLE` lines (services/common/auth.h); mounted at /run/secrets/robotteam_tokens.
  robotteam_tokens:
    file: ${ROBOTTEAM_TOKENS_FILE:-./tokens}
  # One line: the admin token trainer, predictor and gateway send to the services they call.
  robotteam_service_token:
    file: ${ROBOTTEAM_SERVICE_TOKEN_FILE:-./service-token}
