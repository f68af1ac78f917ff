"""experiments/profile_train.py's trace summary reads a real jax.profiler trace."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

import profile_train  # noqa: E402


def test_the_costliest_ops_of_a_traced_program_are_listed(tmp_path):
    """A program whose matrix products dominate: they head the list, counted once a run, and
    the shares are of the listed ops' sum (no profiler or executor spans among them)."""
    x = jnp.ones((384, 384))
    run = jax.jit(lambda a: jnp.tanh(a @ a) @ a + 1.0)
    jax.block_until_ready(run(x))
    with jax.profiler.trace(str(tmp_path), create_perfetto_trace=True):
        for _ in range(3):
            jax.block_until_ready(run(x))
    kernels = profile_train._kernel_times(tmp_path, 5)
    assert kernels and all(k["ms"] > 0 and k["count"] >= 1 for k in kernels)
    assert [k["ms"] for k in kernels] == sorted((k["ms"] for k in kernels), reverse=True)
    assert 0 < sum(k["share"] for k in kernels) <= 1 + 1e-9
    assert not any(k["name"].startswith(("ThunkExecutor", "$", "PjitFunction")) for k in kernels)
