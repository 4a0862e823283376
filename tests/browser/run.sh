#!/usr/bin/env bash
# Browser tests of the dashboard: starts the given seakeep binary on a free loopback port with a
# fresh data directory and an API token, then drives the page in headless Chromium
# (dashboard.test.mjs). Screenshots go to target/browser-artifacts/. Exits non-zero on any failure.
#
#   tests/browser/run.sh target/release/seakeep
set -euo pipefail

BIN=${1:?usage: tests/browser/run.sh <path-to-seakeep-binary>}
[ -x "$BIN" ] || { echo "run.sh: $BIN is not an executable" >&2; exit 2; }
BIN=$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
ARTIFACTS=${SEAKEEP_BROWSER_ARTIFACTS:-$ROOT/target/browser-artifacts}
mkdir -p "$ARTIFACTS"

"$ROOT/scripts/browser-setup.sh"

DATA_DIR=$(mktemp -d "${TMPDIR:-/tmp}/seakeep-browser.XXXXXX")
TOKEN=$(od -An -N16 -tx1 /dev/urandom | tr -d ' \n')
LOG="$ARTIFACTS/server.log"
SERVER_PID=

cleanup() {
  if [ -n "$SERVER_PID" ] && kill -0 "$SERVER_PID" 2>/dev/null; then
    kill "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
  fi
  rm -rf "$DATA_DIR"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

# Port 0: the kernel picks a free port and the server logs the address it bound.
# The page under test is the one embedded in the binary, unless SEAKEEP_DASHBOARD_DIR is set (then
# the server reads dashboard/ from that directory: handy while editing the page).
SEAKEEP_LOG_FORMAT=json RUST_LOG=info \
  "$BIN" serve --bind 127.0.0.1:0 --data-dir "$DATA_DIR" --workers 1 --threads "${SEAKEEP_TEST_THREADS:-1}" \
  --api-token "$TOKEN" >"$LOG" 2>&1 &
SERVER_PID=$!

ADDR=
for _ in $(seq 1 150); do
  ADDR=$(grep -o '"addr":"127\.0\.0\.1:[0-9]*"' "$LOG" 2>/dev/null | head -n1 | cut -d'"' -f4 || true)
  if [ -n "$ADDR" ] && curl -sf "http://$ADDR/readyz" >/dev/null 2>&1; then break; fi
  kill -0 "$SERVER_PID" 2>/dev/null || { echo "run.sh: the server exited; its log:" >&2; cat "$LOG" >&2; exit 1; }
  ADDR=
  sleep 0.2
done
[ -n "$ADDR" ] || { echo "run.sh: the server did not become ready in 30 s; its log:" >&2; cat "$LOG" >&2; exit 1; }
echo "run.sh: seakeep ready at http://$ADDR (data dir $DATA_DIR)" >&2

SEAKEEP_URL="http://$ADDR" SEAKEEP_TOKEN="$TOKEN" SEAKEEP_BROWSER_ARTIFACTS="$ARTIFACTS" \
  node --test --test-reporter=spec "$HERE/dashboard.test.mjs"
