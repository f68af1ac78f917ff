#!/usr/bin/env bash
# GPU benchmarks in one machine start, each stage under its own time limit so one slow stage cannot
# starve the others; each prints its table as it goes and writes OUT_DIR/<stage>.json (+ .log).
# Usage: bash experiments/gpu_benchmarks.sh OUT_DIR [STAGE[:SECONDS] ...]
#   stages: illegal env profile train latency fig8 physics scaling scalingn factored scale64 dagger64 refit64
#           ship16 ship32
#           (default: the first eight, 150 s each)
#   e.g.    bash experiments/gpu_benchmarks.sh "$OUT" profile:120 train:300
# ship16 / ship32 train the shipped policies (SIGINT at the limit keeps the last chunk's
# checkpoint), then evaluate and install experiments/checkpoints/n16 / n32 and tar them to OUT.
# factored: the pieces of the factored env step at N = 64 (look-up forms, R5, the step's move check
# with and without the state's carried moves and neighbourhood).
# dagger64: experiments/dagger.py from the shipped n64 policy on out/dagger/train-n64.json (made
# by the command in BENCHMARKS "DAgger at N = 64"; carry out/dagger in), the rounds tarred to
# OUT/dagger64.tgz; put that in out/dagger to go on from them in the next call. Planned on
# heldout-n64 and out/dagger/eval-n64.json where it exists. DAGGER_TASKS (suites), DAGGER_WORKERS,
# DAGGER_RUNS (the rounds' folder, tarred) and DAGGER_ARGS (more dagger.py arguments, last) change it.
# refit64: experiments/dagger_refit.py on the labels of out/dagger/dagger64.tgz (or of the dagger64
# stage before it), REFIT_VARIANTS (NAME:KEY=VALUE,... each) beside REFIT_BASELINES (the shipped
# n64), planned with REFIT_WIDTHS (1 16), tarred to OUT/refit64.tgz; an out/dagger/refit64.tgz is
# unpacked first, so its variants are planned, not cloned again. Stages run one after another;
# for two at once on one GPU, start two of these scripts with XLA_PYTHON_CLIENT_MEM_FRACTION=0.45
# each.
# scale64 trains experiments/scale-n64.toml for 3/4 of its limit (resuming runs/scale-n64; carry
# the run back in to go on), evaluates it on heldout-n64 and tars the run to OUT.
# The GPU image has no mujoco: carry its wheels (device README, Notes) for the physics stage.
set -u
out=${1:-out/bench}
shift || true
stages=${*:-illegal env profile train latency fig8 physics scaling}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader || true
python -c 'import jax; print("jax", jax.__version__, jax.devices())'
stage() {
  name=$1; limit=$2
  case $name in
    illegal) set -- python experiments/repro_illegal_draw.py --batch 65536 262144 --out "$out/illegal.json" ;;
    env) set -- python experiments/bench_env.py --preset gpu --out "$out/env.json" ;;
    profile) set -- bash -c "python experiments/profile_train.py --config experiments/a3c.toml --envs 32 1024 8192 \
           --out $out/profile_a2c_paper.json && python experiments/profile_train.py --config experiments/ppo.toml \
           --set network.kind='\"attention\"' --set network.hidden=[128] --set algo.num_minibatches=24 \
           --envs 1024 8192 --inner 4 --out $out/profile_ppo_attention.json" ;;
    train) set -- python experiments/bench_train.py --preset gpu --row-timeout 100 --budget $((limit - 100)) \
           --out "$out/train.json" ;;
    latency) set -- python experiments/bench_train.py --preset latency --updates 521 --row-timeout 120 \
           --out "$out/latency.json" ;;
    fig8) set -- python experiments/fig8.py --seeds 8 --curves il_a3c,a3c,il_ppo,ppo,il_sac,sac --out "$out/fig8.png" ;;
    physics) set -- python experiments/bench_physics.py --backends mjx --batches 1 256 4096 8192 16384 --reps 2 \
           --out "$out/physics.json" ;;
    scaling) set -- python experiments/bench_scaling.py --devices 1 2 4 8 --n 16 --batch 65536 \
           --out "$out/scaling.json" ;;
    scalingn) set -- python experiments/bench_scaling_n.py --preset gpu --out "$out/scaling_n.json" ;;
    factored) set -- python experiments/profile_factored.py --n 64 --batch 65536 --only neighbourhood.sorted \
           neighbourhood.compared cut_vertices action_legal words_allow parts env.step env.step_unobserved --out "$out/factored.json" ;;
    scale64) set -- bash -c "timeout -k 20 -s INT $((limit * 3 / 4)) python -m reconfig train \
           --config experiments/scale-n64.toml --out runs/scale-n64; python experiments/bench_beam.py \
           --checkpoint runs/scale-n64 --suites experiments/suites/heldout-n64.json --widths 1 16 --samples 0 \
           --astar 0 --out $out/scale64.json; tar czf $out/scale64.tgz runs/scale-n64" ;;
    dagger64) set -- bash -c "[ -f out/dagger/dagger64.tgz ] && tar xzf out/dagger/dagger64.tgz; \
           timeout -k 10 -s INT $((limit - 30)) python experiments/dagger.py --tasks ${DAGGER_TASKS:-out/dagger/train-n64.json} \
           --rounds 4 --states 4 --bc-steps 2500 --workers ${DAGGER_WORKERS:-$(( $(nproc) - 2 ))} --seconds $((limit - 80)) \
           --suites experiments/suites/heldout-n64.json $(ls out/dagger/eval-n64.json 2>/dev/null) \
           --runs ${DAGGER_RUNS:-runs/dagger-n64} --out $out/dagger64.json ${DAGGER_ARGS:-}; \
           tar czf $out/dagger64.tgz ${DAGGER_RUNS:-runs/dagger-n64}" ;;
    refit64) set -- bash -c "[ -d runs/dagger-n64/data ] || tar xzf out/dagger/dagger64.tgz; [ -f out/dagger/refit64.tgz ] && tar xzf out/dagger/refit64.tgz; \
           timeout -k 10 -s INT $((limit - 20)) python experiments/dagger_refit.py --data runs/dagger-n64/data \
           --suites experiments/suites/heldout-n64.json $(ls out/dagger/eval-n64.json 2>/dev/null) --widths ${REFIT_WIDTHS:-1 16} \
           --baselines ${REFIT_BASELINES-experiments/checkpoints/n64} --variant ${REFIT_VARIANTS:-w64:network.width=64 \
           w128l3:network.width=128,network.layers=3,imitation.lr=5e-4} --runs runs/refit-n64 --out $out/refit64.json; \
           tar czf $out/refit64.tgz runs/refit-n64" ;;
    ship16|ship32) n=${name#ship}; set -- bash -c "timeout -s INT $((limit * 2 / 3)) python -m reconfig train \
           --config experiments/ship-n$n.toml --out runs/ship-n$n; python experiments/ship_policy.py \
           experiments/ship-n$n.toml --skip-train --run runs/ship-n$n $([ "$n" = 32 ] && echo --astar 0) && \
           tar czf $out/ship$n.tgz experiments/checkpoints/n$n runs/ship-n$n/metrics.jsonl" ;;
    *) echo "unknown stage $name"; return ;;
  esac
  echo "=== $name (limit ${limit}s): $*"
  timeout -k 15 -s INT "$limit" "$@" 2>&1 | tee "$out/$name.log"
  echo "=== $name ended with status ${PIPESTATUS[0]}"
}
for s in $stages; do
  stage "${s%%:*}" "$( [ "${s#*:}" != "$s" ] && echo "${s#*:}" || echo 150 )"
done
