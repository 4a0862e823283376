#!/usr/bin/env bash
# Fuzzes the HTTP API against its own OpenAPI document with schemathesis: every operation gets generated
# valid and invalid requests; the run fails on any 5xx, any response outside its documented schema,
# status code or content type. The release server runs on a temporary data directory with no workers
# (fuzzed jobs are queued, never run) and small limits (fuzzed uploads and generations stay cheap).
#
#   scripts/fuzz.sh            # 100 examples per operation (make soak)
#   scripts/fuzz.sh --quick    # 8 examples per operation (make test / CI)
#
# schemathesis is pinned and installed once into a virtual environment under ~/.cache/seakeep.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
examples=${SEAKEEP_FUZZ_EXAMPLES:-100}
max_time=${SEAKEEP_FUZZ_MAX_TIME:-}
phases=examples,coverage,fuzzing,stateful
if [[ "${1:-}" == "--quick" ]]; then
    examples=${SEAKEEP_FUZZ_EXAMPLES:-8}
    phases=examples,coverage,fuzzing
fi

SCHEMATHESIS_VERSION=4.32.5
venv=${SEAKEEP_FUZZ_VENV:-$HOME/.cache/seakeep/fuzz-venv}
if ! "$venv/bin/schemathesis" --version 2>/dev/null | grep -q "$SCHEMATHESIS_VERSION"; then
    echo "fuzz: installing schemathesis $SCHEMATHESIS_VERSION into $venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check "schemathesis==$SCHEMATHESIS_VERSION"
fi

bin=${SEAKEEP_BIN:-$root/target/release/seakeep}
if [[ -z "${SEAKEEP_BIN:-}" ]]; then
    (cd "$root" && "$here/with-libtorch.sh" cargo build --release --locked --bin seakeep >&2)
fi

work=$(mktemp -d)
server=
cleanup() {
    if [[ -n "$server" ]]; then
        kill "$server" 2>/dev/null || true
        wait "$server" 2>/dev/null || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
base="http://127.0.0.1:$port"
start_server() { # $1: workers
    "$bin" serve --bind "127.0.0.1:$port" --data-dir "$work/data" --workers "$1" --threads 1 \
        --max-upload-bytes 1048576 --max-json-bytes 1048576 --max-generate-records 50 \
        --max-queued-jobs 10000 --retention-days 0 >>"$work/server.log" 2>&1 &
    server=$!
    for _ in $(seq 1 100); do
        curl -fsS "$base/readyz" >/dev/null 2>&1 && return 0
        sleep 0.1
    done
    curl -fsS "$base/readyz" >/dev/null
}
stop_server() {
    kill -TERM "$server" && wait "$server" || true
    server=
}

# Real resources for the fuzzer to reach past 404: a generated dataset, a trained model (with its job
# and run) and a study, made by a server with a worker; the fuzzed server that follows has none.
start_server 1
python3 - "$base" "$work/ids.env" <<'PY'
import json, sys, time, urllib.request
base, out = sys.argv[1], sys.argv[2]
def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method,
                                 headers={"content-type": "application/json"})
    with urllib.request.urlopen(req, timeout=60) as r:
        return json.load(r)
def wait(job):
    for _ in range(1200):
        j = call("GET", f"/v1/jobs/{job}")
        if j["state"] in ("succeeded", "failed", "cancelled"):
            assert j["state"] == "succeeded", j
            return j
        time.sleep(0.1)
    raise SystemExit(f"job {job} did not finish")
g = call("POST", "/v1/datasets/generate", {"name": "fuzz", "sea_states": [{"hs": 2.5, "tz": 7.5, "count": 10}], "seed": 1})
wait(g["job"]["id"])
ds = g["dataset_id"]
t = call("POST", "/v1/jobs", {"dataset_id": ds, "response": "heave", "model": "fno", "preset": "small", "epochs": 1})
job = wait(t["id"])
study = call("POST", "/v1/studies", {"dataset_id": ds, "responses": ["heave"], "kinds": ["fno"], "preset": "small", "epochs": 1})
trial = job["result"]["trials"][0]
with open(out, "w") as f:
    f.write(f"DATASET={ds}\nJOB={t['id']}\nRUN={trial['run_id']}\nMODEL={trial['model_id']}\nSTUDY={study['id']}\n")
PY
stop_server
# shellcheck disable=SC1091
source "$work/ids.env"
cat >"$work/schemathesis.toml" <<TOML
[[operations]]
include-path-regex = "^/v1/datasets/"
parameters = { id = "$DATASET", index = "0" }
[[operations]]
include-path-regex = "^/v1/jobs/"
parameters = { id = "$JOB" }
[[operations]]
include-path-regex = "^/v1/runs/"
parameters = { id = "$RUN" }
[[operations]]
include-path-regex = "^/v1/models/"
parameters = { id = "$MODEL" }
[[operations]]
include-path-regex = "^/v2/models/"
parameters = { name = "$MODEL" }
[[operations]]
include-path-regex = "^/v1/studies/"
parameters = { id = "$STUDY" }
TOML
start_server 0

checks=not_a_server_error,response_schema_conformance,status_code_conformance,content_type_conformance
common=(--checks "$checks" --max-examples "$examples" --seed "${SEAKEEP_FUZZ_SEED:-1}"
    --generation-database none --workers 1 --request-timeout 30 --no-color)
[[ -n "$max_time" ]] && common+=(--max-time "$max_time")
status=0
cd "$work" # schemathesis keeps a cache in its working directory
# Pass 1: ids of real resources (deletions left out, so the resources live through the pass).
"$venv/bin/schemathesis" --config-file "$work/schemathesis.toml" run "$base/openapi.json" --url "$base" \
    "${common[@]}" --phases "${phases/,stateful/}" --exclude-method DELETE \
    --report junit --report-junit-path "$work/junit-1.xml" | tee "$work/out-1.txt" || status=$?
# Pass 2: generated ids everywhere, deletions included, stateful sequences in the full run.
"$venv/bin/schemathesis" run "$base/openapi.json" --url "$base" "${common[@]}" --phases "$phases" \
    --report junit --report-junit-path "$work/junit-2.xml" | tee "$work/out-2.txt" || status=$?

# Figures: requests the server answered (its own counter), its 5xx, and failures schemathesis found.
metrics=$(curl -fsS "$base/metrics")
requests=$(awk '/^seakeep_http_requests_total/ {s += $NF} END {printf "%d", s}' <<<"$metrics")
server_errors=$(awk '/^seakeep_http_requests_total/ && /status="5/ {s += $NF} END {printf "%d", s}' <<<"$metrics")
cases=$(cat "$work"/out-*.txt | awk '/generated,/ {s += $1} END {printf "%d", s}')
failures=$(cat "$work"/junit-*.xml 2>/dev/null | grep -c '<failure' || true)
echo "fuzz: ${examples} examples per operation; test cases=${cases}, requests served=${requests}, 5xx=${server_errors}, failing checks=${failures:-0}, schemathesis exit=${status}"
if grep -qi "panicked" "$work/server.log"; then
    echo "fuzz: the server panicked:" >&2
    grep -i -A3 "panicked" "$work/server.log" >&2
    status=1
fi
if [[ "$status" -ne 0 ]]; then
    echo "fuzz: server log (last 40 lines):" >&2
    tail -40 "$work/server.log" >&2
fi
exit "$status"
