"""DAgger at large N: the policy's own states relabelled by the greedy planner, then behaviour
cloning on everything relabelled so far, round after round, from a trained checkpoint.

    python experiments/dagger.py [--config experiments/scale-n64.toml] [--start experiments/checkpoints/n64]
        [--tasks out/dagger/train-n64.json ...] [--set KEY=VALUE ...] [--with-data DIR ...]
        [--rounds 3] [--states 8] [--bc-steps 10000] [--lr 3e-4]
        [--batch-size 256] [--workers 8] [--time-budget 10] [--suites experiments/suites/heldout-n64.json]
        [--widths 1 16] [--eval-every 1] [--eval-start] [--seconds 0]
        [--runs runs/dagger] [--out out/bench/dagger.json]

Why: at N = 64 the policy of BC on reversed walks plus PPO gets within 1 to 4 unmet entries of
the goal and then shuttles modules (``experiments/policy_endgame.py``): the walks' states near the
goal are not the tangles the policy itself gets into. So round r rolls the current policy out
greedily on the training tasks (``--tasks``, suites joined), takes up to ``--states`` distinct unsolved
states spread over each rollout (``bench_data.visited_states``), labels every state along
greedy's plan from each (``reconfig experts --source greedy``, ``--workers`` processes, each
state within ``--time-budget`` s), and clones ``--bc-steps`` Adam steps (a fresh Adam state) of
the aggregated data from the current parameters, in the network of the policy it goes on from
(``--start``, such as a ``dagger_refit.py`` run, or the last round), whatever ``--config`` says
(``--set``: other config overrides of the cloning; ``--with-data``: the label files of earlier
runs, cloned too). Round 0 also labels the training tasks' starts
(unless ``--with-data`` brings labels).
The rounds are run folders ``RUNS/roundR`` and the labelled data is saved under ``RUNS/data``:
where ``RUNS`` holds rounds, ``--rounds`` more go on from the last one and all of its data (a
round stopped after its labels were saved clones those again). After every ``--eval-every``-th round and the last one the
policy is planned greedily and with each beam width of ``--widths`` on the held-out suites
(``bench_beam.policy_row``, plans checked with the rules; moves against greedy's;
``--eval-start``: the start's too), and the record is rewritten, so a stopped run keeps its
finished rounds. With ``--seconds`` no round starts once the rounds so far, at their average
pace (plus ``--eval-seconds`` for the last plans when ``--eval-every`` > 1), would pass it.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_beam import policy_row  # noqa: E402
from bench_data import bc_config, clone, visited_states  # noqa: E402
from benchlib import write_record  # noqa: E402

from reconfig.commands.experts import build_experts  # noqa: E402
from reconfig.core.experts import load_experts, save_experts  # noqa: E402
from reconfig.core.task import load_suite  # noqa: E402
from reconfig.plan.greedy import greedy  # noqa: E402


def relabel(name: str, entries, workers: int, time_budget: float) -> list:
    """Greedy expert data of ``entries`` (``ExpertData`` parts), ``workers`` processes."""
    chunks = [entries[c::workers * 4] for c in range(workers * 4) if entries[c::workers * 4]]
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
        return list(pool.map(build_experts, [f"{name}-{c}" for c in range(len(chunks))], chunks,
                             ["greedy"] * len(chunks), [{"time_budget": time_budget}] * len(chunks)))


def label_round(r: int, policy, entries, args) -> tuple[list, dict]:
    """Round ``r``'s labels: the greedy rollouts of ``policy`` on ``entries``, up to
    ``args.states`` states spread over each (and in round 0 the starts) relabelled by greedy."""
    t0 = time.perf_counter()
    out = policy.evaluate([e.task for e in entries])
    train_solved = float(out["solved"].mean())
    states = visited_states(policy, entries, args.states, spread=True, rollouts=out)
    labelled = (list(entries) if r == 0 and not args.with_data else []) + states
    rollout_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    parts = relabel(f"dagger-r{r}", labelled, args.workers, args.time_budget)
    label_s = time.perf_counter() - t0
    print(f"round {r}: policy solves {100 * train_solved:.1f} % of {len(entries)} training tasks; "
          f"{len(states)} visited states, {sum(int(p.arrays['solved'].sum()) for p in parts)} of {len(labelled)} "
          f"labelled by greedy ({sum(p.n_steps for p in parts)} pairs, rollouts {rollout_s:.0f} s, labels "
          f"{label_s:.0f} s)", flush=True)
    return parts, {"train_solved_before": train_solved, "visited_states": len(states), "labelled": len(labelled),
                   "rollout_s": rollout_s, "label_s": label_s}


def load_heldout(paths) -> list:
    """``(name, tasks, greedy's moves or None)`` of each held-out suite at ``paths``, printed."""
    heldout = []
    for path in paths:
        name, suite = load_suite(path)
        tasks = [e.task for e in suite]
        plans = [greedy(t) for t in tasks]
        heldout.append((name, tasks, [len(p.actions) if p.solved else None for p in plans]))
        print(f"{name}: greedy solves {sum(p.solved for p in plans)} of {len(plans)}", flush=True)
    return heldout


def greedy_mean_moves(heldout) -> dict:
    """Greedy's mean moves on each held-out suite of ``load_heldout``."""
    return {name: statistics.fmean(m for m in moves if m) for name, _tasks, moves in heldout}


def heldout_rows(run: str, heldout, widths) -> dict:
    """``policy_row`` of the policy in ``run`` on every held-out suite and beam width, printed."""
    suites = {name: [policy_row(tasks, run, greedy_moves, width=w) for w in widths]
              for name, tasks, greedy_moves in heldout}
    for name, rows in suites.items():
        for row in rows:
            ratio = "-" if row["moves_vs_astar"] is None else f"{row['moves_vs_astar']:.3f}"
            moves = "-" if row["mean_moves"] is None else f"{row['mean_moves']:.2f}"
            print(f"  {name:<16} {row['planner']:<14} {100 * row['success_rate']:>6.1f}% {moves:>6} "
                  f"{ratio:>6}x greedy {row['time_per_task_s']:>7.3f} s/task", flush=True)
    return suites


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    here = Path(__file__).resolve().parent
    parser.add_argument("--config", default="experiments/scale-n64.toml", help="train config (network, env)")
    parser.add_argument("--start", default=str(here / "checkpoints" / "n64"), help="run folder to start from")
    parser.add_argument("--tasks", nargs="+", default=["out/dagger/train-n64.json"],
                        help="training tasks (suites, joined)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--states", type=int, default=8, help="relabelled states per rollout and round")
    parser.add_argument("--bc-steps", type=int, default=10_000, help="BC steps per round")
    parser.add_argument("--lr", type=float, default=3e-4)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--workers", type=int, default=8, help="greedy labelling processes")
    parser.add_argument("--time-budget", type=float, default=10.0, help="greedy seconds per labelled state")
    parser.add_argument("--suites", nargs="+", default=[str(here / "suites" / "heldout-n64.json")])
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--eval-every", type=int, default=1, help="plan the held-out suites every K rounds (and last)")
    parser.add_argument("--seconds", type=float, default=0.0, help="start no round that would end past this")
    parser.add_argument("--eval-start", action="store_true", help="plan the held-out suites with --start too")
    parser.add_argument("--eval-seconds", type=float, default=120.0,
                        help="with --seconds and --eval-every > 1: time kept for the last round's plans")
    parser.add_argument("--with-data", nargs="*", default=[], metavar="DIR",
                        help="label files (*.npz) of earlier runs, cloned with this run's every round")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="config overrides of the cloning (its network is always the one it goes on from)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--runs", default="runs/dagger")
    parser.add_argument("--out", default="out/bench/dagger.json")
    args = parser.parse_args(argv)

    from train.checkpoint import Checkpointer
    from train.policy import Policy

    began = time.perf_counter()
    entries = [e for path in args.tasks for e in load_suite(path)[1]]
    heldout = load_heldout(args.suites)

    def record(rounds):
        write_record(args.out, benchmark="dagger", args=vars(args), start=start, rounds=rounds,
                     greedy_mean_moves=greedy_mean_moves(heldout))

    start = None
    if args.eval_start:
        print(f"start {args.start}:", flush=True)
        start = heldout_rows(args.start, heldout, args.widths)
    runs, saved = Path(args.runs), Path(args.runs) / "data"
    done = max((int(d.name[5:]) for d in runs.glob("round*") if Checkpointer(d).latest() is not None), default=-1)
    first = done + 1
    policy = Policy.load(args.start if first == 0 else runs / f"round{done}")
    if first:
        print(f"going on from {runs / f'round{done}'}", flush=True)
    data = [load_experts(f) for folder in args.with_data for f in sorted(Path(folder).glob("*.npz"))]
    data += [load_experts(f) for r in range(first) for f in sorted(saved.glob(f"r{r}-c*.npz"))]
    saved.mkdir(parents=True, exist_ok=True)
    rounds, evaluating = [], 0.0 if args.eval_every == 1 else args.eval_seconds
    for r in range(first, first + args.rounds):
        spent = time.perf_counter() - began
        if args.seconds and rounds and spent + spent / len(rounds) + evaluating > args.seconds:
            print(f"stopping before round {r}: {spent:.0f} s spent, --seconds {args.seconds:.0f}", flush=True)
            break
        labelled_before = sorted(saved.glob(f"r{r}-c*.npz")) if (saved / f"r{r}.done").exists() else []
        if labelled_before:  # the round was stopped after its labels: clone them again
            parts = [load_experts(f) for f in labelled_before]
            stats = {"train_solved_before": None, "visited_states": None, "labelled": None, "rollout_s": 0.0,
                     "label_s": 0.0}
            print(f"round {r}: its {len(parts)} saved label files", flush=True)
        else:
            parts, stats = label_round(r, policy, entries, args)
            for c, part in enumerate(parts):
                save_experts(part, saved / f"r{r}-c{c:03d}.npz")
            (saved / f"r{r}.done").touch()
        data += parts
        stats.update(new_pairs=sum(p.n_steps for p in parts),
                     labelled_solved=sum(int(p.arrays["solved"].sum()) for p in parts))
        run = Path(args.runs) / f"round{r}"
        # the network is the one of the policy the round goes on from, whatever --config says
        config = dataclasses.replace(bc_config(args.config, run, args.bc_steps, args.batch_size, args.lr, args.set),
                                     network=policy.config.network)
        result = clone(config, data, run, args.seed + r, start=policy.params)
        policy = Policy.load(run)
        result.update(round=r, **stats)
        print(f"  BC {result['train_s']:.0f} s on {result['pairs']} pairs: loss {result['final_bc_loss']:.3f}, "
              f"accuracy {result['final_bc_accuracy']:.3f}", flush=True)
        if (r + 1) % args.eval_every == 0 or r == first + args.rounds - 1:
            result["suites"] = heldout_rows(str(run), heldout, args.widths)
        rounds.append(result)
        record(rounds)
    if rounds and "suites" not in rounds[-1]:
        rounds[-1]["suites"] = heldout_rows(rounds[-1]["run"], heldout, args.widths)
        record(rounds)
    return 0


if __name__ == "__main__":
    sys.exit(main())
