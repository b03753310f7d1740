# The same system as `make up`: same variables, same ports. Secrets come from .env
# (`make .env` writes one; never commit it). Redis is reachable only inside the compose network, and
# the services' ports are published on 127.0.0.1 unless IFR_BIND_ADDRESS says otherwise.
# The service images share one base image (service `base`): `make images` builds it first.
# Compose file format 2.4: the newest that both Debian's docker-compose 1.29 (used by CI to validate)
# and Docker Compose v2 accept with `depends_on: condition: service_healthy`.
version: "2.4"

x-service-env: &service-env
  IFR_REDIS_URL: redis://:${IFR_REDIS_PASSWORD:?set IFR_REDIS_PASSWORD in .env (make .env)}@redis:6379/0
  IFR_AUTH_SECRET: ${IFR_AUTH_SECRET:?set IFR_AUTH_SECRET in .env (make .env)}
  IFR_ENV_URL: http://env:8001
  IFR_MODEL_URL: http://model:8002
  IFR_ORCH_URL: http://orchestrator:8003
  IFR_EVALUATOR_URL: http://evaluator:8004
  IFR_DATA_DIR: /data/benchmark
  IFR_MODEL_STORE: /data/models
  IFR_LOG_LEVEL: ${IFR_LOG_LEVEL:-INFO}
  # the hidden test phase's seed (remote evaluation): `make .env` writes one; empty = no test phase
  IFR_EVAL_TEST_SEED: ${IFR_EVAL_TEST_SEED:-}
  # policy servers may be on loopback or on this compose network (fixed below), nowhere else
  IFR_EVALUATOR_POLICY_ALLOWED_NETWORKS: 127.0.0.0/8,::1/128,${IFR_COMPOSE_SUBNET:-172.30.12.0/24}
  OMP_WAIT_POLICY: PASSIVE  # idle torch threads sleep instead of spinning on shared cores

x-readyz: &readyz
  interval: 10s
  timeout: 3s
  retries: 5
  start_period: 30s

services:
  # not a running service: the image the services below start FROM (built by `make images`)
  base:
    image: &base-image ifr-explore-base:0.1.0
    build: {context: ., dockerfile: services/stack/base.Dockerfile}
    command: ["python", "-c", "print('the base image of env, model, orchestrator and evaluator')"]
    restart: "no"

  redis:
    image: redis:7.2-bookworm
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec",
              "--requirepass", "${IFR_REDIS_PASSWORD}"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD-SHELL", "redis-cli -a \"$$REDIS_PASSWORD\" --no-auth-warning ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    environment:
      REDIS_PASSWORD: ${IFR_REDIS_PASSWORD}
    restart: unless-stopped

  env:
    build: {context: ., dockerfile: services/env/Dockerfile, args: {BASE_IMAGE: *base-image}}
    environment:
      <<: *service-env
      IFR_ENV_HOST: 0.0.0.0
      IFR_ENV_PORT: "8001"
    ports: ["${IFR_BIND_ADDRESS:-127.0.0.1}:8001:8001"]
    volumes:
      - benchmark:/data/benchmark
    depends_on:
      redis: {condition: service_healthy}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8001/readyz', timeout=2)"]
    restart: unless-stopped

  model:
    build: {context: ., dockerfile: services/model/Dockerfile, args: {BASE_IMAGE: *base-image}}
    environment:
      <<: *service-env
      IFR_MODEL_HOST: 0.0.0.0
      IFR_MODEL_PORT: "8002"
    # replicas: IFR_MODEL_HOST_PORTS=8002-8005 docker compose up --scale model=N (N <= 4): sessions and jobs
    # live in Redis and versions in the shared models volume, so any replica answers any request; the other
    # services reach them all as model:8002 (Docker's DNS answers with every replica), the host on a port
    # each of the range. One replica (the default) is published on 8002 exactly, as a robot stack expects.
    ports: ["${IFR_BIND_ADDRESS:-127.0.0.1}:${IFR_MODEL_HOST_PORTS:-8002}:8002"]
    volumes:
      - models:/data/models
    depends_on:
      redis: {condition: service_healthy}
      env: {condition: service_healthy}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8002/readyz', timeout=2)"]
    restart: unless-stopped

  orchestrator:
    build: {context: ., dockerfile: services/orchestrator/Dockerfile, args: {BASE_IMAGE: *base-image}}
    environment:
      <<: *service-env
      IFR_ORCH_HOST: 0.0.0.0
      IFR_ORCH_PORT: "8003"
    ports: ["${IFR_BIND_ADDRESS:-127.0.0.1}:8003:8003"]
    depends_on:
      redis: {condition: service_healthy}
      env: {condition: service_healthy}
      model: {condition: service_healthy}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8003/readyz', timeout=2)"]
    restart: unless-stopped

  # remote evaluation: phases, submissions, the leaderboard (HTML at /leaderboard), and
  # IFR_EVALUATOR_WORKERS (default 4) evaluation workers in process
  evaluator:
    image: &evaluator-image ifr-explore-evaluator:0.1.0
    build: &evaluator-build {context: ., dockerfile: services/evaluator/Dockerfile, args: {BASE_IMAGE: *base-image}}
    environment:
      <<: *service-env
      IFR_EVALUATOR_HOST: 0.0.0.0
      IFR_EVALUATOR_PORT: "8004"
    ports: ["${IFR_BIND_ADDRESS:-127.0.0.1}:8004:8004"]
    # model and orchestrator are not called, but must resolve when it starts: a policy_url may not name them
    depends_on:
      redis: {condition: service_healthy}
      env: {condition: service_healthy}
      model: {condition: service_started}
      orchestrator: {condition: service_started}
    healthcheck:
      <<: *readyz
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8004/readyz', timeout=2)"]
    restart: unless-stopped

  # more evaluation workers, no HTTP: consumers of the submissions queue's group, IFR_EVALUATOR_WORKERS
  # each (scale with --scale evaluator-worker=N); the evaluator's image, with its settings
  evaluator-worker:
    image: *evaluator-image
    build: *evaluator-build
    command: ["python", "-m", "services.evaluator.standalone"]
    environment:
      <<: *service-env
    depends_on:
      redis: {condition: service_healthy}
      env: {condition: service_healthy}
      model: {condition: service_started}
      orchestrator: {condition: service_started}
      evaluator: {condition: service_started}
    healthcheck:
      test: ["CMD", "python", "-c", "import os; os.kill(1, 0)"]
      interval: 30s
    restart: unless-stopped

networks:
  default:
    ipam:
      config:
        - subnet: ${IFR_COMPOSE_SUBNET:-172.30.12.0/24}

volumes:
  redis-data:
  models:
  benchmark:
