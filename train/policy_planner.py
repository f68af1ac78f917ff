"""Plan with a trained policy (``train.policy.Policy``): greedy rollout, beam search or best-of-K
sampling (``train.beam``) of a run's network on one task; the shipped checkpoints of
``experiments/checkpoints/nN/`` when no checkpoint is named."""

from __future__ import annotations

from pathlib import Path

from reconfig.core.io import FormatError
from reconfig.core.task import Plan, Task
from train.policy import loaded
from train.shipped import SHIPPED_POLICIES, shipped_policy


def shipped_checkpoint(n_modules: int) -> Path:
    """The shipped checkpoint for ``n_modules`` modules; FormatError naming those that exist."""
    folder = shipped_policy(n_modules)
    if folder is not None:
        return folder
    have = sorted(p.name for p in SHIPPED_POLICIES.glob("n*") if (p / "config.json").is_file())
    raise FormatError(f"no shipped policy for {n_modules} modules in {SHIPPED_POLICIES} (there are: "
                      f"{', '.join(have) or 'none'}); name one with --checkpoint DIR")


def plan_with_policy(task: Task, checkpoint_dir: str | Path | None = None, max_steps: int | None = None,
                     cost_checkpoint: str | Path | None = None, **options) -> Plan:
    """``Policy.plan`` of the run ``checkpoint_dir`` (None: the shipped checkpoint for the task's N);
    ``cost_checkpoint`` is the cost-to-go of ``rank="cost"`` or ``"logp+cost"``."""
    checkpoint_dir = shipped_checkpoint(task.n_modules) if checkpoint_dir is None else checkpoint_dir
    return loaded(checkpoint_dir).plan(task, max_steps, cost_checkpoint=cost_checkpoint, **options)
