#!/usr/bin/env bash
# A study's wall time with 1, 2, ... N worker processes on this machine, on a Postgres store made here
# (initdb/pg_ctl in a temporary directory, as the tests do), with an API node running no jobs.
# Threads per worker: the machine's cores divided by the workers (at least 1), so cores are not
# oversubscribed while workers <= cores (more workers than cores: one thread each, oversubscribed).
# Prints one line per worker count, a median of SEAKEEP_BENCH_REPEATS runs (1 by default), with the
# 1-minute load average at the start and at the end of the (last) run beside it.
#   scripts/cluster-bench.sh [max-workers (3)]    env: SEAKEEP_BENCH_TRIALS (6), SEAKEEP_BENCH_EPOCHS (20)
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
cd "$(dirname "$here")"
max=${1:-3}
trials=${SEAKEEP_BENCH_TRIALS:-6}
epochs=${SEAKEEP_BENCH_EPOCHS:-20}
repeats=${SEAKEEP_BENCH_REPEATS:-1}
"$here/with-libtorch.sh" cargo build --release --locked --bin seakeep >&2
bin=$PWD/target/release/seakeep
pgbin=$(ls -d /usr/lib/postgresql/*/bin 2>/dev/null | sort -V | tail -1)
[ -x "$pgbin/initdb" ] || { echo "Postgres server binaries not found (apt-get install postgresql)" >&2; exit 1; }
work=$(mktemp -d)
runas=()
if [ "$(id -u)" = 0 ]; then chown postgres: "$work"; runas=(runuser -u postgres --); fi
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    "${runas[@]}" "$pgbin/pg_ctl" -D "$work/data" -m immediate stop >/dev/null 2>&1 || true
    rm -rf "$work"
}
trap cleanup EXIT
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"${runas[@]}" "$pgbin/initdb" -D "$work/data" -A trust -U seakeep -E UTF8 --locale=C --no-sync >/dev/null
"${runas[@]}" "$pgbin/pg_ctl" -D "$work/data" -l "$work/pg.log" -w \
    -o "-p $port -k $work -c listen_addresses=127.0.0.1" start >/dev/null
cores=$(nproc)
api_port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
api=http://127.0.0.1:$api_port

wait_ready() { for _ in $(seq 600); do curl -sf "$api/readyz" >/dev/null && return; sleep 0.1; done; exit 1; }
job_state() { curl -sf "$api/v1/jobs/$1" | jq -r .state; }

one_run() { # workers -> seconds
    local n=$1 db=b$RANDOM$RANDOM
    "${runas[@]}" "$pgbin/psql" -h 127.0.0.1 -p "$port" -U seakeep -d postgres -qc "CREATE DATABASE $db"
    local url=postgres://seakeep@127.0.0.1:$port/$db dir=$work/art-$db
    mkdir -p "$dir"
    RUST_LOG=error "$bin" serve --bind 127.0.0.1:$api_port --store "$url" --data-dir "$dir" --workers 0 &
    local api_pid=$!
    pids+=("$api_pid")
    wait_ready
    local threads=$(( cores / n )); [ "$threads" -ge 1 ] || threads=1
    local wpids=()
    for _ in $(seq "$n"); do
        RUST_LOG=error "$bin" worker --store "$url" --artifacts "$dir" --workers 1 --threads "$threads" &
        wpids+=($!); pids+=($!)
    done
    local gen ds
    if [ ! -s "$work/records.npz" ]; then # simulated once, uploaded by every later run
        gen=$(curl -sf -H 'content-type: application/json' "$api/v1/datasets/generate" \
            -d '{"sea_states": [{"hs": 4.5, "tz": 9.5, "count": 24}], "seed": 2}')
        ds=$(jq -r .dataset_id <<<"$gen")
        until [ "$(job_state "$(jq -r .job.id <<<"$gen")")" = succeeded ]; do sleep 0.2; done
        curl -sf -o "$work/records.npz" "$api/v1/datasets/$ds/download"
    else
        ds=$(curl -sf --data-binary @"$work/records.npz" "$api/v1/datasets?name=bench" | jq -r .id)
    fi
    local t0 study load0
    load0=$(cut -d' ' -f1 /proc/loadavg)
    t0=$(date +%s.%N)
    study=$(curl -sf -H 'content-type: application/json' "$api/v1/studies" -d "{\"dataset_id\": \"$ds\",
        \"responses\": \"heave\", \"kinds\": [\"fno\"], \"preset\": \"small\", \"epochs\": $epochs,
        \"trials\": $trials, \"seed\": 1}")
    local sid
    sid=$(jq -r .id <<<"$study")
    until [ "$(curl -sf "$api/v1/studies/$sid" | jq -r .finished)" = true ]; do sleep 0.2; done
    local t1 load1
    t1=$(date +%s.%N)
    load1=$(cut -d' ' -f1 /proc/loadavg)
    kill "${wpids[@]}" "$api_pid"
    wait "${wpids[@]}" "$api_pid" 2>/dev/null || true
    python3 -c "print(f'{$t1 - $t0:.1f} $threads $load0 $load1')"
}

echo "# study: $trials fno 'small' trainings of $epochs epochs on 24 records; $cores cores; $(date -u +%FT%TZ)"
echo "workers threads_per_worker wall_s(median of $repeats) speedup load_1m_start load_1m_end"
base=""
for n in $(seq "$max"); do
    times=()
    threads="" l0="" l1=""
    for _ in $(seq "$repeats"); do
        read -r t threads l0 l1 < <(one_run "$n")
        times+=("$t")
    done
    med=$(printf '%s\n' "${times[@]}" | sort -g | awk '{a[NR]=$1} END {print (NR%2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}')
    [ -n "$base" ] || base=$med
    echo "$n $threads $med $(python3 -c "print(f'{$base / $med:.2f}')") $l0 $l1"
done
