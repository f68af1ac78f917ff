"""Training tasks whose start seals a goal cell: the goal cell is empty and all six of its sides
are taken, so by R7 only a module on one of its sides can enter it, emptying that side: filling
it takes a neighbour moved out and back, or in and replaced (heldout-n64's
``scramble-n64-f32-s41103`` is one; the N = 64 policy never learned to open such a cell).

    python experiments/sealed_tasks.py --out out/dagger/train-n64-sealed.json [--count 100]
        [--modules 64] [--bounds 12] [--depths 16 32 64] [--independent] [--endgame DEPTH ...]
        [--seed 700000] [--max-tries 20000] [--workers 1]

Scrambles of the given depths (``--depths``; none with ``--depths`` left empty), independent pairs
(``--independent``) and end games (``--endgame``, ``endgame_task``) are generated with seeds from
``--seed`` on, round-robin over the kinds, and a task is kept when its start has at least one
sealed goal cell; the first ``--count`` kept form the suite (``reconfig-suite/1``, its generator
record naming the seeds tried), the same whatever ``--workers`` (processes that generate blocks of
seeds; about 2 tasks a second each at N = 64). Prints how often starts are sealed per kind: a
scramble's start rarely seals a cell whose sides are all placed (4 of 1,828 at N = 64), which is
the end game the policy missed, so ``--endgame`` builds such starts on purpose.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconfig.core import generate, lattice, rules  # noqa: E402
from reconfig.core.successors import MoveModel  # noqa: E402
from reconfig.core.task import SuiteEntry, Task, parse_task, save_suite  # noqa: E402

FACES = [tuple(int(v) for v in d) for d in lattice.FACE_NORMALS]
#: Moves out of a side module, and then moves away of the cell's module, tried per side (at random).
TRIES = 6


def sealed_goal_cells(task: Task) -> list[tuple[int, int, int]]:
    """The goal cells of ``task`` that its start leaves empty with every face neighbour taken."""
    occupied = {tuple(int(v) for v in p) for p in task.positions}
    return [tuple(e.pos) for e in task.goal if _sealed(tuple(e.pos), occupied)]


def _sealed(cell, occupied) -> bool:
    return cell not in occupied and all(_add(cell, d) in occupied for d in FACES)


def _add(cell, d):
    return cell[0] + d[0], cell[1] + d[1], cell[2] + d[2]


def _moves_of(model: MoveModel, state: rules.State, module: int) -> list:
    """The legal actions of ``module`` in ``state``, in the move generator's sorted order."""
    cells = tuple(model.encode(p) for p in state.positions)
    return sorted(a for a in model.legal_actions(cells, tuple(int(q) for q in state.rotations)) if a[0] == module)


def endgame_task(seed: int, n_modules: int, depth: int, bounds: int) -> SuiteEntry | None:
    """An end game that needs a placed module moved out and back: from a random goal, a module
    on a goal cell whose six sides are taken, none by a module of its type, leaves it (a side
    module moves out, the module moves away, the side moves back), then the deepest prefix of a
    random walk of ``depth`` moves that keeps the cell sealed. ``reference_plan`` undoes it all.
    None when no such cell and moves exist in the goal of ``seed``."""
    rng = np.random.default_rng([seed, 3])
    goal = generate.random_goal_task(seed, n_modules, bounds=bounds)
    model, start = MoveModel(goal), rules.State.of(goal)
    at = {tuple(int(v) for v in p): m for m, p in enumerate(goal.positions)}
    for m in rng.permutation(np.arange(1, n_modules)):
        cell = tuple(int(v) for v in goal.positions[m])
        sides = [at.get(_add(cell, d)) for d in FACES]
        if None in sides or any(s and goal.module_types[s] == goal.module_types[m] for s in sides):
            continue
        for side in rng.permutation([s for s in sides if s]):
            opened = _opened(goal, model, start, int(m), int(side), rng)
            if opened is not None:
                return _scrambled(goal, opened, cell, depth, rng, seed)
    return None


def _opened(goal: Task, model: MoveModel, start: rules.State, m: int, side: int, rng) -> list | None:
    """``(action, inverse)`` of three legal moves: ``side`` out, ``m`` away (not into ``side``'s
    cell), ``side`` back to its pose; None if none of ``TRIES`` random outs and aways allows it."""
    home = start.positions[side], start.rotations[side]
    for out in _sample(_moves_of(model, start, side), rng):
        opened = rules.apply(goal, start, out)
        for away in _sample(_moves_of(model, opened, m), rng):
            moved = rules.apply(goal, opened, away)
            if np.array_equal(moved.positions[m], home[0]):
                continue
            for back in _moves_of(model, moved, side):
                closed = rules.apply(goal, moved, back)
                if np.array_equal(closed.positions[side], home[0]) and closed.rotations[side] == home[1]:
                    return [(out, rules.inverse_action(goal, start, out)),
                            (away, rules.inverse_action(goal, opened, away)),
                            (back, rules.inverse_action(goal, moved, back))]
    return None


def _sample(actions: list, rng) -> list:
    return [actions[k] for k in rng.permutation(len(actions))[:TRIES]]


def _scrambled(goal: Task, walk: list, cell, depth: int, rng, seed: int) -> SuiteEntry:
    state = rules.replay(goal, [a for a, _ in walk])[-1]
    _, more = generate.random_walk(goal.with_state(state.positions, state.rotations), depth, rng)
    states = rules.replay(goal.with_state(state.positions, state.rotations), [a for a, _ in more])
    keep = max(k for k, s in enumerate(states) if _sealed(cell, {tuple(int(v) for v in p) for p in s.positions}))
    walk = walk + more[:keep]
    end = states[keep]
    task = dataclasses.replace(goal.with_state(end.positions, end.rotations),
                               name=f"endgame-n{goal.n_modules}-f{depth}-s{seed}")
    return SuiteEntry(parse_task(task.to_dict()), len(walk), tuple(inv for _a, inv in reversed(walk)))


def _block(kinds, first: int, seeds: range, modules: int, bounds: int) -> list:
    """``(seed, kind, entry or None)`` for ``seeds``: the entry when its start seals a goal cell."""
    out = []
    for seed in seeds:
        kind, depth = kinds[(seed - first) % len(kinds)]
        if kind == "endgame":
            entry = endgame_task(seed, modules, depth, bounds)
        else:
            entry = generate.make_suite(kind, modules, 1, seed, depth=depth, bounds=bounds)[0]
        out.append((seed, (kind, depth), entry if entry is not None and sealed_goal_cells(entry.task) else None))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--modules", type=int, default=64)
    ap.add_argument("--bounds", type=int, default=12)
    ap.add_argument("--depths", type=int, nargs="*", default=[16, 32, 64])
    ap.add_argument("--independent", action="store_true", help="independent start/goal pairs as one more kind")
    ap.add_argument("--endgame", type=int, nargs="*", default=[], metavar="DEPTH",
                    help="end games (endgame_task) with these random-walk depths after the cell is sealed")
    ap.add_argument("--seed", type=int, default=700_000)
    ap.add_argument("--max-tries", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    if args.count < 1:
        ap.error("--count must be >= 1")
    kinds = ([("scramble", d) for d in args.depths] + ([("independent", 0)] if args.independent else [])
             + [("endgame", d) for d in args.endgame])
    if not kinds:
        ap.error("no kind of task: give --depths, --independent or --endgame")
    tried = dict.fromkeys(kinds, 0)
    kept_by_kind = dict.fromkeys(kinds, 0)
    entries, t0, next_seed, block, shown = [], time.perf_counter(), args.seed, 8 * args.workers, 0.0
    last = args.seed + args.max_tries
    with ProcessPoolExecutor(args.workers) as pool:
        while len(entries) < args.count and next_seed < last:
            ranges = [range(s, min(s + 8, last)) for s in range(next_seed, min(next_seed + block, last), 8)]
            for part in pool.map(_block, *zip(*[(kinds, args.seed, r, args.modules, args.bounds) for r in ranges])):
                for _seed, kind, entry in part:
                    if len(entries) >= args.count:
                        break
                    tried[kind] += 1
                    if entry is not None:
                        entries.append(entry)
                        kept_by_kind[kind] += 1
            next_seed = ranges[-1].stop
            done, spent = sum(tried.values()), time.perf_counter() - t0
            if spent - shown >= 10:
                shown = spent
                print(f"  tried {done}, kept {len(entries)}/{args.count}, {done / spent:.1f} tasks/s", flush=True)
    for kind in kinds:
        share = kept_by_kind[kind] / max(tried[kind], 1)
        print(f"{kind[0]:>11} depth {kind[1]:>3}: {kept_by_kind[kind]:4d} sealed of {tried[kind]:5d} ({100 * share:.1f} %)")
    if len(entries) < args.count:
        print(f"only {len(entries)} of {args.count} sealed starts within --max-tries {args.max_tries}", file=sys.stderr)
    if not entries:
        return 1
    spec = dict(n_modules=args.modules, bounds=args.bounds, filter="sealed goal cell at the start",
                seeds=[args.seed, args.seed + sum(tried.values()) - 1], kinds=[dict(kind=k, depth=d) for k, d in kinds])
    save_suite(Path(args.out).stem, entries, args.out, generator=spec)
    print(f"wrote {args.out}: {len(entries)} tasks in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
