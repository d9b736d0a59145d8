# Multi-stage build of `kincal serve`; the database lives on the /data volume.
FROM rust:1-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY migrations migrations
COPY benches benches
COPY examples examples
RUN cargo build --release --locked --bin kincal

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 kincal && mkdir -p /data && chown kincal /data
COPY --from=build /src/target/release/kincal /usr/local/bin/kincal
COPY static /app/static
WORKDIR /app
USER kincal
VOLUME /data
EXPOSE 8080
# Inside a container the server must listen on all interfaces, so it needs a token: it refuses
# to start without KINCAL_TOKEN (or KINCAL_INSECURE_OPEN=true on a trusted, isolated network).
ENV KINCAL_ADDR=0.0.0.0:8080 \
    KINCAL_DB=/data/kincal.db \
    KINCAL_STATIC_DIR=/app/static
STOPSIGNAL SIGTERM
CMD ["kincal", "serve"]
