# seakeep server image. Same set-up as `make serve`: libtorch 2.13.0 (CPU) from the PyPI torch wheel via
# scripts/libtorch.sh, a release build with libtorch's directory as rpath, then a slim runtime image.
# `make container` builds and runs it with podman (scripts/container.sh); on our development machines
# the build stops at the libtorch download (HTTPS behind their TLS proxy): see docs/container.md.

FROM rust:1.95-bookworm AS build
RUN apt-get update && apt-get install -y --no-install-recommends python3 python3-pip python3-venv \
    && rm -rf /var/lib/apt/lists/*
# Install libtorch where the runtime image will have it, so the embedded rpath stays valid.
ENV SEAKEEP_CACHE=/opt/seakeep-cache
RUN python3 -m venv /opt/pyenv
ENV PATH=/opt/pyenv/bin:$PATH
WORKDIR /src
COPY scripts scripts
RUN ./scripts/libtorch.sh && ln -s /opt/seakeep-cache/libtorch-2.13.0 /opt/libtorch
ENV LIBTORCH=/opt/libtorch
COPY . .
RUN cargo build --release --locked

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates libstdc++6 \
    && rm -rf /var/lib/apt/lists/* && useradd --system --home /var/lib/seakeep seakeep
COPY --from=build /opt/seakeep-cache/libtorch-2.13.0/lib /opt/libtorch/lib
COPY --from=build /src/target/release/seakeep /usr/local/bin/seakeep
USER seakeep
WORKDIR /var/lib/seakeep
ENV SEAKEEP_BIND=0.0.0.0:8080 SEAKEEP_DATA_DIR=/var/lib/seakeep
EXPOSE 8080
VOLUME /var/lib/seakeep
ENTRYPOINT ["seakeep"]
CMD ["serve"]
