#!/usr/bin/env bash
# Builds the Dockerfile's image with podman (Debian's package) and runs it: /healthz and /openapi.json
# must answer from inside the container. `make container`.
#
# Our machines reach Debian's mirror and PyPI but no image registry, so the two images the Dockerfile
# starts FROM are made here first, under the names it uses (podman then never pulls):
#   debian:bookworm-slim  debootstrap --variant=minbase bookworm, imported
#   rust:1.95-bookworm    that base with Debian's build tools and this machine's rustup toolchain
# Podman's defaults do not run here (a Firecracker VM, cgroups v1): crun refuses "cgroups in hybrid
# mode", and either runtime is refused raising RLIMIT_NOFILE / RLIMIT_NPROC to podman's defaults
# ("setrlimit: Operation not permitted"). runc with limits at or below the machine's runs.
#
#   scripts/container.sh              # base images if missing, build, run, check
#   SEAKEEP_IMAGE=seakeep:dev scripts/container.sh
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
image=${SEAKEEP_IMAGE:-localhost/seakeep:latest}
work=${SEAKEEP_CONTAINER_WORK:-$HOME/.cache/seakeep/container}
limits=(--ulimit nofile=1024:1024 --ulimit nproc=4096:4096)
podman=(podman --runtime runc)

need() { command -v "$1" >/dev/null || { echo "container.sh: $1 is needed ($2)" >&2; exit 1; }; }
if ! command -v podman >/dev/null || ! command -v runc >/dev/null || ! command -v debootstrap >/dev/null; then
    echo "container.sh: installing podman, runc and debootstrap from Debian's packages" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends podman runc debootstrap \
        fuse-overlayfs >&2
fi
need podman "apt-get install podman"
need runc "apt-get install runc"
need debootstrap "apt-get install debootstrap"
mkdir -p "$work"

have_image() { "${podman[@]}" image exists "$1"; }

if ! have_image docker.io/library/debian:bookworm-slim; then
    echo "container.sh: making debian:bookworm-slim with debootstrap" >&2
    rm -rf "$work/rootfs"
    debootstrap --variant=minbase bookworm "$work/rootfs" http://deb.debian.org/debian >&2
    tar -C "$work/rootfs" -c . | "${podman[@]}" import - docker.io/library/debian:bookworm-slim >&2
    rm -rf "$work/rootfs"
fi

if ! have_image docker.io/library/rust:1.95-bookworm; then
    toolchain=$(rustc +1.95.0 --print sysroot 2>/dev/null || rustc --print sysroot)
    rustc_version=$("$toolchain/bin/rustc" --version)
    [[ "$rustc_version" == "rustc 1.95."* ]] || { echo "container.sh: need Rust 1.95, found $rustc_version" >&2; exit 1; }
    echo "container.sh: making rust:1.95-bookworm from $toolchain ($rustc_version)" >&2
    ctx="$work/rust-context"
    rm -rf "$ctx" && mkdir -p "$ctx"
    cp -a "$toolchain" "$ctx/toolchain"
    cat >"$ctx/Containerfile" <<'EOF'
FROM docker.io/library/debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends build-essential ca-certificates curl git \
        pkg-config && rm -rf /var/lib/apt/lists/*
COPY toolchain /usr/local/rust
ENV PATH=/usr/local/rust/bin:$PATH CARGO_HOME=/usr/local/cargo
EOF
    "${podman[@]}" build --pull=never --network host "${limits[@]}" \
        -t docker.io/library/rust:1.95-bookworm "$ctx" >&2
    rm -rf "$ctx"
fi

echo "container.sh: building $image from the Dockerfile" >&2
started=$(date +%s)
"${podman[@]}" build --pull=never --network host "${limits[@]}" -t "$image" -f "$root/Dockerfile" "$root" >&2
echo "container.sh: built in $(($(date +%s) - started)) s" >&2

port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
name=seakeep-check-$$
cleanup() { "${podman[@]}" rm -f "$name" >/dev/null 2>&1 || true; }
trap cleanup EXIT
"${podman[@]}" run -d --name "$name" --network host "${limits[@]}" -e SEAKEEP_BIND="127.0.0.1:$port" \
    "$image" >/dev/null
for _ in $(seq 1 100); do
    curl -fsS "http://127.0.0.1:$port/healthz" >/dev/null 2>&1 && break
    sleep 0.2
done
curl -fsS "http://127.0.0.1:$port/healthz"
echo
curl -fsS "http://127.0.0.1:$port/openapi.json" | python3 -c 'import json, sys; d = json.load(sys.stdin); print("container.sh: /openapi.json lists", len(d["paths"]), "paths")'
"${podman[@]}" logs "$name" 2>&1 | tail -3
echo "container.sh: $image serves"
