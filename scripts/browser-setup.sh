#!/usr/bin/env bash
# Installs what the dashboard's browser tests need, once: the distribution's Chromium at
# /usr/bin/chromium (playwright's own browser downloads cannot reach their CDN from our machines) and
# tests/browser/node_modules from its lock file. Idempotent: a second run changes nothing.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
BROWSER_DIR="$ROOT/tests/browser"

if [ ! -x /usr/bin/chromium ]; then
  if [ "$(id -u)" -eq 0 ]; then SUDO=(); else SUDO=(sudo); fi
  echo "browser-setup: installing chromium (apt)" >&2
  "${SUDO[@]}" apt-get update
  "${SUDO[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends chromium
fi

command -v node >/dev/null || { echo "browser-setup: node (>= 20) is required" >&2; exit 1; }
command -v npm >/dev/null || { echo "browser-setup: npm is required" >&2; exit 1; }

# npm ci when node_modules is missing or older than the lock file (npm ci rewrites it whole, so its
# mtime afterwards is newer than the lock's).
if [ ! -d "$BROWSER_DIR/node_modules" ] || [ "$BROWSER_DIR/package-lock.json" -nt "$BROWSER_DIR/node_modules" ]; then
  echo "browser-setup: npm ci in tests/browser" >&2
  (cd "$BROWSER_DIR" && npm ci --no-audit --no-fund)
  touch "$BROWSER_DIR/node_modules"
fi
