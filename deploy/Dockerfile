# The graspforge binary in a slim runtime image. Build from the repository root:
#
#   docker build -f deploy/Dockerfile -t graspforge:0.1.0 .
#
# The binary carries every stage, the S3 store and burn's CPU training backend (the default
# `train` backend); the GPU backend is a cargo feature and is not built here (docs/training.md).
# The built-in procedural objects need nothing else; real object sets are fetched into the
# store's recipe folder or baked into a derived image (docs/cluster.md).

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
# Dependencies first, so an edit to graspforge's own sources reuses the cached layer.
COPY Cargo.toml Cargo.lock ./
COPY pipeline pipeline
COPY schemas schemas
COPY stages stages
COPY datasets datasets
COPY analysis analysis
COPY train train
COPY evaluate evaluate
COPY src src
RUN cargo build --release --locked --bin graspforge \
 && strip target/release/graspforge

FROM debian:bookworm-slim AS runtime
# ca-certificates: TLS to S3, GCS or Azure endpoints. Nothing else is needed at run time.
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --create-home --uid 10001 graspforge
COPY --from=build /src/target/release/graspforge /usr/local/bin/graspforge
COPY datasets/recipes /opt/graspforge/recipes
USER graspforge
WORKDIR /home/graspforge
ENTRYPOINT ["graspforge"]
CMD ["--help"]
