"""Where an ``actions = "factored"`` env step spends its time: each piece of ``envs.factored``
and the env jitted alone, vmapped over a batch of distinct structures, on whatever backend runs.

    python experiments/profile_factored.py [--n 64] [--batch 4096 65536] [--walk 32] [--repeats 5]
        [--out out/bench/profile_factored.json]

The batch: ``--walk`` uniformly random legal moves (``factored.random_move``) from the bench
structure of ``bench_scaling_n`` (a random typed polycube), a different walk per lane, so lanes
differ as they do in training (the R5 fixed points run until the batch's slowest lane is done).
Pieces: ``neighbourhood`` (cell look-ups: sort + 24N binary searches), ``cut_vertices`` (R5 of
every module, five fixed points), ``cut_vertices_bits`` and ``cut_vertices_matmul`` (the same by
bit-set searches or 0/1 matrix products, GPU candidates the env does not use), ``separates`` (R5 of
one module: the step's rule check), ``parts`` (all the per-module words: the observation's masks;
``parts_bits`` / ``parts_matmul`` with those R5 forms), ``action_legal`` (the step's whole rule
check), ``random_move`` (masks and a draw), ``observation`` (``Env.observation_of``) and
``env.step`` (rule check, move, reward, next observation; the lane's legal move; ``env.step_bits``
/ ``env.step_matmul`` with the env's R5 rebound to those forms). Per piece: ms per batch (best of
``--repeats`` after a compile), and lanes per second. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_scaling_n import _reconfig_task  # noqa: E402
from benchlib import write_record  # noqa: E402

import envs  # noqa: E402
from envs import factored  # noqa: E402
from envs import state as st  # noqa: E402
from reconfig.core import moves  # noqa: E402

#: The R5 forms compared with the env's (``*_bits``, ``*_matmul`` pieces).
R5_FORMS = {"bits": factored.cut_vertices_bits, "matmul": factored.cut_vertices_matmul}


def walked_batch(task, batch: int, walk: int, seed: int = 0):
    """``(positions, rotations, action)`` of ``batch`` structures, each ``walk`` random legal
    moves away, and a random legal move ``(i, j, k, r)`` of each."""

    def one(key):
        def step(carry, key):
            p, q = carry
            (i, j, k, r), _ok = factored.random_move(key, p, q, task.bounds, 1)
            return moves.apply(p, q, i, j, k, r), None

        walk_key, move_key = jax.random.split(key)
        p, q = jax.lax.scan(step, (task.positions, task.rotations), jax.random.split(walk_key, walk))[0]
        return p, q, jnp.stack(factored.random_move(move_key, p, q, task.bounds, 1)[0])

    return jax.jit(jax.vmap(one))(jax.random.split(jax.random.key(seed), batch))


def pieces(env, task):
    """name -> function of (positions, rotations, key, legal move (i, j, k, r)) for one lane."""
    bounds = task.bounds
    template = env.reset(jax.random.key(0))[0]

    def step(p, q, key, move):
        state = template.replace(positions=p, rotations=q, distance=st.distance(task, p, q), key=key)
        return env.step(state, moves.encode(*move, p.shape[0], 1))  # all of it, or XLA drops the observation

    return {
        "neighbourhood": lambda p, q, key, move: factored.neighbourhood(p),
        "cut_vertices": lambda p, q, key, move: factored.cut_vertices(factored.module_neighbours(p)),
        "cut_vertices_bits": lambda p, q, key, move: factored.cut_vertices_bits(factored.module_neighbours(p)),
        "cut_vertices_matmul": lambda p, q, key, move: factored.cut_vertices_matmul(factored.module_neighbours(p)),
        "separates": lambda p, q, key, move: factored.separates(factored.module_neighbours(p), move[0]),
        "parts": lambda p, q, key, move: factored.parts(p, q, bounds),
        "parts_bits": lambda p, q, key, move: factored.parts(p, q, bounds, r5=R5_FORMS["bits"]),
        "parts_matmul": lambda p, q, key, move: factored.parts(p, q, bounds, r5=R5_FORMS["matmul"]),
        "action_legal": lambda p, q, key, move: factored.action_legal(p, q, bounds, *move[:3]),
        "random_move": lambda p, q, key, move: factored.random_move(key, p, q, bounds, 1),
        "observation": lambda p, q, key, move: env.observation_of(task, p, q, jnp.int32(0)),
        "env.step": step,
        "env.step_bits": step,
        "env.step_matmul": step,
    }


@contextlib.contextmanager
def env_r5(name: str):
    """``env.step_bits`` / ``env.step_matmul``: the env traced with that R5 (``factored.ALL_CUT_VERTICES``)."""
    saved = factored.ALL_CUT_VERTICES
    factored.ALL_CUT_VERTICES = R5_FORMS.get(name.removeprefix("env.step_"), saved)
    try:
        yield
    finally:
        factored.ALL_CUT_VERTICES = saved


def time_piece(fn, batch, repeats: int) -> tuple[float, float]:
    """(compile s, best ms per batch) of ``fn`` vmapped over ``batch`` (its arguments)."""
    run = jax.jit(jax.vmap(fn))
    start = time.perf_counter()
    jax.block_until_ready(run(*batch))
    compile_s = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(run(*batch))
        best = min(best, time.perf_counter() - start)
    return compile_s, 1e3 * best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=64)
    parser.add_argument("--batch", type=int, nargs="+", default=[4096, 65536])
    parser.add_argument("--walk", type=int, default=32, help="random legal moves from the bench structure")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--only", nargs="+", default=None, help="pieces to time (default all)")
    parser.add_argument("--out", default="out/bench/profile_factored.json")
    args = parser.parse_args(argv)

    reconfig_task = _reconfig_task(args.n)
    env = envs.from_task(reconfig_task, actions="factored")
    task = st.task_arrays(reconfig_task)
    table = pieces(env, task)
    unknown = sorted(set(args.only or ()) - set(table))
    if unknown:
        parser.error(f"--only: unknown pieces {unknown} (choose from {', '.join(table)})")
    rows = []
    print(f"{'N':>4} {'batch':>6} {'piece':19} {'ms/batch':>10} {'lanes/s':>12} {'compile s':>9}", flush=True)
    for batch in args.batch:
        positions, rotations, move = walked_batch(task, batch, args.walk)
        lanes = (positions, rotations, jax.random.split(jax.random.key(1), batch), move)
        for name, fn in table.items():
            if args.only and name not in args.only:
                continue
            with env_r5(name):
                compile_s, ms = time_piece(fn, lanes, args.repeats)
            rows.append({"n": args.n, "batch": batch, "piece": name, "ms_per_batch": ms,
                         "lanes_per_s": batch / ms * 1e3, "compile_s": compile_s})
            print(f"{args.n:4d} {batch:6d} {name:19} {ms:10.3f} {batch / ms * 1e3:12.0f} {compile_s:9.1f}", flush=True)
    write_record(args.out, benchmark="profile_factored", backend=jax.default_backend(), args=vars(args), rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
