# robotteam with replicas: two demostores on one PostgreSQL, two predictors, and nginx in front
# of both as a gRPC balancer (deploy/nginx-replicas.conf), plus one trainer and one gateway. The
# balancer publishes the store's and the predictor's usual ports (50051, 50053), so clients are
# pointed at it as at one service; the replicas publish nothing. The same image, tokens and
# health checks as deploy/docker-compose.yml (read it first); docs/deploy.md has the whole story.
# In short, from deploy/, with ./tokens and ./service-token made as for the single-host file:
#
#   openssl rand -hex 24 > postgres-password && chmod 0644 postgres-password
#   docker compose -f docker-compose.replicas.yml up -d --build
#
# Validate without an engine (the files need not exist):
#   docker-compose -f deploy/docker-compose.replicas.yml config
# deploy/run-replicas.sh runs the same topology as processes on loopback.

x-robotteam-service: &robotteam-service
  image: ${ROBOTTEAM_IMAGE:-robotteam:latest}
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  restart: unless-stopped
  stop_signal: SIGTERM
  stop_grace_period: 15s
  secrets:
    - robotteam_tokens

x-client-service: &client-service
  <<: *robotteam-service
  secrets:
    - robotteam_tokens
    - robotteam_service_token

# A demostore replica: its database password comes from a secret into PGPASSWORD, which libpq
# reads (never in --db, where `ps` would show it).
x-demostore: &demostore
  <<: *robotteam-service
  secrets:
    - robotteam_tokens
    - robotteam_postgres_password
  command:
    - sh
    - -c
    - >-
      export PGPASSWORD="$$(cat /run/secrets/robotteam_postgres_password)" &&
      exec demostore --listen=0.0.0.0:50051
      --db=postgresql://robotteam@postgres:5432/robotteam
      --token-file=/run/secrets/robotteam_tokens
  depends_on:
    postgres:
      condition: service_healthy
  healthcheck:
    interval: 10s
    timeout: 8s
    retries: 3
    start_period: 20s
    test: ["CMD", "rtctl", "--store", "127.0.0.1:50051", "health", "store"]

# A predictor replica: it watches the production model through the balancer (it starts before
# the balancer does and retries until it answers).
x-predictor: &predictor
  <<: *client-service
  command:
    - sh
    - -c
    - >-
      export ROBOTTEAM_PREDICTOR_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
      exec predictor --listen=0.0.0.0:50053 --store=balancer:50051
      --token-file=/run/secrets/robotteam_tokens
  depends_on:
    demostore-1:
      condition: service_healthy
    demostore-2:
      condition: service_healthy
  healthcheck:
    interval: 10s
    timeout: 8s
    retries: 3
    start_period: 20s
    test: ["CMD", "rtctl", "--predictor", "127.0.0.1:50053", "health", "predictor"]

services:
  postgres:
    image: ${ROBOTTEAM_POSTGRES_IMAGE:-postgres:15}
    restart: unless-stopped
    environment:
      POSTGRES_USER: robotteam
      POSTGRES_DB: robotteam
      POSTGRES_PASSWORD_FILE: /run/secrets/robotteam_postgres_password
    secrets:
      - robotteam_postgres_password
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "robotteam", "-d", "robotteam"]
      interval: 5s
      timeout: 5s
      retries: 10

  demostore-1: *demostore
  demostore-2: *demostore

  predictor-1: *predictor
  predictor-2: *predictor

  balancer:
    image: ${ROBOTTEAM_NGINX_IMAGE:-nginx:1.22}
    restart: unless-stopped
    command: ["nginx", "-c", "/etc/nginx/robotteam.conf"]
    volumes:
      - ./nginx-replicas.conf:/etc/nginx/robotteam.conf:ro
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50051:50051"
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50053:50053"
    # nginx resolves the replicas' names once, at start: they must exist by then.
    depends_on:
      demostore-1:
        condition: service_healthy
      demostore-2:
        condition: service_healthy
      predictor-1:
        condition: service_started
      predictor-2:
        condition: service_started

  trainer:
    <<: *client-service
    command:
      - sh
      - -c
      - >-
        export ROBOTTEAM_TRAINER_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
        exec trainer --listen=0.0.0.0:50052 --store=balancer:50051
        --data-dir=/var/lib/robotteam/trainer --token-file=/run/secrets/robotteam_tokens
    volumes:
      - trainer-data:/var/lib/robotteam/trainer
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50052:50052"
    depends_on:
      balancer:
        condition: service_started
    healthcheck:
      interval: 10s
      timeout: 8s
      retries: 3
      start_period: 20s
      test: ["CMD", "rtctl", "--trainer", "127.0.0.1:50052", "health", "trainer"]

  gateway:
    <<: *client-service
    command:
      - sh
      - -c
      - >-
        export ROBOTTEAM_GATEWAY_STORE_TOKEN="$$(cat /run/secrets/robotteam_service_token)"
        ROBOTTEAM_GATEWAY_PREDICTOR_TOKEN="$$(cat /run/secrets/robotteam_service_token)" &&
        exec gateway --listen=0.0.0.0:50054 --store=balancer:50051 --predictor=balancer:50053
        --data-dir=/var/lib/robotteam/gateway --token-file=/run/secrets/robotteam_tokens
    volumes:
      - gateway-data:/var/lib/robotteam/gateway
    ports:
      - "${ROBOTTEAM_PUBLISH_HOST:-127.0.0.1}:50054:50054"
    depends_on:
      balancer:
        condition: service_started
    healthcheck:
      interval: 10s
      timeout: 8s
      retries: 3
      start_period: 20s
      test: ["CMD", "rtctl", "--gateway", "127.0.0.1:50054", "health", "gateway"]

volumes:
  # The store's database (back it up with pg_dump: docs/operations.md).
  postgres-data:
  trainer-data:
  gateway-data:

secrets:
  robotteam_tokens:
    file: ${ROBOTTEAM_TOKENS_FILE:-./tokens}
  robotteam_service_token:
    file: ${ROBOTTEAM_SERVICE_TOKEN_FILE:-./service-token}
  # One line: the password of PostgreSQL's robotteam user, set when its volume is first created.
  robotteam_postgres_password:
    file: ${ROBOTTEAM_POSTGRES_PASSWORD_FILE:-./postgres-password}
