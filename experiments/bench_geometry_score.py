"""The factored head's target logits with their gradient: the geometry term as ``nn.Dense(1)``
of the four stacked feature arrays (the form before ``networks.GeometryScore``) against
``GeometryScore``'s weighted sum, interleaved in one process. Prints a table, writes JSON.

    python experiments/bench_geometry_score.py --batch 64 --n 64 --repeats 3
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import flax.linen as nn
import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from benchlib import write_record  # noqa: E402

from train.networks import GeometryScore  # noqa: E402


class Stacked(nn.Module):
    """The bilinear target term plus ``nn.Dense(1)`` of the stacked geometry (the old form)."""

    @nn.compact
    def __call__(self, query, key, features):
        return jnp.einsum("iw,jkrw->ijkr", query, key) + nn.Dense(1)(jnp.stack(features, axis=-1))[..., 0]


class Summed(nn.Module):
    """The same with ``GeometryScore`` (the same parameters)."""

    @nn.compact
    def __call__(self, query, key, features):
        return jnp.einsum("iw,jkrw->ijkr", query, key) + GeometryScore(name="Dense_0")(features)


def gradient_program(module, batch: int, n: int, width: int):
    """``(grad, params, args)``: the jitted gradient of a scalar of the batch's target logits."""
    keys = jax.random.split(jax.random.key(0), 6)
    query = jax.random.normal(keys[0], (batch, n, width))
    key = jax.random.normal(keys[1], (batch, n, 6, 1, width))
    features = [jax.random.normal(keys[2 + f], (batch, n, n, 6, 1)) for f in range(4)]
    params = module.init(jax.random.key(1), query[0], key[0], [f[0] for f in features])

    def loss(p, q, k, feats):
        return jnp.sum(jnp.tanh(jax.vmap(lambda a, b, c: module.apply(p, a, b, c))(q, k, feats)))

    return jax.jit(jax.grad(loss, argnums=(0, 1))), params, (query, key, features)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--n", type=int, default=64)
    parser.add_argument("--width", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--calls", type=int, default=5, help="calls per timing")
    parser.add_argument("--out", default="out/bench/geometry_score.json")
    args = parser.parse_args(argv)
    programs = {name: gradient_program(m, args.batch, args.n, args.width)
                for name, m in (("stacked", Stacked()), ("summed", Summed()))}
    for grad, params, inputs in programs.values():
        jax.block_until_ready(grad(params, *inputs))
    times = {name: [] for name in programs}
    for _ in range(args.repeats):
        for name, (grad, params, inputs) in programs.items():
            start = time.perf_counter()
            for _ in range(args.calls):
                jax.block_until_ready(grad(params, *inputs))
            times[name].append(1e3 * (time.perf_counter() - start) / args.calls)
    print(f"{'form':8} {'ms per gradient (each repeat)':>40} {'best':>8}")
    for name, ms in times.items():
        print(f"{name:8} {' '.join(f'{t:8.1f}' for t in ms):>40} {min(ms):8.1f}")
    ratio = min(times["stacked"]) / min(times["summed"])
    print(f"stacked / summed: {ratio:.2f}")
    write_record(args.out, args=vars(args), ms=times, ratio=ratio)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
