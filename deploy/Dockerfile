# Container recipe for the dedicated server (build from the repository root):
#   docker build -f deploy/Dockerfile -t deferred-engine-server .
# The image runs `server` with the Agones integration on; without Agones, pass
# `--orchestrator none` (the server then needs no sidecar).
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p engine-server --bin server

FROM debian:bookworm-slim
RUN useradd --system --home /var/lib/engine --create-home engine
COPY --from=build /src/target/release/server /usr/local/bin/server
USER engine
WORKDIR /var/lib/engine
# QUIC game traffic; metrics and health stay on loopback inside the pod.
EXPOSE 4433/udp
ENTRYPOINT ["/usr/local/bin/server"]
# Metrics on the pod network for Prometheus (deploy/monitoring.yaml); the Fleet passes the same.
EXPOSE 9100/tcp
CMD ["--orchestrator", "agones", "--bind", "0.0.0.0:4433", "--metrics-addr", "0.0.0.0:9100", "--state-dir", "/var/lib/engine/state", "--log-format", "json"]
