"""experiments/traces.py's trace summary reads a real jax.profiler trace."""

from __future__ import annotations

import sys
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "experiments"))

import traces  # noqa: E402


def test_the_costliest_ops_of_a_traced_program_are_listed_with_their_source(tmp_path):
    """A program whose matrix products dominate: they head the list, counted once a run, named
    by the JAX op and the source line that traced them; the shares are of the ops' sum (no
    profiler or executor spans among them), and the time by source line adds up to it."""
    x = jnp.ones((512, 512))  # two products of 2 * 512^3 flops against one add of 512^2: the products lead
    line = sys._getframe().f_lineno + 1
    run = jax.jit(lambda a: (a @ a) @ a + 1.0).lower(x).compile()
    jax.block_until_ready(run(x))
    kernels = traces.traced(run, (x,), tmp_path)
    assert kernels and all(k["ms"] > 0 and k["count"] >= 1 for k in kernels)
    assert [k["ms"] for k in kernels] == sorted((k["ms"] for k in kernels), reverse=True)
    assert abs(sum(k["share"] for k in kernels) - 1) < 1e-9
    assert not any(k["name"].startswith(("ThunkExecutor", "$", "PjitFunction")) for k in kernels)
    top = kernels[0]
    assert "dot_general" in top["op"] and top["source"] == f"test_traces.py:{line}", top
    sources = traces.by_source(kernels)
    assert sources[0]["source"] == top["source"]
    assert abs(sum(k["ms"] for k in sources) - sum(k["ms"] for k in kernels)) < 1e-6


def test_an_op_without_a_source_line_is_grouped_by_its_module_scope():
    op = "jit(update)/while/body/closed_call/transpose(jvp(vmap(Actor)))/Torso_0/Dense_1/dot_general"
    assert traces.op_scope(op) == "transpose(jvp(vmap(Actor)))/Torso_0/Dense_1"
    kernels = [{"name": "a", "ms": 2.0, "count": 1, "source": "", "op": op},
               {"name": "b", "ms": 1.0, "count": 2, "source": "", "op": op.replace("dot_general", "add")},
               {"name": "c", "ms": 4.0, "count": 1, "source": "", "op": ""}]
    assert [(k["source"], k["ms"], k["count"]) for k in traces.by_source(kernels)] == [
        ("(unknown)", 4.0, 1), ("transpose(jvp(vmap(Actor)))/Torso_0/Dense_1", 3.0, 3)]
