"""Expert datasets: (state, action) trajectories of one suite from a planner or the reversed walks.
The file format and its type; ``reconfig.commands.experts.build_experts`` plans them.

File layout (``numpy.savez``, written atomically), format ``reconfig-experts/1``; T tasks of N
modules each, S steps in all, K module types:

- ``format``, ``source`` (``astar``, ``wastar``, ``greedy`` or ``reversed_walk``), ``suite``:
  string scalars.
- ``type_names`` (K,) str and ``type_faces`` (K,) int (functional body face, -1 none): the type
  vocabulary; every type id below indexes it.
- Per task: ``task_names`` (T,) str, ``module_types`` (T, N), ``start_positions`` (T, N, 3),
  ``start_rotations`` (T, N) (rotation indices, ``lattice.ROTATIONS``), ``goal_types`` (T, N),
  ``goal_positions`` (T, N, 3), ``goal_facings`` (T, N) (-1 = any), ``bounds`` (T,),
  ``roll_actions`` (T,) bool, ``solved`` (T,) bool (the source solved it), ``lengths`` (T,)
  (moves; 0 when unsolved), ``offsets`` (T,) (first step of the task's trajectory),
  ``reference_lengths`` (T,) (the suite's reversed walk, -1 if none), ``scramble_depth`` (T,)
  (-1 if none).
- Per step: ``task_index`` (S,), ``step`` (S,) (move number within its trajectory),
  ``positions`` (S, N, 3) and ``rotations`` (S, N) (the state before the move), ``action`` (S,)
  (flat action index, DESIGN "Moves").

Steps of task ``t`` are ``offsets[t] : offsets[t] + lengths[t]``. Every trajectory is replayed
with the NumPy rules when it is built, so an illegal or unsolving plan is an error, not data.
"""

from __future__ import annotations

import dataclasses
import io
import os
from collections.abc import Sequence

import numpy as np

from reconfig.core import rules
from reconfig.core.io import FormatError, write_bytes_atomic
from reconfig.core.task import GoalEntry, SuiteEntry, Task

EXPERTS_FORMAT = "reconfig-experts/1"
SOURCES = ("astar", "wastar", "greedy", "reversed_walk")
_STEP_KEYS = ("task_index", "step", "positions", "rotations", "action")
_TASK_KEYS = ("task_names", "module_types", "start_positions", "start_rotations", "goal_types", "goal_positions",
              "goal_facings", "bounds", "roll_actions", "solved", "lengths", "offsets", "reference_lengths",
              "scramble_depth")


@dataclasses.dataclass(frozen=True)
class ExpertData:
    """The arrays of an expert file (module docstring), by name."""

    source: str
    suite: str
    arrays: dict[str, np.ndarray]

    @property
    def n_tasks(self) -> int:
        return len(self.arrays["task_names"])

    @property
    def n_steps(self) -> int:
        return len(self.arrays["action"])

    def pairs(self):
        """``(task_index, positions, rotations, step, action)`` per step, as in ``train.expert``."""
        a = self.arrays
        return a["task_index"], a["positions"], a["rotations"], a["step"], a["action"]

    def task(self, t: int) -> Task:
        """Task ``t`` rebuilt from the arrays (types: the whole vocabulary)."""
        a = self.arrays
        names = [str(n) for n in a["type_names"]]
        types = {n: (None if f < 0 else int(f)) for n, f in zip(names, a["type_faces"])}
        goal = tuple(
            GoalEntry(names[gt], tuple(int(x) for x in gp), None if gf < 0 else int(gf))
            for gt, gp, gf in zip(a["goal_types"][t], a["goal_positions"][t], a["goal_facings"][t])
        )
        return Task(str(a["task_names"][t]), int(a["bounds"][t]), bool(a["roll_actions"][t]), types,
                    tuple(names[m] for m in a["module_types"][t]), a["start_positions"][t].astype(np.int64),
                    a["start_rotations"][t].astype(np.int64), goal)

    def actions(self, t: int) -> tuple[tuple[int, int, int, int], ...]:
        """The moves of task ``t``'s trajectory as ``(i, j, k, r)``."""
        a = self.arrays
        lo = int(a["offsets"][t])
        task = self.task(t)
        return tuple(rules.unflatten(task, int(x)) for x in a["action"][lo:lo + int(a["lengths"][t])])


def experts_from_plans(
    suite_name: str,
    entries: Sequence[SuiteEntry],
    source: str,
    plans: Sequence[Sequence | None],
) -> ExpertData:
    """The expert data of ``entries`` from ``plans`` (one action list per entry, None where
    ``source``, one of ``SOURCES``, did not solve it); each plan is replayed with the rules, so
    an illegal or unsolving plan raises ValueError."""
    if source not in SOURCES:
        raise ValueError(f"unknown expert source {source!r} (choose from {', '.join(SOURCES)})")
    if not entries:
        raise ValueError("no suite entries")
    if len(plans) != len(entries):
        raise ValueError(f"{len(plans)} plans for {len(entries)} suite entries")
    n = entries[0].task.n_modules
    vocabulary: dict[str, int | None] = {}
    for entry in entries:
        if entry.task.n_modules != n:
            raise FormatError(f"{entry.task.name}: {entry.task.n_modules} modules, but the suite's first task has {n}")
        for name, face in entry.task.types.items():
            if vocabulary.setdefault(name, face) != face:
                raise FormatError(f"{entry.task.name}: type {name} has face {face}, elsewhere {vocabulary[name]}")
    names = list(vocabulary)
    per_task: dict[str, list] = {k: [] for k in _TASK_KEYS}
    per_step: dict[str, list] = {k: [] for k in _STEP_KEYS}
    for t, (entry, actions) in enumerate(zip(entries, plans)):
        task = entry.task
        if actions is not None:
            check = rules.check_plan(task, actions)
            if not check.ok:
                raise ValueError(f"{task.name}: the {source} plan is not valid: {check.message}")
        per_task["offsets"].append(len(per_step["action"]))
        for s, (action, state) in enumerate(zip(actions or (), rules.replay(task, actions or ()))):
            per_step["task_index"].append(t)
            per_step["step"].append(s)
            per_step["positions"].append(state.positions)
            per_step["rotations"].append(state.rotations)
            per_step["action"].append(rules.flat_index(task, action))
        per_task["task_names"].append(task.name)
        per_task["module_types"].append([names.index(m) for m in task.module_types])
        per_task["start_positions"].append(task.positions)
        per_task["start_rotations"].append(task.rotations)
        per_task["goal_types"].append([names.index(g.type) for g in task.goal])
        per_task["goal_positions"].append([g.pos for g in task.goal])
        per_task["goal_facings"].append([-1 if g.facing is None else g.facing for g in task.goal])
        per_task["bounds"].append(task.bounds)
        per_task["roll_actions"].append(task.roll_actions)
        per_task["solved"].append(actions is not None)
        per_task["lengths"].append(0 if actions is None else len(actions))
        per_task["reference_lengths"].append(-1 if entry.reference_plan is None else len(entry.reference_plan))
        per_task["scramble_depth"].append(-1 if entry.scramble_depth is None else entry.scramble_depth)
    arrays = {
        "type_names": np.array(names, dtype=str),
        "type_faces": np.array([-1 if vocabulary[k] is None else vocabulary[k] for k in names], dtype=np.int64),
        "task_names": np.array(per_task.pop("task_names"), dtype=str),
        "roll_actions": np.array(per_task.pop("roll_actions"), dtype=bool),
        "solved": np.array(per_task.pop("solved"), dtype=bool),
    }
    arrays.update({k: np.array(v, dtype=np.int64) for k, v in per_task.items()})
    shapes = {"positions": (-1, n, 3), "rotations": (-1, n)}
    arrays.update({k: np.array(v, dtype=np.int64).reshape(shapes.get(k, (-1,))) for k, v in per_step.items()})
    return ExpertData(source, suite_name, arrays)


def save_experts(data: ExpertData, path: str | os.PathLike) -> None:
    """Write an expert file atomically."""
    buf = io.BytesIO()
    np.savez(buf, format=np.array(EXPERTS_FORMAT), source=np.array(data.source), suite=np.array(data.suite),
             **data.arrays)
    write_bytes_atomic(path, buf.getvalue())


def load_experts(path: str | os.PathLike) -> ExpertData:
    """Read an expert file; FormatError names the file and the missing or wrong field."""
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except (OSError, ValueError) as err:
        raise FormatError(f"{path}: not an expert file: {err}") from None
    fmt = str(arrays.pop("format", ""))
    if fmt != EXPERTS_FORMAT:
        raise FormatError(f"{path}: format: expected {EXPERTS_FORMAT!r}, got {fmt!r}")
    for key in ("source", "suite", "type_names", "type_faces", *_TASK_KEYS, *_STEP_KEYS):
        if key not in arrays:
            raise FormatError(f"{path}: {key}: missing")
    return ExpertData(str(arrays.pop("source")), str(arrays.pop("suite")), arrays)
