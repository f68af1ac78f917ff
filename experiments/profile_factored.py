"""Where an ``actions = "factored"`` env step spends its time: each piece of ``envs.factored``
and the env jitted alone, vmapped over a batch of distinct structures, on whatever backend runs.

    python experiments/profile_factored.py [--n 64] [--batch 4096 65536] [--walk 32] [--repeats 5]
        [--out out/bench/profile_factored.json]

The batch: ``--walk`` uniformly random legal moves (``factored.random_move``) from the bench
structure of ``bench_scaling_n`` (a random typed polycube), a different walk per lane, so lanes
differ as they do in training (the R5 fixed points run until the batch's slowest lane is done).
Pieces: ``neighbourhood`` (the look-ups and words the env uses), ``neighbourhood.FORM`` (by
each of ``factored.LOOKUPS``: sort and binary search, or comparing with every module), ``cut_vertices`` (R5 of every module, the env's), ``cut_vertices.DTYPE`` (with each
integer type that numbers N modules: ``factored.r5_dtypes``), ``separates`` (R5 of one module), ``parts`` (all the per-module words: the observation's masks), ``parts.carried`` (the same
from the carried ``Neighbourhood``, as a step computes them: R5 and O(N) words), ``distance`` (the goal
entries met), ``action_legal`` (the rule check of a state without its moves), ``words_allow``
(the check against the carried ``MoveWords``), ``random_move`` (masks and a draw),
``observation`` (``Env.observation_of``), ``env.step`` (check, move, reward, next observation;
the lane's legal move; the state carries its moves, neighbourhood and goal status, as after
``reset`` or a step) and ``env.step_unobserved`` (the same from a state without them). Per piece: ms per batch (best of
``--repeats`` after a compile), and lanes per second. Prints a table and writes JSON.
"""

from __future__ import annotations

import argparse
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


def pieces(env):
    """name -> function of (task, positions, rotations, key, legal move (i, j, k, r), the
    configuration's carried words: ``(MoveWords, factored.Neighbourhood, st.GoalStatus)``) for one lane; the
    task is an argument, not a constant (XLA compiles the goal look-ups for minutes when it is
    folded in)."""
    template = env.reset(jax.random.key(0))[0]

    def step(task, p, q, key, move, carried):
        words, near, goals = (None, None, None) if carried is None else carried
        state = template.replace(task=task, positions=p, rotations=q, distance=st.distance(task, p, q), key=key,
                                 moves=words, neighbourhood=near, goals=goals)
        return env.step(state, moves.encode(*move, p.shape[0], 1))  # all of it, or XLA drops the observation

    def lookup(form):
        return lambda task, p, q, key, move, words: factored.neighbourhood(p, form)

    def r5(dtype):
        return lambda task, p, q, key, move, words: factored.cut_vertices(factored.module_neighbours(p), dtype)

    n = template.positions.shape[0]
    return {
        "neighbourhood": lambda task, p, q, key, move, words: factored.neighbourhood(p),
        **{f"neighbourhood.{form}": lookup(form) for form in factored.LOOKUPS},
        "cut_vertices": lambda task, p, q, key, move, words: factored.cut_vertices(factored.module_neighbours(p)),
        **{f"cut_vertices.{dtype}": r5(dtype) for dtype in factored.r5_dtypes(n)},
        "separates": lambda task, p, q, key, move, words: factored.separates(factored.module_neighbours(p), move[0]),
        "parts": lambda task, p, q, key, move, words: factored.parts(p, q, task.bounds),
        "parts.carried": lambda task, p, q, key, move, words: factored.parts(p, q, task.bounds, words[1]),
        "distance": lambda task, p, q, key, move, words: st.distance(task, p, q),
        "action_legal": lambda task, p, q, key, move, words: factored.action_legal(p, q, task.bounds, *move[:3]),
        "words_allow": lambda task, p, q, key, move, words: factored.words_allow(words[0], p, q, *move[:3]),
        "random_move": lambda task, p, q, key, move, words: factored.random_move(key, p, q, task.bounds, 1),
        "observation": lambda task, p, q, key, move, words: env.observation_of(task, p, q, jnp.int32(0)),
        "env.step": step,
        "env.step_unobserved": lambda task, p, q, key, move, words: step(task, p, q, key, move, None),
    }


def time_piece(fn, task, batch, repeats: int) -> tuple[float, float]:
    """(compile s, best ms per batch) of ``fn`` vmapped over ``batch`` (its arguments after
    ``task``, which every lane shares)."""
    run = jax.jit(jax.vmap(fn, in_axes=(None,) + (0,) * len(batch)))
    start = time.perf_counter()
    jax.block_until_ready(run(task, *batch))
    compile_s = time.perf_counter() - start
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(run(task, *batch))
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
    table = pieces(env)
    unknown = sorted(set(args.only or ()) - set(table))
    if unknown:
        parser.error(f"--only: unknown pieces {unknown} (choose from {', '.join(table)})")
    rows = []
    print(f"{'N':>4} {'batch':>6} {'piece':19} {'ms/batch':>10} {'lanes/s':>12} {'compile s':>9}", flush=True)
    for batch in args.batch:
        positions, rotations, move = walked_batch(task, batch, args.walk)
        near = jax.jit(jax.vmap(factored.Neighbourhood.of))(positions)
        words = jax.jit(jax.vmap(lambda p, q: factored.move_words(factored.parts(p, q, task.bounds))))(positions, rotations)
        goals = jax.jit(jax.vmap(lambda p, q: st.GoalStatus.of(task, p, q)))(positions, rotations)
        words = (words, near, goals)
        lanes = (positions, rotations, jax.random.split(jax.random.key(1), batch), move, words)
        for name, fn in table.items():
            if args.only and name not in args.only:
                continue
            compile_s, ms = time_piece(fn, task, lanes, args.repeats)
            rows.append({"n": args.n, "batch": batch, "piece": name, "ms_per_batch": ms,
                         "lanes_per_s": batch / ms * 1e3, "compile_s": compile_s})
            print(f"{args.n:4d} {batch:6d} {name:19} {ms:10.3f} {batch / ms * 1e3:12.0f} {compile_s:9.1f}", flush=True)
    write_record(args.out, benchmark="profile_factored", backend=jax.default_backend(), args=vars(args), rows=rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
