#!/usr/bin/env bash
# The long reliability suites, at full length, with their figures at the end:
#   crash  — SIGKILL at random moments under uploads, generation and training (tests/soak_crash.rs)
#   load   — concurrent predictions beside a training job (tests/soak_load.rs)
#   props  — the decoders' property tests with many more cases (tests/decoders_prop.rs)
#   fuzz   — the HTTP API against its OpenAPI document (scripts/fuzz.sh)
# Lengths: SEAKEEP_SOAK_KILLS (200), SEAKEEP_LOAD_CLIENTS (64), SEAKEEP_LOAD_SECONDS (60),
# SEAKEEP_PROP_CASES (5000), SEAKEEP_FUZZ_EXAMPLES (100).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
cd "$(dirname "$here")"
export SEAKEEP_SOAK_KILLS=${SEAKEEP_SOAK_KILLS:-200}
export SEAKEEP_LOAD_CLIENTS=${SEAKEEP_LOAD_CLIENTS:-64}
export SEAKEEP_LOAD_SECONDS=${SEAKEEP_LOAD_SECONDS:-60}
export SEAKEEP_PROP_CASES=${SEAKEEP_PROP_CASES:-5000}
export SEAKEEP_FUZZ_EXAMPLES=${SEAKEEP_FUZZ_EXAMPLES:-100}
log=$(mktemp -d)
trap 'rm -rf "$log"' EXIT
status=0
run() { # name, command...
    local name=$1
    shift
    echo "== soak: $name" >&2
    if ! "$@" 2>&1 | tee "$log/$name.txt"; then
        echo "== soak: $name FAILED" >&2
        status=1
    fi
}
torch="$here/with-libtorch.sh"
run crash "$torch" cargo test --release --locked --test soak_crash -- --nocapture
run load "$torch" cargo test --release --locked --test soak_load -- --nocapture
run props "$torch" cargo test --release --locked --test decoders_prop
run fuzz "$here/fuzz.sh"
echo
echo "== soak figures"
grep -h '^soak-crash:' "$log/crash.txt" || echo "soak-crash: no figures (failed before the end)"
grep -h '^soak-load:' "$log/load.txt" || echo "soak-load: no figures (failed before the end)"
grep -h '^test result:' "$log/props.txt" | sed "s/^/decoders-prop ($SEAKEEP_PROP_CASES cases each): /" || true
grep -h '^fuzz:' "$log/fuzz.txt" || echo "fuzz: no figures (failed before the end)"
exit "$status"
