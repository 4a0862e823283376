#!/usr/bin/env bash
# Runs a command with LIBTORCH pointing at a CPU libtorch 2.13.0 (the user's own, or the cached one that
# scripts/libtorch.sh provides, fetching it on first use).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
LIBTORCH=$("$here/libtorch.sh")
export LIBTORCH
exec "$@"
