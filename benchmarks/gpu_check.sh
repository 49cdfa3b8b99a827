#!/usr/bin/env bash
# The GPU check: set up, then CUDA tests, 200 AMP training iterations of the shapes
# recipe, R50 Cityscapes inference FPS / peak memory at 1024x2048, and the ONNX export on ONNX
# Runtime's CUDA provider (skipped where it is not installed) -> output/bench/gpu_check.json.
# Needs only the repository and the package registries; about 8 minutes on one GPU.
#   bash benchmarks/gpu_check.sh            # on a GPU machine
#   bash benchmarks/gpu_check.sh --dry-run  # anywhere: toy sizes on the CPU (tests the script)
set -euo pipefail
cd "$(dirname "$0")/.."
make setup >/dev/null
exec .venv/bin/python -W ignore benchmarks/gpu_check.py "$@"
