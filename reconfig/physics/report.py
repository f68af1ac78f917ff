"""The physics validation report, ``reconfig-validation/1`` (``reconfig validate --json``;
docs/physics.md): the back end, the tolerances judged against, and per task whether it passed
and one entry per plan move (``move``, ``action``, ``executable``, ``passed``, ``reason``, and
for simulated moves ``samples``, ``stretches`` and the worst ``max_error``, ``rms_error``,
``torque_ratio``, ``penetration``, ``clearance``)."""

from __future__ import annotations

import os

from reconfig.arm.motion import Motion
from reconfig.core.io import FormatError, read_json, write_json_atomic
from reconfig.physics import verdict
from reconfig.physics.batch import Trajectory
from reconfig.physics.validate import move_reports

REPORT_FORMAT = "reconfig-validation/1"


def task_report(name: str, motion: Motion, trajectories: list[Trajectory], results: list[verdict.Verdict]) -> dict:
    """One task's entry: the motion's moves, each judged by the arm (executable) and physics."""
    physics = {r["move"]: r for r in move_reports(trajectories, results)}
    moves = []
    for r in motion.report:
        entry = {"move": r["move"], "action": r.get("action"), "executable": bool(r["executable"])}
        if not r["executable"]:
            entry.update(passed=False, reason=f"not executable by the arm: {r['reason']}")
        else:
            entry.update(physics.get(r["move"], {"passed": True, "reason": None}))
        moves.append(entry)
    return {"task": name, "passed": all(m["passed"] for m in moves), "moves": moves}


def validation_report(backend: str, tasks: list[dict]) -> dict:
    """The whole report of ``task_report`` entries validated on ``backend``."""
    return {
        "format": REPORT_FORMAT, "backend": backend,
        "tolerances": {"tracking_rad": verdict.TRACKING_TOL, "joint_rad": verdict.JOINT_TOL,
                       "torque_ratio": verdict.TORQUE_TOL, "penetration": verdict.PENETRATION_TOL},
        "tasks": tasks,
    }


def save_report(report: dict, path: str | os.PathLike) -> None:
    """Write a report atomically."""
    write_json_atomic(path, report)


def load_report(path: str | os.PathLike) -> dict:
    """Read a report; FormatError names the file and the first missing or wrong field."""
    report = read_json(path)
    if not isinstance(report, dict) or report.get("format") != REPORT_FORMAT:
        got = report.get("format") if isinstance(report, dict) else type(report).__name__
        raise FormatError(f"{path}: format: expected {REPORT_FORMAT!r}, got {got!r}")
    tasks = report.get("tasks")
    if not isinstance(tasks, list):
        raise FormatError(f"{path}: tasks: expected a list")
    for t, task in enumerate(tasks):
        moves = task.get("moves") if isinstance(task, dict) else None
        if not isinstance(moves, list) or not isinstance(task.get("passed"), bool):
            raise FormatError(f"{path}: tasks[{t}]: expected 'passed' and a list 'moves'")
        for m, move in enumerate(moves):
            if not isinstance(move, dict) or not isinstance(move.get("move"), int) or not isinstance(move.get("passed"), bool):
                raise FormatError(f"{path}: tasks[{t}].moves[{m}]: expected integer 'move' and boolean 'passed'")
    return report


def task_moves(report: dict, index: int = 0) -> list[dict]:
    """The per-move entries of task ``index`` of a loaded report; FormatError if it has none."""
    tasks = report["tasks"]
    if not 0 <= index < len(tasks):
        raise FormatError(f"validation report: no task {index} (it has {len(tasks)})")
    return tasks[index]["moves"]
