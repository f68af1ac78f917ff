"""Log-log figures of each layer's cost against the module count N (issue 15), drawn from the
JSON the layer's benchmark wrote: training from ``bench_train.py --preset scale-cpu``, the arm
and physics from ``bench_scaling_arm.py``. ``bench_scaling_n.py --plot-train / --plot-arm``
call them (that script draws the env and the planners itself)."""

from __future__ import annotations

import json
from pathlib import Path


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def module_axes(ax, ns, xlabel: str = "modules N") -> None:
    """Log-log axes ticked at the module counts ``ns``, with a grid and a legend."""
    import matplotlib.ticker

    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_xticks(ns, [str(n) for n in ns])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


def save(fig, path) -> None:
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def _rows(paths) -> list[dict]:
    rows = []
    for p in paths:
        if not Path(p).is_file():
            raise FileNotFoundError(f"{p}: no such benchmark JSON")
        rows += json.loads(Path(p).read_text())["rows"]
    return rows


def training_head(row: dict) -> str:
    """The policy head a ``bench_train.py`` row trained (its ``network.head`` override)."""
    for override in row.get("overrides", []):
        key, _, value = override.partition("=")
        if key == "network.head":
            return value.strip('"')
    return "default"


def plot_training(paths, path) -> None:
    """Seconds per training update and its memory (XLA scratch, peak RSS) against N, one line
    per policy head, from ``bench_train.py`` JSONs (rows that ran)."""
    rows = sorted((r for r in _rows(paths) if r.get("status") == "ok"), key=lambda r: r["n_modules"])
    if not rows:
        raise ValueError(f"{', '.join(map(str, paths))}: no training row ran")
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    for k, head in enumerate(sorted({training_head(r) for r in rows})):
        sel = [r for r in rows if training_head(r) == head]
        ns, color = [r["n_modules"] for r in sel], f"C{k}"
        ax1.plot(ns, [r["run_s"] / r["updates"] for r in sel], "o-", color=color, label=f"{head} head")
        ax2.plot(ns, [r["temp_mb"] for r in sel], "o-", color=color, label=f"{head}: XLA scratch")
        ax2.plot(ns, [r["max_rss_mb"] for r in sel], "s--", color=color, label=f"{head}: peak RSS")
    envs = sorted({r["num_envs"] for r in rows})
    ax1.set(ylabel="seconds per update", title=f"PPO update, {'/'.join(map(str, envs))} envs (this CPU)")
    ax2.set(ylabel="MB", title="memory of the update")
    ns = sorted({r["n_modules"] for r in rows})
    for ax in (ax1, ax2):
        module_axes(ax, ns)
    save(fig, path)


def plot_arm(paths, path) -> None:
    """The walking arm's time per move and C MuJoCo's validation speed against N, from
    ``bench_scaling_arm.py`` JSONs (one point per suite row)."""
    rows = sorted((r for r in _rows(paths) if r.get("moves")), key=lambda r: r["n"])
    if not rows:
        raise ValueError(f"{', '.join(map(str, paths))}: no suite row with moves")
    plt = pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6))
    timed = [r for r in rows if r.get("arm_s_per_attempted_move")]
    ax1.plot([r["n"] for r in timed], [r["arm_s_per_attempted_move"] for r in timed], "o-",
             label="arm: handling s per attempted move")
    planned = [r for r in rows if r.get("planning_s_per_executed_move")]
    ax1.plot([r["n"] for r in planned], [r["planning_s_per_executed_move"] for r in planned], "s--",
             label="arm: planning s per executed move")
    validated = [r for r in rows if r.get("validation_steps_per_s")]
    ax2.plot([r["n"] for r in validated], [r["validation_steps_per_s"] for r in validated], "o-",
             label="C MuJoCo validation steps / s")
    ax2.plot([r["n"] for r in rows], [r["mj_geoms"] for r in rows], "s--", label="MuJoCo geoms (N structure slots)")
    ax1.set(ylabel="seconds", title="arm handling (this CPU)")
    ax2.set(ylabel="per second / count", title="physics validation")
    ns = sorted({r["n"] for r in rows})
    for ax in (ax1, ax2):
        module_axes(ax, ns)
    save(fig, path)
