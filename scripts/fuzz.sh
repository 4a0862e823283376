#!/usr/bin/env bash
# Fuzzes the HTTP API against its own OpenAPI document with schemathesis and every check it has
# (`--checks all`): every operation gets generated valid and invalid requests; the run fails on any 5xx,
# any response outside its documented schema, status code, content type or headers, a valid request
# refused or an invalid one accepted, a secured operation that answers without the token, or an
# undeclared method that is not a 405. The release server has a token and runs on a temporary data
# directory with no workers (fuzzed jobs are queued, never run) and small limits (fuzzed uploads and
# generations stay cheap). Three passes: real ids with the token, generated ids with it, none without.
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
# A token, as a deployment would have: schemathesis sends it everywhere, and its ignored_auth check
# also sends each secured request without it (or with a wrong one) and expects the 401.
token=fuzz-$(python3 -c 'import secrets; print(secrets.token_hex(16))')
start_server() { # $1: workers
    "$bin" serve --bind "127.0.0.1:$port" --data-dir "$work/data" --workers "$1" --threads 1 \
        --api-token "$token" \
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
python3 - "$base" "$work/ids.env" "$token" <<'PY'
import json, sys, time, urllib.request
base, out, token = sys.argv[1], sys.argv[2], sys.argv[3]
def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(base + path, data=data, method=method,
                                 headers={"content-type": "application/json",
                                          "authorization": f"Bearer {token}"})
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
tension = wait(call("POST", "/v1/jobs", {"dataset_id": ds, "response": "tension", "model": "fno", "preset": "small", "epochs": 1})["id"])
platform = call("POST", "/v1/platforms", {"name": "fuzz", "models": {
    "heave": trial["model_id"], "tension": tension["result"]["trials"][0]["model_id"]}})
with open(out, "w") as f:
    f.write(f"DATASET={ds}\nJOB={t['id']}\nRUN={trial['run_id']}\nMODEL={trial['model_id']}\nSTUDY={study['id']}\n"
            f"PLATFORM={platform['id']}\n")
PY
stop_server
# shellcheck disable=SC1091
source "$work/ids.env"
# What no schema can state, told to all passes: a schema-valid request these operations may still
# refuse, with the status and the reason each is allowed. Everything a schema can say (names,
# ranges, enums, exactly-one-of rules) is in the document, so any other refusal still fails.
cat >"$work/contract.toml" <<'TOML'
# A file's bytes are opaque to a schema: whether they are a readable NPZ, CSV, JSON or .mat dataset.
[[operations]]
include-name = "POST /v1/datasets"
checks.positive_data_acceptance.expected-statuses = ["2xx", "401", "404", "409", "415", "422", "429"]
# The server's --max-generate-records, and validation + test of split below 1 (a sum).
[[operations]]
include-name = "POST /v1/datasets/generate"
checks.positive_data_acceptance.expected-statuses = ["2xx", "401", "404", "409", "422", "429"]
# spec/specs and training are the library's ModelSpec and TrainOptions, named but not spelled out,
# and the dataset must hold the response (GET /v1/datasets/{id}).
[[operations]]
include-name-regex = "^POST /v1/(jobs|studies)$"
checks.positive_data_acceptance.expected-statuses = ["2xx", "401", "404", "409", "422", "429"]
# eta must hold the model's nt points, a platform's models must share nt and dt, a duration must
# cover one window, a dataset must match the platform: each fixed by a stored model.
[[operations]]
include-name-regex = "^POST /v1/platforms(/\\{id\\}/(predict|assess|calibration))?$|^POST /v1/models/\\{id\\}/predict$"
checks.positive_data_acceptance.expected-statuses = ["2xx", "401", "404", "409", "422", "429"]
[[operations]]
include-name = "POST /v2/models/{name}/infer"
checks.positive_data_acceptance.expected-statuses = ["2xx", "400", "401", "404", "409", "422", "429"]
# A WebSocket: a valid upgrade switches the connection to frames no HTTP fuzzer reads (and it then
# poisons the fuzzer's connection pool), so only requests that must be refused are sent here;
# tests/api_platform_stream.rs drives the stream itself.
[[operations]]
include-operation-id = "streamPlatform"
generation.mode = "negative"
TOML
# Pass 1's ids of real resources (its own file: schemathesis would read a schemathesis.toml in the
# working directory into pass 2 as well).
{
    cat "$work/contract.toml"
    for entry in "datasets id $DATASET" "jobs id $JOB" "runs id $RUN" "models id $MODEL" \
        "studies id $STUDY" "platforms id $PLATFORM" "v2/models name $MODEL"; do
        read -r prefix param value <<<"$entry"
        [[ "$prefix" == v2/* ]] || prefix="v1/$prefix"
        printf '[[operations]]\ninclude-path-regex = "^/%s/"\nparameters = { %s = "%s" }\n' \
            "$prefix" "$param" "$value"
    done
} >"$work/ids.toml"
start_server 0

# Every check schemathesis has (SEAKEEP_FUZZ_CHECKS narrows them); SEAKEEP_FUZZ_DOC fuzzes against a
# document on disk instead of the served one (a saved /openapi.json, edited to try a change without a
# rebuild: openapi/openapi.json alone is only the hand-written part).
checks=${SEAKEEP_FUZZ_CHECKS:-all}
doc=$base/openapi.json
[[ -n "${SEAKEEP_FUZZ_DOC:-}" ]] && doc=$(realpath "$SEAKEEP_FUZZ_DOC")
common=(--checks "$checks" --max-examples "$examples" --seed "${SEAKEEP_FUZZ_SEED:-1}"
    --generation-database none --workers 1 --request-timeout 30 --no-color)
[[ -n "$max_time" ]] && common+=(--max-time "$max_time")
auth=(--header "Authorization: Bearer $token")
status=0
cd "$work" # schemathesis keeps a cache in its working directory
fuzz_pass() { # $1: pass number, $2: config file, then its own arguments
    local n=$1 config=$2
    shift 2
    "$venv/bin/schemathesis" --config-file "$config" run "$doc" --url "$base" "${common[@]}" "$@" \
        --report junit --report-junit-path "$work/junit-$n.xml" | tee "$work/out-$n.txt" || status=$?
}
# Pass 1: ids of real resources (deletions left out, so the resources live through the pass).
fuzz_pass 1 "$work/ids.toml" "${auth[@]}" --phases "${phases/,stateful/}" --exclude-method DELETE
# Pass 2: generated ids everywhere, deletions included, stateful sequences in the full run.
fuzz_pass 2 "$work/contract.toml" "${auth[@]}" --phases "$phases"
# Pass 3: a client without the token. Its secured requests must get 401 and nothing else; a method
# no operation declares gets 405 with Allow, token or not (the token guards operations, and the
# routes are public in /openapi.json anyway).
fuzz_pass 3 "$work/contract.toml" --phases coverage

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
