"""Success and moves / optimal against beam width, the policy's beam search next to the greedy
planner and A*, one column per suite, from the JSON of experiments/bench_beam.py or
experiments/bench_policies.py.

    python experiments/fig_beam.py [--json out/bench/beam.json ...] [--suites NAME ...]
        [--out docs/figures/beam.png]

Width 1 is the policy's greedy rollout. Moves / optimal is the mean over the tasks both the
planner and A* solved (A* is 1 by definition); where A* did not solve every task of a suite (N =
32: it runs out of budget) the lower panel is moves / assignment lower bound instead (mean over
the tasks each planner solved; the optimum lies between the bound and every plan). Beams ranked by a
learned cost-to-go are left out; beams at another temperature (``bench_policies.py
--temperatures``) or without refill (``--no-refill``) are lines of their own. ``--suites`` picks suites by name, in that order (a suite measured in
several files gets the rows of all; a planner measured twice, the last one read).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

_BASELINES = {"A*": ("k", "--"), "greedy planner": ("r", ":")}


def _suites(paths, names) -> list[tuple[dict, str]]:
    """Each suite of the files with the rows of every file that measured it (a planner measured
    in several: its last row)."""
    out = {}
    for path in paths:
        record = json.loads(Path(path).read_text())
        for s in record["suites"]:
            if s["suite"] in out:
                rows = {r["planner"]: r for r in out[s["suite"]][0]["rows"] + s["rows"]}
                s = {**s, "rows": list(rows.values())}
            out[s["suite"]] = (s, record.get("device", ""))
    if names:
        missing = [n for n in names if n not in out]
        if missing:
            raise SystemExit(f"--suites: {', '.join(missing)} not in {', '.join(map(str, paths))}")
        return [out[n] for n in names]
    return list(out.values())


def _beam_lines(suite: dict) -> dict[tuple[float, bool], list[dict]]:
    """The beams of log-probability ranking by (temperature, refill), each with the greedy rollout
    as width 1, sorted by width."""
    rows = [r for r in suite["rows"] if r.get("width") and not r.get("samples") and r.get("rank", "logp") == "logp"]
    greedy = [r for r in rows if r["width"] == 1]
    lines: dict[tuple[float, bool], list[dict]] = {}
    for r in rows:
        if r["width"] > 1:
            lines.setdefault((r.get("temperature", 1.0), r.get("refill", True)), list(greedy)).append(r)
    return {k: sorted(v, key=lambda r: r["width"]) for k, v in sorted(lines.items(), key=lambda kv: (not kv[0][1],
                                                                                                     kv[0][0]))}


def _label(temperature: float, refill: bool) -> str:
    notes = [n for n in (temperature != 1 and f"T {temperature:g}", not refill and "no refill") if n]
    return "policy beam" + (f" ({', '.join(notes)})" if notes else " (1 = greedy rollout)")


def _quality(row: dict, vs_optimal: bool):
    if vs_optimal:
        return row["moves_vs_astar"]
    return None if row.get("gap_vs_lower") is None else 1 + row["gap_vs_lower"]


def plot(paths, out: str, names=None) -> None:
    suites = _suites(paths, names)
    fig, axes = plt.subplots(2, len(suites), figsize=(3.6 * len(suites), 6), squeeze=False, sharex=True)
    for col, (suite, _device) in enumerate(suites):
        vs_optimal = any(r["planner"] == "A*" and r["success_rate"] == 1 for r in suite["rows"])
        top, bottom = axes[0, col], axes[1, col]
        for line, ((temperature, refill), beams) in enumerate(_beam_lines(suite).items()):
            style = "o-" if refill else "s--"
            color, label = f"C{line}", _label(temperature, refill)
            top.plot([r["width"] for r in beams], [100 * r["success_rate"] for r in beams], style, color=color,
                     label=label)
            points = [(r["width"], _quality(r, vs_optimal)) for r in beams if _quality(r, vs_optimal) is not None]
            if points:
                bottom.plot(*zip(*points), style, color=color, label=label)
        for r in suite["rows"]:
            if r["planner"] in _BASELINES or r.get("samples"):
                color, line = _BASELINES.get(r["planner"], ("m", "-."))
                top.axhline(100 * r["success_rate"], linestyle=line, color=color, label=r["planner"])
                if _quality(r, vs_optimal) is not None:
                    bottom.axhline(_quality(r, vs_optimal), linestyle=line, color=color, label=r["planner"])
        top.set_title(f"{suite['suite']} (N = {suite['n_modules']})", fontsize=9)
        top.set_xscale("log", base=2)
        top.set_ylabel("solved (%)")
        bottom.set_ylabel("moves / optimal" if vs_optimal else "moves / lower bound")
        bottom.set_xlabel("beam width")
        top.grid(alpha=0.3)
        bottom.grid(alpha=0.3)
        bottom.legend(fontsize=6)
    device = suites[0][1] if suites else ""
    fig.suptitle("Policy beam search vs greedy planner and A*" + (f" ({device})" if device else ""), fontsize=10)
    fig.tight_layout()
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", nargs="+", default=["out/bench/beam.json"],
                        help="experiments/bench_beam.py or bench_policies.py outputs")
    parser.add_argument("--suites", nargs="+", default=None, help="suite names to plot, in order (default: all)")
    parser.add_argument("--out", default="docs/figures/beam.png")
    args = parser.parse_args(argv)
    plot(args.json, args.out, args.suites)
    return 0


if __name__ == "__main__":
    sys.exit(main())
