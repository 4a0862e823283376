#!/usr/bin/env bash
# Provides a CPU libtorch 2.13.0 for tch 0.26 and prints its directory on stdout.
#
# No libtorch download site is reachable from our machines, but PyPI is: the torch 2.13.0 wheel carries
# libtorch_cpu.so, libc10.so, libgomp and the headers. libtorch_cpu.so is still linked against the CUDA
# runtime and CUPTI (it dlopens the rest), so those two come from NVIDIA's cuda-toolkit wheels.
# The result is cached outside the repository so CI and later sessions reuse it; a warm cache costs a stat.
# A user who already has libtorch sets LIBTORCH and this script only checks it.
set -euo pipefail

TORCH_VERSION=2.13.0
CUDA_TOOLKIT_VERSION=13.0.3
CACHE_ROOT="${SEAKEEP_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/seakeep}"
DEST="$CACHE_ROOT/libtorch-$TORCH_VERSION"
STAMP="$DEST/.complete"

log() { echo "libtorch.sh: $*" >&2; }

check_dir() {
  local dir=$1
  [ -f "$dir/lib/libtorch_cpu.so" ] && [ -f "$dir/lib/libc10.so" ] && [ -d "$dir/include/torch" ]
}

if [ -n "${LIBTORCH:-}" ]; then
  if check_dir "$LIBTORCH"; then
    echo "$LIBTORCH"
    exit 0
  fi
  log "LIBTORCH=$LIBTORCH does not hold lib/libtorch_cpu.so, lib/libc10.so and include/torch"
  exit 1
fi

if [ -f "$STAMP" ] && check_dir "$DEST"; then
  echo "$DEST"
  exit 0
fi

command -v python3 >/dev/null || { log "python3 (with pip) is needed to fetch the torch wheel"; exit 1; }
mkdir -p "$CACHE_ROOT"
WORK=$(mktemp -d "$CACHE_ROOT/.fetch.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

log "fetching torch==$TORCH_VERSION from PyPI (about 530 MB, once)"
python3 -m pip download --quiet --no-deps --only-binary=:all: --dest "$WORK/wheels" "torch==$TORCH_VERSION"
log "fetching cuda-toolkit[cudart,cupti]==$CUDA_TOOLKIT_VERSION (runtime libraries libtorch_cpu.so links)"
python3 -m pip install --quiet --no-compile --target "$WORK/cuda" "cuda-toolkit[cudart,cupti]==$CUDA_TOOLKIT_VERSION"

# pip checks each wheel's sha256 against the index's; we also record what we used.
WHEEL=$(ls "$WORK"/wheels/torch-"$TORCH_VERSION"-*.whl)
python3 - "$WHEEL" "$WORK/unpacked" <<'PY'
import sys, zipfile
wheel, out = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    bad = z.testzip()
    if bad is not None:
        sys.exit(f"corrupt member in {wheel}: {bad}")
    # The CPU libraries tch links and loads; libtorch_cuda*, nvrtc, nvshmem and the Python bindings stay out
    # (torch-sys would link CUDA if it saw libtorch_cuda.so).
    keep = {"libtorch_cpu.so", "libtorch.so", "libc10.so", "libgomp.so.1", "libshm.so", "libtorch_global_deps.so"}
    members = [m for m in z.namelist() if m.startswith("torch/include/") or
               (m.startswith("torch/lib/") and m.split("/")[-1] in keep)]
    missing = keep - {m.split("/")[-1] for m in members}
    if missing:
        sys.exit(f"{wheel} lacks {sorted(missing)}")
    z.extractall(out, members)
PY

STAGE="$WORK/libtorch"
mkdir -p "$STAGE/lib"
mv "$WORK/unpacked/torch/include" "$STAGE/include"
for f in "$WORK"/unpacked/torch/lib/*.so*; do
  mv "$f" "$STAGE/lib/"
done
for lib in libcudart.so.13 libcupti.so.13; do
  src=$(find "$WORK/cuda" -name "$lib*" -type f | head -n 1)
  if [ -z "$src" ]; then log "cuda-toolkit wheel did not contain $lib"; exit 1; fi
  cp "$src" "$STAGE/lib/$lib"
done
check_dir "$STAGE" || { log "unpacked wheel lacks the expected libraries"; exit 1; }
sha256sum "$WHEEL" | sed "s#  .*/#  #" > "$STAGE/SOURCE.sha256"
echo "torch==$TORCH_VERSION cuda-toolkit==$CUDA_TOOLKIT_VERSION" > "$STAGE/VERSION"

rm -rf "$DEST"
mv "$STAGE" "$DEST"
touch "$STAMP"
log "libtorch ready in $DEST"
echo "$DEST"
