#!/usr/bin/env bash
# moto, an S3-compatible server (moto[server] 5.2.5 from PyPI), in a virtual environment of its own
# under ~/.cache/seakeep, for the tests of `--artifacts s3://` (tests/s3, tests/artifacts_s3.rs).
#
#   scripts/moto.sh --setup              # install it once (make test does, before the tests)
#   scripts/moto.sh --serve PORT [PID]   # serve S3 on 127.0.0.1:PORT until process PID (default: the
#                                        # caller) is gone; the environment reaches moto
#                                        # (INITIAL_NO_AUTH_ACTION_COUNT=0 makes it check credentials)
set -euo pipefail
MOTO_VERSION=5.2.5
venv=${SEAKEEP_MOTO_VENV:-$HOME/.cache/seakeep/moto-venv}
if ! "$venv/bin/python" -c "import sys, moto; sys.exit(moto.__version__ != '$MOTO_VERSION')" 2>/dev/null; then
    echo "moto: installing moto[server] $MOTO_VERSION into $venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "moto[server]==$MOTO_VERSION"
fi
case "${1:-}" in
    --setup)
        ;;
    --serve)
        port=${2:?usage: scripts/moto.sh --serve PORT [PID]}
        parent=${3:-$PPID}
        "$venv/bin/moto_server" -H 127.0.0.1 -p "$port" >/dev/null 2>&1 &
        server=$!
        trap 'kill "$server" 2>/dev/null || true' EXIT
        trap 'exit 0' TERM INT
        while kill -0 "$parent" 2>/dev/null && kill -0 "$server" 2>/dev/null; do
            sleep 0.5
        done
        ;;
    *)
        echo "usage: scripts/moto.sh --setup | --serve PORT [PID]" >&2
        exit 2
        ;;
esac
