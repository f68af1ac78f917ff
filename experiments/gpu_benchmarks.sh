#!/usr/bin/env bash
# All GPU benchmarks in one go (one machine start): env, training, physics (MJX), scaling.
# Usage: bash experiments/gpu_benchmarks.sh OUT_DIR [SECONDS_PER_BENCH]
# Each benchmark runs under a time limit so that one slow part cannot starve the others; each
# prints its table as it goes and writes OUT_DIR/<name>.json.
set -u
out=${1:-out/bench}
limit=${2:-150}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
python -c 'import jax; print("jax", jax.__version__, jax.devices())'
run() { name=$1; shift; echo "=== $name: $*"; timeout "$limit" "$@" || echo "=== $name ended with status $?"; }
run env python experiments/bench_env.py --n 16 8 --batch 1 256 4096 65536 262144 --work 4194304 \
    --max-scan 200 --repeats 3 --ref-seconds 2 --out "$out/env_gpu.json"
run train python experiments/bench_train.py --preset gpu --out "$out/train_gpu.json"
run physics python experiments/bench_physics.py --backends mjx --batches 1 256 4096 8192 16384 --reps 2 \
    --out "$out/physics_gpu.json"
run scaling python experiments/bench_scaling.py --devices 1 2 4 8 --n 16 --batch 65536 \
    --out "$out/scaling_gpu.json"
