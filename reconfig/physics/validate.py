"""Physics validation of arm trajectories: a ``batch.Batch`` simulated with the one model of
``reconfig.physics.mjmodel`` on C MuJoCo (``validate_cpu``) or MJX (``validate_mjx``), judged
by ``reconfig.physics.verdict``; ``move_reports`` sums the verdicts up per plan move.
"""

from __future__ import annotations

from reconfig.physics import mjmodel
from reconfig.physics.batch import Batch, Trajectory
from reconfig.physics.verdict import Verdict

BACKENDS = ("cpu", "mjx")


def validate(batch: Batch, backend: str = "cpu", **options) -> list[Verdict]:
    """Simulate and judge every trajectory of ``batch`` on ``backend`` ("cpu" or "mjx")."""
    if backend == "cpu":
        from reconfig.physics import validate_cpu

        return validate_cpu.validate(batch, **options)
    if backend == "mjx":
        from reconfig.physics import validate_mjx

        return validate_mjx.validate(batch, **options)
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def move_reports(trajectories: list[Trajectory], results: list[Verdict]) -> list[dict]:
    """Per plan move (label ``move`` >= 0): passed, the first failing stretch's reason and
    sample range, and the worst numbers over its stretches."""
    moves: dict[int, dict] = {}
    for t, v in zip(trajectories, results):
        move = t.label.get("move", -1)
        if move < 0:
            continue
        r = moves.setdefault(move, {
            "move": move, "passed": True, "reason": None, "samples": None, "stretches": 0,
            "max_error": 0.0, "rms_error": 0.0, "torque_ratio": 0.0, "penetration": 0.0,
            "clearance": mjmodel.ENVELOPE,
        })
        r["stretches"] += 1
        for key in ("max_error", "rms_error", "torque_ratio", "penetration"):
            r[key] = max(r[key], getattr(v, key))
        r["clearance"] = min(r["clearance"], v.clearance)
        if not v.passed and r["passed"]:
            r.update(passed=False, reason=v.reason, samples=[t.label.get("start"), t.label.get("stop")])
    return [moves[m] for m in sorted(moves)]
