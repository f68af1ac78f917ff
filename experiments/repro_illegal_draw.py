"""Minimal reproducer of issue 14's GPU fault: "legal" random draws that the env judges illegal
(4391 of 4.2 M at B = 65536 on one H100, jax 0.11.2; none at B <= 4096, none on the CPU).

    python experiments/repro_illegal_draw.py [--batch 65536 262144] [--draws old rank argmax categorical]
    python experiments/repro_illegal_draw.py --time-batch 4096 [--draws ...]   # each draw alone, timed

Same program as the benchmark that showed it: the 32-task N = 16 scramble suite (depth 10),
key = jax.random.key(B), T = min(200, max(8, 4194304 // B)) steps of auto-reset envs with the
mask every step. Per draw and batch, in one program, it counts (envs.wrappers.draw_checks):
the env's illegal actions, drawn actions false in the carried mask, carried masks unequal to a
fresh mask of the same states, and env-illegal actions the mask allowed. Draws:

  old     the draw before the fix (commit 1cf1834): ``pick_legal``'s integer path on the GPU, a
          two-level count (32 rows of 48) with triangular masked sums and per-env gathers,
          float32 uniforms; kept here verbatim as the thing being reproduced
  rank    ``envs.wrappers.pick_legal`` now: bit-packed words, population counts, shifted-add
          prefix sums, no gather, exact integer rank from 32 random bits
  argmax  ``envs.wrappers.argmax_legal``: arg-max of 31-bit random keys over the legal actions
  categorical  training's sampler, ``MaskedCategorical.sample`` (jax.random.categorical over
          ``finfo.min``-masked logits) with zero logits, i.e. uniform over the legal actions
  old_float  the old draw's CPU path (float32 products), for timing

It also runs the old draw alone (its own jit) on the final masks against a NumPy cumsum pick,
to tell a fault of the draw program from one of the mask or the env. Prints jax version and
card; writes JSON (default out/repro_illegal_draw.json, or $OUT/repro_illegal_draw.json).
"""

from __future__ import annotations

import argparse
import functools
import math
import os
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import envs  # noqa: E402
from envs import wrappers  # noqa: E402
from reconfig.core import generate  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from train.distributions import MaskedCategorical  # noqa: E402


def old_pick_legal(u: jax.Array, mask: jax.Array, products: bool = False) -> jax.Array:
    """``pick_legal`` of commit 1cf1834: ``products=False`` was its path off the CPU (integer
    masked sums), ``products=True`` its CPU path (float32 matrix products)."""
    size = mask.shape[-1]
    width = next(w for w in range(math.isqrt(size - 1) + 1, size + 1) if size % w == 0) if size > 1 else 1
    rows = size // width
    grid = mask.reshape(rows, width)
    exact = jax.lax.Precision.HIGHEST

    def sums(x):
        if products:
            return jnp.dot(x.astype(jnp.float32), jnp.ones(x.shape[-1], jnp.float32), precision=exact)
        return jnp.sum(x, axis=-1, dtype=jnp.int32)

    def prefix(x):
        if products:
            return jnp.dot(x.astype(jnp.float32), jnp.triu(jnp.ones((x.shape[0],) * 2, jnp.float32)), precision=exact)
        idx = jnp.arange(x.shape[0])
        return jnp.sum(jnp.where(idx[:, None] >= idx[None, :], x[None, :], 0), axis=1, dtype=jnp.int32)

    per_row = sums(grid).astype(jnp.int32)
    ends = prefix(per_row).astype(jnp.int32)
    count = ends[-1]
    rank = jnp.minimum((u * count).astype(jnp.int32), jnp.maximum(count - 1, 0))
    row = jnp.minimum(jnp.sum(ends <= rank), rows - 1)
    within = rank - (ends[row] - per_row[row])
    column = jnp.minimum(jnp.sum(prefix(grid[row]).astype(jnp.int32) <= within), width - 1)
    return jnp.where(count > 0, row * width + column, 0).astype(jnp.int32)


#: Draws this script runs: the old one (GPU and CPU paths), the two of ``envs.wrappers`` and
#: training's sampler (``MaskedCategorical.sample`` with zero logits: uniform over the legal).
DRAWS = ("old", "old_float", *wrappers.DRAWS, "categorical")


def _draw(name: str, key: jax.Array, masks: jax.Array) -> jax.Array:
    if name in ("old", "old_float"):
        pick = functools.partial(old_pick_legal, products=name == "old_float")
        return jax.vmap(pick)(jax.random.uniform(key, masks.shape[:1]), masks)
    if name == "categorical":
        return MaskedCategorical.create(jnp.zeros(masks.shape, jnp.float32), masks).sample(key).astype(jnp.int32)
    return wrappers.draw_actions(key, masks, name)


def time_draws(env, batch: int, draws, repeats: int = 5) -> dict:
    """Seconds per batched draw of each of ``draws`` alone (own jit) on the same ``batch`` masks."""
    auto = wrappers.AutoReset(env)
    masks = jax.jit(lambda k: wrappers.batch_reset(auto, k, batch)[1].observation.action_mask)(jax.random.key(batch))
    key = jax.random.key(1)
    out = {}
    for name in draws:
        fn = jax.jit(functools.partial(_draw, name))
        jax.block_until_ready(fn(key, masks))
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            jax.block_until_ready(fn(key, masks))
            times.append(time.perf_counter() - start)
        cost = fn.lower(key, masks).compile().cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        out[name] = {"seconds": statistics.median(times), "flops_per_draw": float(cost.get("flops", -1)) / batch}
    return out


def checked_rollout(env, key, batch: int, steps: int, draw: str):
    """random_rollout's loop with any draw of ``_draw`` and the in-program checks per step."""
    auto = wrappers.AutoReset(env)
    key, first = jax.random.split(key)
    states, ts = wrappers.batch_reset(auto, first, batch)

    def body(carry, step_key):
        states, masks = carry
        actions = _draw(draw, step_key, masks)
        nxt, ts = wrappers.step_many(auto, states, actions)
        checks = wrappers.draw_checks(auto, states, masks, actions, ts.extras["illegal"])
        return (nxt, ts.observation.action_mask), checks | {"illegal": jnp.sum(ts.extras["illegal"], dtype=jnp.int32)}

    (_, masks), out = jax.lax.scan(body, (states, ts.observation.action_mask), jax.random.split(key, steps))
    return masks, out


def old_draw_alone(masks: jax.Array, key: jax.Array) -> dict:
    """The old draw in its own program on ``masks``, against a NumPy cumsum pick of the same rank."""
    u = jax.random.uniform(key, masks.shape[:1])
    got = np.asarray(jax.jit(jax.vmap(old_pick_legal))(u, masks))
    m, u = np.asarray(masks), np.asarray(u)
    count = m.sum(axis=1)
    rank = np.minimum((u * count.astype(np.float32)).astype(np.int64), np.maximum(count - 1, 0))
    want = np.where(count > 0, np.argmax(np.cumsum(m, axis=1) > rank[:, None], axis=1), 0)
    return {"masks": int(m.shape[0]), "differs_from_numpy": int(np.sum(got != want)),
            "false_in_mask": int(np.sum(~m[np.arange(len(got)), got] & (count > 0)))}


def _versions() -> dict:
    found = {}
    for name in ("jaxlib", "jax-cuda12-plugin", "jax-cuda12-pjrt", "jax-cuda13-plugin", "jax-cuda13-pjrt"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, nargs="+", default=[65536, 262144])
    parser.add_argument("--draws", nargs="+", default=["old", "rank", "argmax", "categorical"], choices=DRAWS)
    parser.add_argument("--time-batch", type=int, default=0,
                        help="instead: time each draw alone (own jit) on this many masks, side by side")
    parser.add_argument("--steps", type=int, default=0, help="scan length (default: the benchmark's)")
    parser.add_argument("--out", default=os.path.join(os.environ.get("OUT", "out"), "repro_illegal_draw.json"))
    args = parser.parse_args(argv)
    device = jax.devices()[0]
    record = {"jax": jax.__version__, "packages": _versions(), "device": device.device_kind, "platform": device.platform, "rows": []}
    print(f"# jax {jax.__version__} {record['packages']} on {device.device_kind} ({device.platform})", flush=True)
    tasks = [e.task for e in generate.make_suite("scramble", 16, 32, seed=0, depth=10, roll_actions=False)]
    env = envs.from_suite(tasks)
    if args.time_batch:
        record["draw_seconds"] = {"batch": args.time_batch, **time_draws(env, args.time_batch, args.draws)}
        for name, row in record["draw_seconds"].items():
            if name != "batch":
                print(f"{name:12s} {row['seconds'] * 1e3:9.3f} ms per batch of {args.time_batch}  "
                      f"{row['flops_per_draw']:9.0f} XLA flops per draw", flush=True)
        write_json_atomic(args.out, record)
        print(f"wrote {args.out}")
        return 0
    run = jax.jit(checked_rollout, static_argnums=(2, 3, 4))
    for batch in args.batch:
        steps = args.steps or int(min(200, max(8, 4194304 // batch)))
        for draw in args.draws:
            start = time.perf_counter()
            masks, out = run(env, jax.random.key(batch), batch, steps, draw)
            row = {"batch": batch, "steps": steps, "draw": draw, **{k: int(np.sum(v)) for k, v in out.items()}}
            if draw == "old":
                row["old_draw_alone_on_final_masks"] = old_draw_alone(masks[:65536], jax.random.key(7))
            row["seconds"] = time.perf_counter() - start
            record["rows"].append(row)
            print(" ".join(f"{k}={v}" for k, v in row.items()), flush=True)
            write_json_atomic(args.out, record)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
