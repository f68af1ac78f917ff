"""Env cost against the module count N: random legal steps per second (mask every step) and
bytes per state, side by side in one run for each action form (``--forms``):

- ``dense``: ``envs.mask.legal_mask`` (N <= 32), one draw from the flat mask;
- ``factored``: ``envs.factored`` (any N): a module from ``module_mask``, then a target from
  its ``target_mask``; R5 by the data-parallel Tarjan-Vishkin fixed points;
- ``composed``: ``envs.factored.legal_mask``, the flat mask of ``[env] actions = "factored"``
  observations (N * N * 6 <= 2**16, the flat draw's limit), one draw from it;
- ``factored-dfs``: the factorised form before issue 15's rewrite
  (``experiments/baseline_factored_dfs.py``: sequential depth-first R5, N x N pair words);
- ``env``: whole ``Env.step`` calls of an ``actions = "factored"`` env (the move's rule check,
  the move, reward, the next observation), the action drawn from the observation: from its
  ``MoveWords`` (a module, then a target from ``target_mask``) where it has them, else from its
  flat ``action_mask`` (``argmax_legal``; run this script inside an older checkout to measure
  the env as it was); ``env-flat``: the same, but the flat mask built from the observation and
  the action drawn from it (what an observation carrying the flat mask costs; N <= 104, as
  ``composed``);
  ``env-dense``: ``Env.step`` of the default dense env (N <= 32), flat draw;

and the log-log plots of every layer's scaling.

    python experiments/bench_scaling_n.py [--n 8 16 32 64 128 256] [--batch 16 ...] [--steps 20]
        [--forms dense factored composed factored-dfs env env-flat env-dense] [--out PATH]
        [--baseline OLD.json] [--plot docs/figures/scaling_env.png]
    python experiments/bench_scaling_n.py --preset gpu [--n 64 128 256] [--out PATH]
    python experiments/bench_scaling_n.py --plot-json after=A.json before=B.json --plot PNG
    python experiments/bench_scaling_n.py --plot-planners out/bench/planners-*.json \\
        --plot docs/figures/scaling_planners.png
    python experiments/bench_scaling_n.py --plot-train out/bench/train_scale_cpu.json \\
        --plot docs/figures/scaling_train.png
    python experiments/bench_scaling_n.py --plot-arm out/bench/scaling_arm.json --plot docs/figures/scaling_arm.png

A step is: the mask(s) of the current state, a uniformly random legal move drawn from them, the
move, and the goal distance (``envs.state.distance``), for each ``--batch`` envs at once (vmap) over
``--steps`` steps of a ``lax.scan``, compiled once and timed over ``--repeats`` runs (best).
Structures are random typed polycubes (``reconfig.core.generate.random_goal_task``). Bytes per state:
the env state (task arrays and configuration; for the ``env`` forms the ``EnvState`` itself, with
the factored form's carried moves) and the action mask of its observation (dense and
composed: N*N*6*R booleans; factorised: N + 6N) and, for the ``env`` forms, the observation's
bytes (``obs B``: its arrays; ``env-flat`` adds the flat mask and the (N, N) adjacency it would
hold). Prints a table and writes JSON (default out/bench/scaling_n.json).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import scaling_plots  # noqa: E402
import traces  # noqa: E402

if traces.tracing(sys.argv[1:]):  # before the imports below start JAX's backend
    traces.no_command_buffers()

import baseline_factored_dfs as factored_dfs  # noqa: E402
from benchlib import git_commit  # noqa: E402

import envs  # noqa: E402
from envs import factored  # noqa: E402
from envs import mask as masks  # noqa: E402
from envs import state as st  # noqa: E402
from envs.wrappers import argmax_legal, pick_legal  # noqa: E402
from reconfig.core import (
    generate,  # noqa: E402
    moves,  # noqa: E402
)
from reconfig.core.io import write_json_atomic  # noqa: E402

#: ``--preset gpu``: one GPU, batches large enough to fill it, every N.
PRESETS = {"gpu": {"n": [8, 16, 32, 64, 128, 256], "batch": [4096, 65536], "steps": 50, "repeats": 3}}
FORMS = ("dense", "factored", "composed", "factored-dfs", "env-dense", "env", "env-flat")
ENV_FORMS = ("env-dense", "env", "env-flat")
#: Largest flat mask ``pick_legal`` draws from.
MAX_FLAT = 2**16


def applies(form: str, n: int) -> bool:
    """Whether ``form`` runs at N = n."""
    if form in ("dense", "env-dense"):
        return n <= masks.MAX_MODULES
    if form in ("composed", "env-flat"):  # flat draws; B flat masks of a GPU preset must fit
        return n * n * 6 <= MAX_FLAT
    return True


def _reconfig_task(n: int):
    return generate.random_goal_task(n, n, bounds=max(4, round(2 * n ** (1 / 3)) + 2))


def _task(n: int):
    return st.task_arrays(_reconfig_task(n))


def _env_draw(flat: bool):
    """``draw(key, obs) -> flat action``: from the observation's move words (a uniformly random
    legal module, then a uniformly random legal target of it, each ``pick_legal`` on random
    bits) unless ``flat`` or it has none (an older checkout), else from its flat mask."""

    def draw(key, obs):
        if flat or not hasattr(obs, "moves"):
            return argmax_legal(key, obs.action_mask)
        bits = jax.random.bits(key, (2,), jnp.uint32)
        n = obs.rotations.shape[0]
        i = pick_legal(bits[0], obs.moves.module)
        t = pick_legal(bits[1], obs.target_mask(i).reshape(-1))
        return moves.encode(i, t // 6, t % 6, 0, n, 1)

    return draw


def _env_rollout(env, draw, steps: int):
    """``run(keys) -> final distances``: ``Env.step`` for ``steps`` steps from fresh resets, jitted."""

    def one(key):
        state, ts = env.reset(key)

        def step(carry, key):
            state, obs = carry
            state, ts = env.step(state, draw(key, obs))
            return (state, ts.observation), None

        (state, _), _ = jax.lax.scan(step, (state, ts.observation), jax.random.split(key, steps))
        return state.distance

    return jax.jit(jax.vmap(one))


def _rollout(form: str, n_rolls: int, steps: int):
    """``run(keys, task_batch) -> final distances`` for one action form, jitted."""

    def flat_move(legal_mask):
        def move(key, task, p, q):
            legal = legal_mask(p, q, task.bounds, n_rolls).reshape(-1)
            flat = pick_legal(jax.random.bits(key, (), jnp.uint32), legal)
            i, j, k, r, _ok = moves.decode(flat, p.shape[0], n_rolls)
            return i, j, k, r
        return move

    def two_step_move(module):
        def move(key, task, p, q):
            return module.random_move(key, p, q, task.bounds, n_rolls)[0]
        return move

    draw = {"dense": flat_move(masks.legal_mask), "composed": flat_move(factored.legal_mask),
            "factored": two_step_move(factored), "factored-dfs": two_step_move(factored_dfs)}[form]

    def one(key, task):
        def step(carry, key):
            p, q, _d = carry
            i, j, k, r = draw(key, task, p, q)
            p, q = moves.apply(p, q, i, j, k, r)
            return (p, q, st.distance(task, p, q)), None

        (p, q, d), _ = jax.lax.scan(step, (task.positions, task.rotations, jnp.int32(0)), jax.random.split(key, steps))
        return d

    return jax.jit(jax.vmap(one))


def _nbytes(tree) -> int:
    return sum(x.nbytes for x in jax.tree.leaves(tree))


def measure(n: int, form: str, batch: int, steps: int, repeats: int, trace_dir: Path | None = None) -> dict:
    """One row: steps per second of ``form`` at N = ``n`` (best of ``repeats``), its compile time
    and bytes; with ``trace_dir``, also one more run traced (``traces.traced``): its costliest
    kernels and their time by source line (``kernels``, ``sources``)."""
    task = _task(n)
    row = {"n": n, "form": form, "batch": batch, "steps": steps}
    if form in ENV_FORMS:
        env = envs.from_task(_reconfig_task(n), actions="dense" if form == "env-dense" else "factored")
        run = _env_rollout(env, _env_draw(form != "env"), steps)
        state_shape, first = jax.eval_shape(env.reset, jax.random.key(0))
        obs_bytes = sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(first.observation))
        state = sum(8 if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) else x.size * x.dtype.itemsize
                    for x in jax.tree.leaves(state_shape))  # the EnvState itself; a key is two uint32 words
        row["obs_bytes"] = obs_bytes + (env.num_actions + n * n if form == "env-flat" else 0)
        args = ()
    else:
        run = _rollout(form, 1, steps)
        args = (jax.tree.map(lambda x: jnp.broadcast_to(x, (batch,) + x.shape), task),)
        state = _nbytes(task) + task.positions.nbytes + task.rotations.nbytes + 4 * 3  # task, config, steps etc.
    keys = jax.random.split(jax.random.key(n), batch)
    start = time.perf_counter()
    run = run.lower(keys, *args).compile()
    run(keys, *args).block_until_ready()
    compile_s = time.perf_counter() - start
    best = float("inf")
    for rep in range(repeats):
        keys = jax.random.split(jax.random.key(n + 1000 * (rep + 1)), batch)
        start = time.perf_counter()
        run(keys, *args).block_until_ready()
        best = min(best, time.perf_counter() - start)
    mask = n * n * 6 if form in ("dense", "composed", "env-dense", "env-flat") else n + 6 * n
    row = {**row, "steps_per_s": batch * steps / best, "compile_s": compile_s, "state_bytes": state, "mask_bytes": mask}
    if trace_dir is not None:
        kernels = traces.traced(run, (keys, *args), trace_dir / f"{form}-n{n}-b{batch}")
        row.update(kernels=kernels[:60], sources=traces.by_source(kernels))
    return row


def print_table(rows) -> None:
    print(f"{'N':>4} {'form':12} {'batch':>6} {'steps/s':>11} {'compile s':>9} {'state B':>8} {'mask B':>8} {'obs B':>8}")
    for r in rows:
        print(f"{r['n']:4d} {r['form']:12} {r['batch']:6d} {r['steps_per_s']:11.0f} {r['compile_s']:9.1f} "
              f"{r['state_bytes']:8d} {r['mask_bytes']:8d} {r.get('obs_bytes', '-'):>8}")


def _one_per_n(rows) -> list[dict]:
    """The first row of each module count, in order of N (bytes do not depend on the batch)."""
    first: dict[int, dict] = {}
    for r in rows:
        first.setdefault(r["n"], r)
    return [first[n] for n in sorted(first)]


def plot_env(rows, path) -> None:
    plt = scaling_plots.pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    forms = list(dict.fromkeys(r["form"] for r in rows))
    for form in forms:
        for batch in sorted({r["batch"] for r in rows}):
            sel = [r for r in rows if r["form"] == form and r["batch"] == batch]
            if sel:
                ax1.loglog([r["n"] for r in sel], [r["steps_per_s"] for r in sel], "o-", label=f"{form}, B={batch}")
        sel = _one_per_n([r for r in rows if r["form"] == form])
        if sel and form in ("dense", "factored"):
            ax2.loglog([r["n"] for r in sel], [r["mask_bytes"] for r in sel], "o-", label=f"{form} mask")
        if sel and "obs_bytes" in sel[0] and not form.startswith("env-dense"):
            ax2.loglog([r["n"] for r in sel], [r["obs_bytes"] for r in sel], "^:", label=f"{form} observation")
        if sel and (form.startswith("factored") or form.startswith("env")) and not form.startswith("env-dense"):
            ax2.loglog([r["n"] for r in sel], [r["state_bytes"] for r in sel], "s--", label=f"{form} state")
    ax1.set(xlabel="modules N", ylabel="env steps / s", title="random legal steps (mask every step)")
    ax2.set(xlabel="modules N", ylabel="bytes per env", title="memory per env")
    ns = sorted({r["n"] for r in rows})
    for ax in (ax1, ax2):
        scaling_plots.module_axes(ax, ns)
    scaling_plots.save(fig, path)


def plot_planners(bench_jsons, path) -> None:
    """Planning time per solved task and per move against N from bench_planners.py JSONs."""
    plt = scaling_plots.pyplot()
    files = [(Path(f).stem, json.loads(Path(f).read_text())["runs"]) for f in bench_jsons]
    shared = {p for p in {r["planner"] for _s, rs in files for r in rs}
              if sum(any(r["planner"] == p for r in rs) for _s, rs in files) > 1}
    # A planner in several files (code before and after a change) is told apart by the last part
    # of the file name (planners-greedy-before.json: "greedy (before)").
    runs = [{**r, "planner": f"{r['planner']} ({stem.split('-')[-1]})" if r["planner"] in shared else r["planner"]}
            for stem, rs in files for r in rs]
    fig, ax = plt.subplots(figsize=(7.2, 3.6))
    for planner in sorted({r["planner"] for r in runs}):
        ns = sorted({r["n"] for r in runs if r["planner"] == planner})
        solved = [[r for r in runs if r["n"] == n and r["planner"] == planner and r["moves"]] for n in ns]
        keep = [(n, s) for n, s in zip(ns, solved) if s]
        ax.loglog([n for n, _ in keep], [sum(r["time_s"] for r in s) / len(s) for _, s in keep], "o-",
                  label=f"{planner}: s per solved task")
        ax.loglog([n for n, _ in keep], [sum(r["time_s"] for r in s) / sum(r["moves"] for r in s) for _, s in keep],
                  "s--", label=f"{planner}: s per move")
    ax.set(xlabel="modules N", ylabel="seconds", title="planning time (this CPU)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.02, 0.5))
    scaling_plots.save(fig, path)


def _labelled_rows(parser, specs) -> list[dict]:
    """The rows of each ``LABEL=PATH`` JSON, their forms tagged with the label."""
    rows = []
    for spec in specs:
        label, sep, path = spec.partition("=")
        if not sep or not Path(path).is_file():
            parser.error(f"--plot-json: expected LABEL=PATH of an existing JSON, got {spec!r}")
        rows += [{**r, "form": f"{r['form']} ({label})"} for r in json.loads(Path(path).read_text())["rows"]]
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--preset", choices=tuple(PRESETS), default=None)
    parser.add_argument("--n", type=int, nargs="+", default=[8, 16, 32, 64, 128, 256])
    parser.add_argument("--batch", type=int, nargs="+", default=[16])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--forms", nargs="+", choices=FORMS, default=list(FORMS))
    parser.add_argument("--out", default="out/bench/scaling_n.json")
    parser.add_argument("--plot", default=None, help="figure to write (PNG)")
    parser.add_argument("--plot-planners", nargs="+", default=None, help="plot bench_planners.py JSONs instead")
    parser.add_argument("--plot-train", nargs="+", default=None,
                        help="plot bench_train.py JSONs (--preset scale-cpu) instead: time and memory per update")
    parser.add_argument("--plot-arm", nargs="+", default=None,
                        help="plot bench_scaling_arm.py JSONs instead: arm time per move, validation speed")
    parser.add_argument("--plot-json", nargs="+", default=None, metavar="LABEL=PATH",
                        help="plot JSONs of this script instead of measuring, each row's form tagged 'FORM (LABEL)'")
    parser.add_argument("--baseline", default=None,
                        help="a JSON of this script run in an older checkout: its rows join the table and plot as "
                        "'FORM (before)'")
    parser.add_argument("--trace", default=None, metavar="DIR",
                        help="also trace one more run of each row (jax.profiler, perfetto, into DIR/<row>) and "
                        "list its costliest kernels and source lines")
    args = parser.parse_args(argv)
    if args.preset:  # the preset's values are defaults: flags given on the command line win
        parser.set_defaults(**PRESETS[args.preset])
        args = parser.parse_args(argv)
    if args.plot_planners:
        plot_planners(args.plot_planners, args.plot or "docs/figures/scaling_planners.png")
        return 0
    for jsons, plot, default in ((args.plot_train, scaling_plots.plot_training, "scaling_train.png"),
                                 (args.plot_arm, scaling_plots.plot_arm, "scaling_arm.png")):
        if jsons:
            plot(jsons, args.plot or f"docs/figures/{default}")
            return 0
    if args.plot_json:
        plot_env(_labelled_rows(parser, args.plot_json), args.plot or "docs/figures/scaling_env.png")
        return 0
    rows = []
    for n in args.n:
        for batch in args.batch:
            for form in [f for f in args.forms if applies(f, n)]:
                rows.append(measure(n, form, batch, args.steps, args.repeats,
                                    None if args.trace is None else Path(args.trace)))
                print_table(rows[-1:])
                if args.trace is not None:
                    r = rows[-1]
                    print(f"  traced {r['form']} N={r['n']} B={r['batch']}: ms per step of the batch")
                    traces.print_summary(r["kernels"], r["sources"], 1.0 / r["steps"], "ms/step")
                sys.stdout.flush()
    if args.baseline:
        rows += [{**r, "form": f"{r['form']} (before)"} for r in json.loads(Path(args.baseline).read_text())["rows"]]
    print_table(rows)
    write_json_atomic(args.out, {
        "benchmark": "scaling_n", "commit": git_commit(), "backend": jax.default_backend(),
        "device": str(jax.devices()[0]), "machine": f"{platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs", "args": vars(args), "rows": rows,
    })
    print(f"wrote {args.out}")
    if args.plot:
        plot_env(rows, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
