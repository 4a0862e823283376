#!/usr/bin/env bash
# seakeep vs PyTorch, side by side in one run: the same networks (FNO and GRU paper presets), the same thread
# count, measured back to back on this machine, then a table with ratios.
#   bench/peers/run.sh            (or: make bench-peers)
# Env: THREADS (2), KINDS (fno,fno-bf16,wno,deeponet,pod-deeponet,gru,gru-case2), PT_EXTRA (fno-einsum; "" for none), NPZ (/tmp/peer.npz),
#      SEAKEEP_CLI (1: also time `seakeep predict` on the NPZ itself), ROUNDS (3: the interleaved
#      seakeep/PyTorch loop is repeated; the table shows every round and the median per cell),
#      OUT (/tmp/peer-bench: raw outputs).
# Steps:
#   1. the dataset NPZ: `seakeep simulate --hs 5.5 --tz 13.5 --samples 1000 --seed 1` (1,000 records of
#      1,000 points, heave among the responses); the release binary is built if missing;
#   2. seakeep: `seakeep bench operators` (src/cli/bench.rs) (`--threads $THREADS --kinds $KINDS`): training records/s at the preset
#      batch (8 batches for FNO, 2 for GRU; the median of 3 epochs after the first) and the wall time to predict 1,000 records
#      of 1,000 points (the median of 3); fno-bf16 trains and predicts in bfloat16 (PyTorch: autocast). it trains and predicts on its own synthetic oscillator
#      records of the same shape (the networks' cost does not depend on the values); with SEAKEEP_CLI=1 the
#      CLI also trains one step on the NPZ and times `seakeep predict` of its 1,000 records (in-process
#      time, as the CLI reports it);
#      Kinds: fno = paper preset (heave: width 32, 4 layers, 50 modes); gru = paper preset for heave case 1,
#      which is GRU 1 x 50 (table S5), not 2 x 200; the 2 x 200 GRU is gru-case2 (preset paper-case2);
#   3. PyTorch: torch_peer.py on the NPZ (bench/peers/.venv, made by setup.sh): the same work sizes, median
#      of 3 epochs after a warm-up epoch, median of 3 predictions, plus the one-record latency;
#   4. the table (table.py). `uptime` before and after, and per step the cores other processes used (from
#      /proc/stat less this script's children) and the 1-minute load average at its end, show how loaded
#      the shared machine was.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
THREADS=${THREADS:-2}
KINDS=${KINDS:-fno,fno-bf16,wno,deeponet,pod-deeponet,gru,gru-case2}
# PyTorch-only variants, compared with the seakeep kind before the first '-' (fno-einsum -> fno).
PT_EXTRA=${PT_EXTRA-fno-einsum}
NPZ=${NPZ:-/tmp/peer.npz}
SEAKEEP_CLI=${SEAKEEP_CLI:-1}
ROUNDS=${ROUNDS:-3}
OUT=${OUT:-/tmp/peer-bench}
mkdir -p "$OUT"
cd "$ROOT"

echo "== load before: $(uptime)"
echo "== $(nproc) cores, threads=$THREADS, kinds=$KINDS, $(date -u +%FT%TZ)"

BIN=$ROOT/target/release/seakeep
if [ ! -x "$BIN" ]; then
  echo "== building $BIN"
  ./scripts/with-libtorch.sh cargo build --release
fi
if [ ! -f "$NPZ" ]; then
  echo "== simulating $NPZ"
  "$BIN" simulate --hs 5.5 --tz 13.5 --samples 1000 --seed 1 --threads "$THREADS" --out "$NPZ"
fi

PY=$("$HERE/setup.sh")

# CPU that other processes used during a step, in cores: the machine's busy jiffies minus this script's
# reaped children's (the machine is shared, so each row of the table carries its own load figure).
busy() { awk '/^cpu /{print $2+$3+$4+$7+$8+$9}' /proc/stat; }
mine() { awk '{print $16+$17}' "/proc/$$/stat"; }
step_start() { B0=$(busy); M0=$(mine); T0=$(date +%s.%N); }
step_end() { # label
  local b m t
  b=$(busy); m=$(mine); t=$(date +%s.%N)
  awk -v l="$1" -v b="$((b - B0))" -v m="$((m - M0))" -v t="$(echo "$t - $T0" | bc)" -v hz="$(getconf CLK_TCK)" \
    -v la="$(cut -d' ' -f1 /proc/loadavg)" \
    'BEGIN{o=(b-m)/hz/t; if(o<0)o=0; printf "%s %.2f %.1f %s\n", l, o, t, la}' | tee -a "${R:-$OUT}/others.txt"
}

# Build first (not timed): other people's edits of src/ may make cargo rebuild.
./scripts/with-libtorch.sh cargo build --quiet --release
OPS="$ROOT/target/release/seakeep bench operators"
IFS=, read -r -a kinds <<< "$KINDS"
IFS=, read -r -a extra <<< "$PT_EXTRA"
rm -rf "$OUT"/r[0-9]*
for round in $(seq 1 "$ROUNDS"); do
  R="$OUT/r$round"
  mkdir -p "$R"
  : > "$R/others.txt"
  : > "$R/seakeep.txt"
  : > "$R/pytorch.jsonl"
  # Interleaved per kind (seakeep, then PyTorch) so that a load change hits both sides of a row alike.
  for label in "${kinds[@]}"; do
    echo "== round $round, $label: seakeep bench operators --threads $THREADS --kinds $label"
    step_start
    $OPS --threads "$THREADS" --kinds "$label" | tee -a "$R/seakeep.txt"
    step_end "seakeep:$label"
    pt="$label"
    for x in "${extra[@]}"; do
      if [ "${x%%-*}" = "$label" ]; then pt="$pt,$x"; fi
    done
    echo "== round $round, $label: pytorch torch_peer.py $NPZ --threads $THREADS --kinds $pt"
    step_start
    # PyTorch predicts in passes of as many records as seakeep's network picked on this CPU
    chunk=$(sed -n "s/^$label: \([0-9]*\) records per prediction pass$/\1/p" "$R/seakeep.txt" | tail -1)
    "$PY" "$HERE/torch_peer.py" "$NPZ" --threads "$THREADS" --kinds "$pt" ${chunk:+--chunk "$chunk"} | tee -a "$R/pytorch.jsonl"
    step_end "pytorch:$pt"
  done
done
R=

: > "$OUT/seakeep_cli.txt"
if [ "$SEAKEEP_CLI" = 1 ]; then
  echo "== seakeep CLI on $NPZ: train 1 iteration (for a checkpoint), then time predict"
  for label in "${kinds[@]}"; do
    case "$label" in
      gru-case2) model=gru; preset=paper-case2; precision=f32 ;;
      fno | gru) model=$label; preset=paper; precision=f32 ;;
      fno-bf16) model=fno; preset=paper; precision=bf16 ;;
      *) continue ;;
    esac
    ck="$OUT/ckpt-$label"
    rm -rf "$ck"
    "$BIN" train --data "$NPZ" --response heave --model "$model" --preset "$preset" --iterations 1 \
      --threads "$THREADS" --out "$ck" > "$OUT/train-$label.json" 2> /dev/null
    step_start
    line=$("$BIN" predict --model "$ck" --input "$NPZ" --threads "$THREADS" --precision "$precision" --out "$OUT/pred-$label.npz" 2>&1 |
      grep '^predicted' | tail -n 1)
    echo "$label $line" | tee -a "$OUT/seakeep_cli.txt"
    step_end "seakeep-cli:$label"
  done
fi

echo "== load after: $(uptime)"
"$PY" "$HERE/table.py" "$OUT"
