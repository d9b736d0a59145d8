# Multi-stage build of kincal. One image for every node: `serve` (the default command; an API
# node with `--workers 0`), `worker` (a compute node with no HTTP) and `users` (accounts).
# Alone it keeps a SQLite database on the /data volume; with --db / KINCAL_DB set to a
# postgres:// URL the nodes share a PostgreSQL database (docker-compose.yml runs that setup).
FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY src src
# Embedded into the binary at compile time (sqlx::migrate!): the app migrates at start-up.
COPY migrations migrations
# Cargo.toml declares the benches ([[bench]]): copied so that every target it names exists.
COPY benches benches
COPY examples examples
RUN cargo build --release --locked --bin kincal

FROM debian:bookworm-slim
# ca-certificates: TLS to a managed PostgreSQL (sslmode=require/verify-full) needs the roots.
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 kincal && mkdir -p /data && chown kincal /data
COPY --from=build /src/target/release/kincal /usr/local/bin/kincal
# The browser GUI, served at / from --static-dir (KINCAL_STATIC_DIR).
COPY static /app/static
WORKDIR /app
USER kincal
VOLUME /data
EXPOSE 8080
# Inside a container the server must listen on all interfaces, so it refuses to start until an
# account or a token exists. Create the first admin on the volume (it prints the token):
#   docker run --rm -v kincal-data:/data kincal users add admin --role admin
# or give KINCAL_TOKEN (a bootstrap admin), or KINCAL_INSECURE_OPEN=true on a trusted, isolated
# network. TLS belongs to a reverse proxy in front (see the README's Security section).
ENV KINCAL_ADDR=0.0.0.0:8080 \
    KINCAL_DB=/data/kincal.db \
    KINCAL_STATIC_DIR=/app/static
# SIGTERM stops a node gracefully: its running jobs go back to the queue for another node.
STOPSIGNAL SIGTERM
ENTRYPOINT ["kincal"]
CMD ["serve"]
