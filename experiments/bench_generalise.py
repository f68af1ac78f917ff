"""A policy on module counts it was not trained for (the attention network has the same weights
for any N): generated scramble suites at N = 12 and 20 (seeds 50000+, depth N, catalogue types),
planned greedy and with beam search next to A* and the greedy planner (experiments/bench_beam.py).

    python experiments/bench_generalise.py --checkpoint experiments/checkpoints/n8 [--n 12 20]
        [--count 16] [--widths 1 16] [--astar 20000] [--out out/bench/generalise.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_beam import bench_suite, print_suite  # noqa: E402
from benchlib import git_commit  # noqa: E402

from reconfig.core import generate  # noqa: E402
from reconfig.core.io import write_json_atomic  # noqa: E402
from reconfig.core.task import save_suite  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True, help="policy run or shipped checkpoint directory")
    parser.add_argument("--n", type=int, nargs="+", default=[12, 20])
    parser.add_argument("--count", type=int, default=16)
    parser.add_argument("--widths", type=int, nargs="+", default=[1, 16])
    parser.add_argument("--astar", type=int, default=20000)
    parser.add_argument("--out", default="out/bench/generalise.json")
    args = parser.parse_args(argv)
    import jax

    folder = Path(args.out).parent
    results = []
    for n in args.n:
        path = folder / f"generalise-n{n}.json"
        if not path.exists():
            entries = generate.make_suite("scramble", n, args.count, 50_000 + 1000 * n, depth=n)
            save_suite(path.stem, entries, path, generator=dict(kind="scramble", n_modules=n, count=args.count,
                                                                seed=50_000 + 1000 * n, depth=n))
        results.append(bench_suite(str(path), args.checkpoint, args.widths, 0, args.astar))
        print_suite(results[-1])
    write_json_atomic(args.out, {"device": str(jax.devices()[0]), "commit": git_commit(),
                                 "command": " ".join(sys.argv), "suites": results})
    print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
