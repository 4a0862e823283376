#!/usr/bin/env bash
# Makes bench/peers/.venv with torch 2.13.0, numpy and neuraloperator from PyPI for torch_peer.py and
# accuracy_peer.py; idempotent (a ready venv
# costs one `import torch`). Prints the venv's python on stdout.
#
# Method, and why: PyPI's torch 2.13.0 Linux x86_64 wheel (cp311, 527 MB) is the CUDA 13.0 build, and
# `pip install torch==2.13.0` pulls 29 more wheels (nvidia-cublas, -cudnn-cu13, -cufft, -nccl-cu13,
# -cusolver, -cusparse(lt), -nvshmem, triton, ...): 2.6 GB of downloads in all (measured on this machine:
# `pip download` 22 s; a fresh `./setup.sh` from PyPI 44 s end to end; 4.7 GB on disk). A lighter `--no-deps` install does NOT
# import: torch/_C links libtorch_python.so, which links libtorch.so -> libtorch_cuda.so, whose NEEDED list
# is libcudart, libcublas(Lt), libcudnn, libcufft, libcufile, libcurand, libcusparse(Lt), libnccl,
# libnvrtc and libnvshmem_host; torch/__init__.py then raises "libcublasLt.so.*[0-9] not found". (seakeep's
# own libtorch, scripts/libtorch.sh, gets away with cudart + cupti because tch links libtorch_cpu.so only;
# Python's torch._C cannot.) So the full dependency set is installed, once; nothing from it is used at run
# time beyond loading (torch.cuda.is_available() is False here). The venv is git-ignored.
set -euo pipefail
HERE=$(cd "$(dirname "$0")" && pwd)
VENV="$HERE/.venv"
PY="$VENV/bin/python"
log() { echo "setup.sh: $*" >&2; }

if [ -x "$PY" ] && "$PY" -c 'import numpy, torch, sys; sys.exit(torch.__version__.split("+")[0] != "2.13.0")' 2>/dev/null; then
  # a venv made before neuraloperator joined the requirements gets it added, torch untouched
  if ! "$PY" -W ignore -c 'import neuralop, pytorch_wavelets' 2>/dev/null; then
    log "adding neuraloperator and pytorch_wavelets to $VENV"
    "$PY" -m pip install --quiet --no-compile --only-binary=:all: -r "$HERE/requirements.txt"
  fi
  echo "$PY"
  exit 0
fi
command -v python3 >/dev/null || { log "python3 is needed"; exit 1; }
log "making $VENV (torch 2.13.0 + CUDA runtime wheels: about 2.6 GB download, 4.7 GB on disk, once)"
rm -rf "$VENV"
python3 -m venv "$VENV"
start=$(date +%s)
"$PY" -m pip install --quiet --no-compile --only-binary=:all: -r "$HERE/requirements.txt"
"$PY" -c 'import torch, numpy; print("setup.sh: torch", torch.__version__, "numpy", numpy.__version__)' >&2
log "venv ready in $(( $(date +%s) - start )) s"
echo "$PY"
