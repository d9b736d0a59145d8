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
# Inside a container the server must listen on all interfaces, so it refuses to start until an
# account or a token exists. Create the first admin on the volume (it prints the token):
#   docker run --rm -v kincal-data:/data kincal users add admin --role admin
# or give KINCAL_TOKEN (a bootstrap admin), or KINCAL_INSECURE_OPEN=true on a trusted, isolated
# network. TLS belongs to a reverse proxy in front (see the README's Security section).
ENV KINCAL_ADDR=0.0.0.0:8080 \
    KINCAL_DB=/data/kincal.db \
    KINCAL_STATIC_DIR=/app/static
STOPSIGNAL SIGTERM
ENTRYPOINT ["kincal"]
CMD ["serve"]
