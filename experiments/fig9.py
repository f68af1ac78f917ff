"""Fig. 9: per-step reward of a trained policy on a configuration it was trained on and on two
unseen ones, until each is solved (the reward rises to about 0 at the goal).

    python experiments/fig9.py --checkpoint runs/demo
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from reconfig.core.io import write_json_atomic
from reconfig.core.task import load_suite
from train.policy import Policy


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True, help="training run directory")
    parser.add_argument("--trained", default=None, help="suite of the trained task (default: the run's env.suite)")
    parser.add_argument("--unseen", default=None, help="suite of unseen tasks (default: the run's env.heldout)")
    parser.add_argument("--out", default=None, help="PNG path (default out/fig9.png); JSON next to it")
    args = parser.parse_args(argv)
    policy = Policy.load(args.checkpoint)
    config = policy.config
    _, trained = load_suite(args.trained or config.env.suite)
    _, unseen = load_suite(args.unseen or config.env.heldout)
    # the first trained task, and the first two unseen tasks the policy solves (or the first two)
    solved = np.flatnonzero(policy.evaluate(unseen)["solved"])
    picks = [unseen[i] for i in (list(solved[:2]) if len(solved) >= 2 else [0, 1])]
    entries = [trained[0], *picks]
    labels = ["Trained", "Test1", "Test2"]
    result = policy.evaluate(entries)
    curves = []
    print(f"{'task':<8} {'name':<28} {'solved':>6} {'moves':>5}  per-step reward")
    for m, (label, entry) in enumerate(zip(labels, entries)):
        moves = int(result["moves"][m])
        rewards = result["rewards"][m][:moves].tolist()
        curves.append({"label": label, "task": entry.task.name, "solved": bool(result["solved"][m]),
                       "moves": moves, "rewards": rewards})
        print(f"{label:<8} {entry.task.name:<28} {str(bool(result['solved'][m])):>6} {moves:>5}  "
              + " ".join(f"{r:.3f}" for r in rewards))
    out = Path(args.out or "out/fig9.png")
    write_json_atomic(out.with_suffix(".json"), {"checkpoint": args.checkpoint, "curves": curves})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for c in curves:
        ax.plot(np.arange(1, c["moves"] + 1), c["rewards"], marker="o", label=f"{c['label']} ({c['task']})")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set_xlabel("step")
    ax.set_ylabel("reward")
    ax.set_title("Fig. 9 reproduction: per-step reward of the trained policy")
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
