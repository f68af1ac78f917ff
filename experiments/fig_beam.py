"""Success and moves / optimal against beam width, the policy's beam search next to the greedy
planner and A*, one column per suite, from the JSON of experiments/bench_beam.py.

    python experiments/fig_beam.py [--json out/bench/beam.json ...] [--out docs/figures/beam.png]

Width 1 is the policy's greedy rollout. Moves / optimal is the mean over the tasks both the
planner and A* solved (A* is 1 by definition); suites where A* ran out of budget on every task
have no such panel.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def _suites(paths) -> list[tuple[dict, str]]:
    out = []
    for path in paths:
        record = json.loads(Path(path).read_text())
        out += [(s, record.get("device", "")) for s in record["suites"]]
    return out


def plot(paths, out: str) -> None:
    suites = _suites(paths)
    fig, axes = plt.subplots(2, len(suites), figsize=(3.6 * len(suites), 6), squeeze=False, sharex=True)
    for col, (suite, _device) in enumerate(suites):
        beams = sorted((r for r in suite["rows"] if r.get("width") and not r.get("samples")), key=lambda r: r["width"])
        widths = [r["width"] for r in beams]
        top, bottom = axes[0, col], axes[1, col]
        top.plot(widths, [100 * r["success_rate"] for r in beams], "o-", label="policy beam (1 = greedy rollout)")
        ratios = [(r["width"], r["moves_vs_astar"]) for r in beams if r["moves_vs_astar"] is not None]
        if ratios:
            bottom.plot(*zip(*ratios), "o-", label="policy beam")
        for r in suite["rows"]:
            if r["planner"] in ("A*", "greedy planner") or r.get("samples"):
                style = {"A*": "k--", "greedy planner": "r:"}.get(r["planner"], "g-.")
                top.axhline(100 * r["success_rate"], linestyle=style[1:], color=style[0], label=r["planner"])
                if r["moves_vs_astar"] is not None:
                    bottom.axhline(r["moves_vs_astar"], linestyle=style[1:], color=style[0], label=r["planner"])
        top.set_title(f"{suite['suite']} (N = {suite['n_modules']})", fontsize=9)
        top.set_xscale("log", base=2)
        top.set_ylabel("solved (%)")
        bottom.set_ylabel("moves / optimal")
        bottom.set_xlabel("beam width")
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
        if col == 0:
            top.legend(fontsize=7)
            bottom.legend(fontsize=7)
    device = suites[0][1] if suites else ""
    fig.suptitle("Policy beam search vs greedy planner and A*" + (f" ({device})" if device else ""), fontsize=10)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", nargs="+", default=["out/bench/beam.json"], help="experiments/bench_beam.py outputs")
    parser.add_argument("--out", default="docs/figures/beam.png")
    args = parser.parse_args(argv)
    plot(args.json, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
