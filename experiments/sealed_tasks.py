"""Training tasks whose start seals a goal cell: the goal cell is empty and all six of its sides
are taken, so by R7 only a module on one of its sides can enter it, emptying that side: filling
it takes a neighbour moved out and back, or in and replaced (heldout-n64's
``scramble-n64-f32-s41103`` is one; the N = 64 policy never learned to open such a cell).

    python experiments/sealed_tasks.py --out out/dagger/train-n64-sealed.json [--count 100]
        [--modules 64] [--bounds 12] [--depths 16 32 64] [--independent] [--seed 700000]
        [--max-tries 20000] [--workers 1]

Scrambles of the given depths (and independent pairs with ``--independent``) are generated with
seeds from ``--seed`` on, round-robin over the kinds, and a task is kept when its start has at
least one sealed goal cell; the first ``--count`` kept form the suite (``reconfig-suite/1``, its
generator record naming the seeds tried), the same whatever ``--workers`` (processes that generate
blocks of seeds; about 2 tasks a second each at N = 64). Prints how often starts are sealed per kind.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from reconfig.core import generate, lattice  # noqa: E402
from reconfig.core.task import Task, save_suite  # noqa: E402


def sealed_goal_cells(task: Task) -> list[tuple[int, int, int]]:
    """The goal cells of ``task`` that its start leaves empty with every face neighbour taken."""
    occupied = {tuple(int(v) for v in p) for p in task.positions}
    faces = [tuple(int(v) for v in d) for d in lattice.FACE_NORMALS]
    out = []
    for entry in task.goal:
        cell = tuple(entry.pos)
        if cell in occupied:
            continue
        if all((cell[0] + d[0], cell[1] + d[1], cell[2] + d[2]) in occupied for d in faces):
            out.append(cell)
    return out


def _block(kinds, first: int, seeds: range, modules: int, bounds: int) -> list:
    """``(seed, kind, entry or None)`` for ``seeds``: the entry when its start seals a goal cell."""
    out = []
    for seed in seeds:
        kind, depth = kinds[(seed - first) % len(kinds)]
        entry = generate.make_suite(kind, modules, 1, seed, depth=depth, bounds=bounds)[0]
        out.append((seed, (kind, depth), entry if sealed_goal_cells(entry.task) else None))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--modules", type=int, default=64)
    ap.add_argument("--bounds", type=int, default=12)
    ap.add_argument("--depths", type=int, nargs="+", default=[16, 32, 64])
    ap.add_argument("--independent", action="store_true", help="independent start/goal pairs as one more kind")
    ap.add_argument("--seed", type=int, default=700_000)
    ap.add_argument("--max-tries", type=int, default=20_000)
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    if args.count < 1:
        ap.error("--count must be >= 1")
    kinds = [("scramble", d) for d in args.depths] + ([("independent", 0)] if args.independent else [])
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
