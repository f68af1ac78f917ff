"""The held-out results of a run, ``heldout.json`` in its run directory (``reconfig train`` with
``env.heldout``; docs/training.md): ``format`` (``reconfig-heldout/1``), ``suite`` (the suite
path) and ``train.evaluate.summary`` of the trained policy's greedy rollouts on it: ``tasks``,
``success_rate``, ``mean_moves`` (null when no task was solved: JSON has no NaN) and, where the suite has reference plans, ``reference_tasks``,
``mean_reference_moves``, ``mean_policy_moves_on_those`` and ``gap``."""

from __future__ import annotations

import math
from pathlib import Path

from reconfig.core.io import FormatError, read_json, write_json_atomic

HELDOUT_FORMAT = "reconfig-heldout/1"
HELDOUT_FILE = "heldout.json"


def save_heldout(run_dir: str | Path, suite: str, summary: dict) -> Path:
    """Write ``heldout.json`` of ``run_dir`` atomically; returns its path."""
    path = Path(run_dir) / HELDOUT_FILE
    finite = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in summary.items()}
    write_json_atomic(path, {"format": HELDOUT_FORMAT, "suite": str(suite), **finite})
    return path


def load_heldout(run_dir: str | Path) -> dict | None:
    """The held-out results of ``run_dir``, or None when it has none; FormatError names the
    file and field. Files written before ``format`` was added (no ``format`` key) are read too."""
    path = Path(run_dir) / HELDOUT_FILE
    if not path.exists():
        return None
    data = read_json(path)
    if not isinstance(data, dict):
        raise FormatError(f"{path}: expected an object")
    if data.get("format", HELDOUT_FORMAT) != HELDOUT_FORMAT:
        raise FormatError(f"{path}: format: expected {HELDOUT_FORMAT!r}, got {data['format']!r}")
    if not isinstance(data.get("suite"), str):
        raise FormatError(f"{path}: suite: expected the suite's path")
    tasks, rate, moves = (data.get(k) for k in ("tasks", "success_rate", "mean_moves"))
    if isinstance(tasks, bool) or not isinstance(tasks, int) or tasks < 0:
        raise FormatError(f"{path}: tasks: expected a count, got {tasks!r}")
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 0 <= rate <= 1:
        raise FormatError(f"{path}: success_rate: expected a number in 0..1, got {rate!r}")
    if moves is not None and (isinstance(moves, bool) or not isinstance(moves, (int, float))):
        raise FormatError(f"{path}: mean_moves: expected a number or null, got {moves!r}")
    return data
