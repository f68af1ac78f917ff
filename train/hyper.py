"""Hyper-parameters that live in the training program as arrays, so one compiled program can run
a whole sweep (``vmap`` over sweep members and seeds, PureJaxRL style).

Only float hyper-parameters that change no array shape can be swept: learning rates,
coefficients, discounts. ``train.sweep`` maps such keys to lists of values; the sweep's members
are their Cartesian product, in the order of the keys (the last key varies fastest). A run's
lanes are ``members x seeds``: lane ``m * num_seeds + s`` is member ``m`` with seed ``s``, and
every member sees the same seeds.
"""

from __future__ import annotations

import itertools
import math

import jax.numpy as jnp
import numpy as np

#: Sweepable keys, ``table.key`` as in configs and ``--set``.
SWEEPABLE = (
    "algo.lr_actor", "algo.lr_critic", "algo.ent_coef", "algo.vf_coef", "algo.max_grad_norm",
    "algo.gamma", "algo.gae_lambda", "algo.clip_eps", "algo.tau", "algo.target_entropy_scale",
    "algo.init_alpha", "algo.disc_lr", "imitation.lr",
)


def name(key: str) -> str:
    """The field name a program reads (``"algo.lr_actor"`` -> ``"lr_actor"``)."""
    return key.split(".", 1)[1]


def defaults(config) -> dict[str, float]:
    """Every sweepable value of ``config``, by field name."""
    out = {}
    for key in SWEEPABLE:
        section, field = key.split(".")
        out[field] = float(getattr(getattr(config, section), field))
    return out


def members(config) -> list[dict[str, float]]:
    """The sweep's members: the config's values with each swept combination applied (one member,
    the config itself, when there is no sweep)."""
    base = defaults(config)
    sweep = dict(config.train.sweep)
    combos = itertools.product(*sweep.values()) if sweep else [()]
    return [{**base, **{name(k): float(v) for k, v in zip(sweep, combo)}} for combo in combos]


def label(member: dict[str, float], config) -> str:
    """``lr_actor=0.0003,ent_coef=0.01``: the swept values of one member ("" without a sweep)."""
    return ",".join(f"{name(k)}={member[name(k)]:g}" for k in dict(config.train.sweep))


def lanes(config) -> dict[str, jnp.ndarray]:
    """Per-lane hyper-parameters, float32 arrays of shape (members * num_seeds,)."""
    seeds = config.train.num_seeds
    table = members(config)
    return {k: jnp.asarray(np.repeat([m[k] for m in table], seeds), jnp.float32) for k in table[0]}


def constants(config) -> dict[str, jnp.ndarray]:
    """The config's own values as float32 scalars (one lane, no sweep)."""
    return {k: jnp.float32(v) for k, v in defaults(config).items()}


def check(sweep: dict, key_prefix: str = "train.sweep") -> None:
    """Raise ValueError naming the entry when a sweep is not a table of sweepable keys to
    non-empty lists of finite numbers."""
    for key, values in sweep.items():
        where = f"{key_prefix}.{key}"
        if key not in SWEEPABLE:
            raise ValueError(f"{where}: not sweepable (sweepable: {', '.join(SWEEPABLE)})")
        if not isinstance(values, list | tuple) or not values:
            raise ValueError(f"{where}: expected a non-empty list of numbers")
        for n, v in enumerate(values):
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{where}[{n}]: expected a finite number, got {v!r}")
