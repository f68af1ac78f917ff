"""Behaviour cloning on different expert data, same budget each: the paper's reversed random
walks against optimal A* plans of the same scrambles, A* plans with independent start/goal
pairs added, DAgger (A* plans, then A* relabelling of the states the policy visits), and a
curriculum over scramble depth 2..30 then independent pairs against the same data shuffled;
each policy then planned greedily and with a beam on held-out suites.

    python experiments/bench_data.py [--n-modules 8] [--scrambles 400] [--independent 100]
        [--steps 1500] [--batch-size 256] [--widths 1 16] [--variants walks astar ...]
        [--dagger-states 8] [--seed 0] [--out out/bench/data.json]

The training tasks are fresh scrambles of depths drawn in [2, 12] (seeds 300000+) and
independent pairs (seeds after them). Every variant trains the network of
experiments/ship-n8.toml from the same initial parameters for ``--steps`` Adam steps of
``--batch-size`` pairs (``train.bc.train``) and is saved as a run folder under ``--runs``; the
rows are those of experiments/bench_beam.py (plans checked with the rules, moves / A* over the
tasks both solved).

DAgger (``dagger``), same total budget: BC on the A* plans for half the steps; that policy's
greedy rollouts of the training scrambles; up to ``--dagger-states`` distinct unsolved states
each rollout visited (after its start) become tasks of their own, solved by exact A*; BC then
goes on from the half-way parameters (a fresh Adam state) for the other half of the steps on
the A* plans plus those relabelled plans (every state along them labelled with its optimal move).

Depth curriculum (``curriculum``), same total budget, on other data: A* plans of ``--scrambles``
fresh scrambles of depths drawn in [2, 30] (seeds 320000+) and of the independent pairs. Stage s
of ``CURRICULUM_DEPTHS`` trains on the scrambles of depth up to its bound, a last stage on all
of them plus the pairs; each stage has ``--steps`` / 5 steps and goes on from the previous
stage's parameters (a fresh Adam state). ``deep`` is its control: the same data, shuffled, for
``--steps`` steps at once.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_beam import policy_row  # noqa: E402
from benchlib import write_record  # noqa: E402

from reconfig.commands.experts import build_experts  # noqa: E402
from reconfig.core import rules  # noqa: E402
from reconfig.core.generate import CATALOGUE, independent_task, scrambled_task  # noqa: E402
from reconfig.core.task import SuiteEntry, load_suite  # noqa: E402
from reconfig.plan.search import astar  # noqa: E402

CONFIG = Path(__file__).resolve().parent / "ship-n8.toml"
VARIANTS = {"walks": "reversed walks", "astar": "A* plans", "independent": "A* plans + independent pairs",
            "dagger": "DAgger (A* plans, then A* on the policy's states)",
            "deep": "A* plans, depths 2..30 + independent pairs",
            "curriculum": "curriculum: depth <= 6, 12, 20, 30, then + independent pairs"}
#: Scramble depth bounds of the curriculum's stages (inclusive); a last stage adds the independent pairs.
CURRICULUM_DEPTHS = (6, 12, 20, 30)


def training_entries(n: int, scrambles: int, independent: int, seed: int = 300_000):
    import numpy as np

    rng = np.random.default_rng(seed)
    walks = [scrambled_task(seed + s, n, int(rng.integers(2, 13)), types=CATALOGUE) for s in range(scrambles)]
    pairs = [independent_task(seed + scrambles + s, n, types=CATALOGUE) for s in range(independent)]
    return walks, pairs


def deep_entries(n: int, scrambles: int, seed: int = 320_000) -> list[list[SuiteEntry]]:
    """Fresh scrambles of depths drawn in [2, 30], one list per ``CURRICULUM_DEPTHS`` bin."""
    import numpy as np

    rng = np.random.default_rng(seed)
    bins = [[] for _ in CURRICULUM_DEPTHS]
    for s in range(scrambles):
        depth = int(rng.integers(2, CURRICULUM_DEPTHS[-1] + 1))
        bins[int(np.searchsorted(CURRICULUM_DEPTHS, depth))].append(scrambled_task(seed + s, n, depth, types=CATALOGUE))
    return bins


def bc_config(path: Path, run: Path, steps: int, batch_size: int, lr: float, overrides=()):
    """The train config at ``path`` as the BC-only run ``run`` saves (``algo.name = "bc"``)."""
    from train import config as train_config

    return train_config.load(path, [f'train.out="{run}"', 'algo.name="bc"', 'imitation.kind="none"',
                                    f"imitation.steps={steps}", f"imitation.batch_size={batch_size}",
                                    f"imitation.lr={lr}", *overrides])


def clone(config, data_parts, run: Path, seed: int, start=None) -> dict:
    """BC (``train.bc.train``, ``config.imitation``'s steps, batch size and rate) of
    ``config.network`` on the concatenated expert pairs of ``data_parts`` (``ExpertData``), from
    fresh parameters (seeded) or from ``start``'s, on an env of ``config.env.actions``; saves the
    run folder ``run`` and returns its pairs, tasks, time and final loss and accuracy."""
    import jax
    import numpy as np

    from envs.bank import bank_from_tasks
    from envs.env import EnvParams, from_bank
    from train import bc, expert
    from train.checkpoint import Checkpointer, save_config, save_spec
    from train.networks import EnvSpec, make_actor_critic

    names = tuple(CATALOGUE)
    tasks, arrays = [], {k: [] for k in ("index", "positions", "rotations", "step", "action")}
    for data in data_parts:
        index, positions, rotations, step, action = data.pairs()
        arrays["index"].append(index + len(tasks))
        for k, v in zip(("positions", "rotations", "step", "action"), (positions, rotations, step, action)):
            arrays[k].append(v)
        tasks += [data.task(t) for t in range(data.n_tasks)]
    joined = {k: np.concatenate(v) for k, v in arrays.items()}
    env = from_bank(bank_from_tasks(tasks, names), n_modules=tasks[0].n_modules, roll_actions=False, type_names=names,
                    params=EnvParams(max_steps=config.env.max_steps), actions=config.env.actions)
    pairs = expert.observations(env, tasks, joined["index"], joined["positions"], joined["rotations"], joined["step"],
                                joined["action"])
    ac = make_actor_critic(config.network, EnvSpec(env.n_modules, env.n_rolls, env.n_types))
    first = jax.tree.map(lambda x: x[0], pairs["obs"])
    params = ac.init(jax.random.PRNGKey(seed), first) if start is None else start
    t0 = time.perf_counter()
    imitation = config.imitation
    params, info = bc.train(params, ac.logits, pairs, jax.random.PRNGKey(seed + 1), steps=imitation.steps,
                            batch_size=imitation.batch_size, lr=imitation.lr)
    jax.block_until_ready(params)
    seconds = time.perf_counter() - t0
    save_config(run, config)
    save_spec(run, env.n_modules, env.n_rolls, names)
    ckpt = Checkpointer(run)
    ckpt.save(1, {"params": params}, {"params": params})
    ckpt.close()
    return {"run": str(run), "pairs": int(joined["action"].size), "tasks": len(tasks), "train_s": seconds,
            "final_bc_loss": float(np.mean(np.asarray(info["bc_loss"])[-100:])),
            "final_bc_accuracy": float(np.mean(np.asarray(info["bc_accuracy"])[-100:]))}


def train_variant(name: str, data_parts, run: Path, steps: int, batch_size: int, lr: float, seed: int,
                  start=None) -> dict:
    """``clone`` of the ship-n8 network (``CONFIG``): the variant's result."""
    return {"variant": name, **clone(bc_config(CONFIG, run, steps, batch_size, lr), data_parts, run, seed, start)}


def visited_states(run, entries, per_task: int, spread: bool = False, rollouts=None) -> list[SuiteEntry]:
    """Up to ``per_task`` distinct unsolved states (after the start) of the greedy rollout of the
    policy in ``run`` (a run folder or a loaded ``Policy``) on each entry's task, each as a task
    with that start and the same goal: the first ones, or (``spread``) evenly spaced over all of
    the rollout's distinct unsolved states."""
    import dataclasses

    import numpy as np

    from train.policy import Policy

    policy = run if isinstance(run, Policy) else Policy.load(run)
    tasks = [e.task for e in entries]
    out = policy.evaluate(tasks) if rollouts is None else rollouts
    visited = []
    for lane, (task, distance) in enumerate(zip(tasks, out["distance"])):
        seen, states = set(), []
        for k, state in enumerate(rules.replay(task, Policy.found_actions(task, out, lane))[1:]):
            if len(states) == per_task and not spread:
                break
            key = (state.positions.tobytes(), state.rotations.tobytes())
            if key in seen or distance[k + 1] == 0:  # the env's unmet goal entries after move k
                continue
            seen.add(key)
            states.append((k, state))
        if spread and len(states) > per_task:
            states = [states[int(i)] for i in np.linspace(0, len(states) - 1, per_task).round()]
        visited += [SuiteEntry(dataclasses.replace(task, name=f"{task.name}-visit{k + 1}", positions=state.positions,
                                                   rotations=state.rotations)) for k, state in states]
    return visited


def dagger_variant(data, walks, run: Path, steps: int, batch_size: int, lr: float, seed: int,
                   per_task: int) -> dict:
    """The DAgger variant of the module docstring: its result, with the relabelled data's size."""
    from train.policy import Policy

    half = steps // 2
    first = train_variant("DAgger, first half", [data["astar"]], run.with_name(run.name + "-half"), half, batch_size,
                          lr, seed)
    t0 = time.perf_counter()
    visited = visited_states(Path(first["run"]), walks, per_task)
    relabelled = build_experts("dagger", visited, "astar", {"node_budget": 20000})
    label_s = time.perf_counter() - t0
    result = train_variant(VARIANTS["dagger"], [data["astar"], relabelled], run, steps - half, batch_size, lr, seed,
                           start=Policy.load(first["run"]).params)
    result.update(train_s=first["train_s"] + result["train_s"], relabel_s=label_s, visited_states=len(visited),
                  relabelled_pairs=relabelled.n_steps, half_run=first["run"])
    return result


def curriculum_variant(bins, pairs, run: Path, steps: int, batch_size: int, lr: float, seed: int) -> dict:
    """The depth curriculum of the module docstring (``bins``: A* expert data per depth bin,
    ``pairs``: that of the independent pairs): its result, with each stage's data."""
    from train.policy import Policy

    stages = [list(bins[: s + 1]) for s in range(len(bins))] + [[*bins, pairs]]
    per_stage = steps // len(stages)
    params, seconds, sizes = None, 0.0, []
    for s, parts in enumerate(stages):
        last = s == len(stages) - 1
        stage_steps = steps - per_stage * s if last else per_stage
        result = train_variant(VARIANTS["curriculum"], parts, run if last else run.with_name(f"{run.name}-stage{s}"),
                               stage_steps, batch_size, lr, seed, start=params)
        params = None if last else Policy.load(result["run"]).params
        seconds += result["train_s"]
        sizes.append({"steps": stage_steps, "pairs": result["pairs"], "tasks": result["tasks"]})
    result.update(train_s=seconds, stages=sizes)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n-modules", type=int, default=8)
    parser.add_argument("--scrambles", type=int, default=400)
    parser.add_argument("--independent", type=int, default=100)
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--suites", nargs="+", default=["experiments/suites/heldout-n8.json",
                                                        "experiments/suites/heldout-n8-independent.json"])
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    parser.add_argument("--dagger-states", type=int, default=8, help="relabelled states per rollout (DAgger)")
    parser.add_argument("--runs", default="runs/bench-data")
    parser.add_argument("--out", default="out/bench/data.json")
    args = parser.parse_args(argv)

    walks, pairs = training_entries(args.n_modules, args.scrambles, args.independent)
    t0 = time.perf_counter()
    data = {"walks": build_experts("walks", walks, "reversed_walk"), "astar": build_experts("astar", walks, "astar"),
            "independent": build_experts("independent", pairs, "astar")}
    deep = []
    if {"deep", "curriculum"} & set(args.variants):
        deep = [build_experts(f"depth-le{d}", b, "astar", {"node_budget": 20000})
                for d, b in zip(CURRICULUM_DEPTHS, deep_entries(args.n_modules, args.scrambles), strict=True)]
        data.update({f"depth <= {d}": b for d, b in zip(CURRICULUM_DEPTHS, deep, strict=True)})
    print(f"expert data in {time.perf_counter() - t0:.1f} s: " + ", ".join(f"{k} {v.n_steps} pairs"
                                                                        for k, v in data.items()))
    parts = {"walks": [data["walks"]], "astar": [data["astar"]], "independent": [data["astar"], data["independent"]],
             "deep": [*deep, data["independent"]]}
    heldout = []
    for path in args.suites:
        name, entries = load_suite(path)
        tasks = [e.task for e in entries]
        optimal = [len(r.actions) if r.solved else None for r in (astar(t, node_budget=20000) for t in tasks)]
        heldout.append((name, tasks, optimal))
    results = []
    for v, variant in enumerate(VARIANTS):
        if variant not in args.variants:
            continue
        run, label = Path(args.runs) / f"variant{v}", VARIANTS[variant]
        if variant == "dagger":
            result = dagger_variant(data, walks, run, args.steps, args.batch_size, args.lr, args.seed,
                                    args.dagger_states)
        elif variant == "curriculum":
            result = curriculum_variant(deep, data["independent"], run, args.steps, args.batch_size, args.lr, args.seed)
        else:
            result = train_variant(label, parts[variant], run, args.steps, args.batch_size, args.lr, args.seed)
        result["suites"] = {name: [policy_row(tasks, str(run), optimal, width=w) for w in args.widths]
                            for name, tasks, optimal in heldout}
        results.append(result)
        print(f"\n{label}: {result['pairs']} pairs of {result['tasks']} tasks, BC {result['train_s']:.0f} s, "
              f"final loss {result['final_bc_loss']:.3f}, accuracy {result['final_bc_accuracy']:.3f}")
        if "visited_states" in result:
            print(f"  relabelled {result['visited_states']} visited states with A* ({result['relabelled_pairs']} pairs, "
                  f"{result['relabel_s']:.0f} s)")
        for name, rows in result["suites"].items():
            for r in rows:
                ratio = "-" if r["moves_vs_astar"] is None else f"{r['moves_vs_astar']:.3f}"
                moves = "-" if r["mean_moves"] is None else f"{r['mean_moves']:.2f}"
                print(f"  {name:<24} {r['planner']:<14} {100 * r['success_rate']:>6.1f}% {moves:>6} {ratio:>6} "
                      f"{r['time_per_task_s']:>7.3f} s")
    write_record(args.out, variants=results,
                 astar_mean_moves={name: statistics.fmean(o for o in optimal if o) for name, _t, optimal in heldout})
    return 0


if __name__ == "__main__":
    sys.exit(main())
