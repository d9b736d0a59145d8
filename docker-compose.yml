# kincal scaled out on one Docker host: PostgreSQL, two API-only nodes behind nginx, and two
# worker processes that run the jobs. Every node is the same image (Dockerfile); the queue,
# jobs, datasets and accounts live in PostgreSQL, so any API node answers any request and any
# worker runs any job. The app creates its tables at start-up (no separate migrate step).
#
# The API nodes listen on 0.0.0.0 inside the compose network, so kincal refuses to start them
# until an account or a token exists. Either create the first admin (it prints its token once):
#   docker compose build
#   docker compose run --rm api1 users add admin --role admin
#   docker compose up -d                  # http://127.0.0.1:8080 (nginx)
# or give a bootstrap admin token instead:
#   KINCAL_TOKEN=$(python3 -c 'import secrets; print("kct_" + secrets.token_hex(32))') \
#     docker compose up -d --build
# More accounts: `docker compose run --rm api1 users add alice --role operator`, or over HTTP.
# `docker compose down` keeps the database volume; `down -v` drops it.
#
# POSTGRES_PASSWORD (URL-safe characters; default kincal) sets the database password. Only
# nginx publishes a port, on the host's loopback; PostgreSQL is reachable inside the compose
# network only. Put TLS in front before tokens cross a network you do not trust (README,
# Security).

x-db-url: &db-url "postgres://kincal:${POSTGRES_PASSWORD:-kincal}@postgres:5432/kincal"

x-kincal: &kincal
  build: .
  image: kincal:local
  restart: unless-stopped
  # KINCAL_DB as well as --db: `docker compose run --rm api1 users ...` reads it.
  environment: &kincal-env
    KINCAL_DB: *db-url
  # SIGTERM: running jobs go back to the queue for another worker; give them time to hand over.
  stop_grace_period: 30s

x-api: &api
  <<: *kincal
  command: ["serve", "--addr", "0.0.0.0:8080", "--workers", "0", "--db", *db-url]
  environment:
    <<: *kincal-env
    # Empty (the default) is no token: then an account must exist (see the top).
    KINCAL_TOKEN: "${KINCAL_TOKEN:-}"
  depends_on:
    postgres:
      condition: service_healthy
  # /healthz (no token needed) answers 200 once the node is up and its database answers. The
  # image has bash but no curl: an HTTP/1.0 GET over bash's /dev/tcp.
  healthcheck:
    test:
      - CMD
      - bash
      - -c
      - >-
        exec 3<>/dev/tcp/127.0.0.1/8080 &&
        printf 'GET /healthz HTTP/1.0\r\nHost: localhost\r\n\r\n' >&3 &&
        head -n 1 <&3 | grep -q ' 200 '
    interval: 5s
    timeout: 3s
    retries: 12
    start_period: 10s

services:
  postgres:
    image: postgres:15
    restart: unless-stopped
    environment:
      POSTGRES_USER: kincal
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-kincal}
      POSTGRES_DB: kincal
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U kincal -d kincal -h 127.0.0.1"]
      interval: 2s
      timeout: 3s
      retries: 30

  api1: *api
  api2:
    <<: *api
    # api2 starts once api1 is healthy, i.e. once api1 has migrated the database.
    depends_on:
      api1:
        condition: service_healthy

  worker:
    <<: *kincal
    command: ["worker", "--db", *db-url, "--workers", "2"]
    deploy:
      replicas: 2
    # Started after api1 has migrated the database; workers have no HTTP, so no healthcheck.
    depends_on:
      api1:
        condition: service_healthy

  lb:
    image: nginx:1.27
    restart: unless-stopped
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "127.0.0.1:8080:80"
    depends_on:
      api1:
        condition: service_healthy
      api2:
        condition: service_healthy

volumes:
  pgdata:
