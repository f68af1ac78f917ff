"""Tasks and plans: the ``reconfig-task/1`` and ``reconfig-plan/1`` files of DESIGN.md.

Loading checks every well-formedness condition of DESIGN "Goal" and raises ``FormatError``
whose message names the file and the field path of the first problem, for example
``demo.json: goal[4].facing: type battery has no functional face``.

Cheap checks come first: a file must be a regular file no larger than ``max_file_bytes()``
(before it is read), UTF-8 JSON without NaN, infinities, duplicate keys or integers of more
than ``MAX_INT_DIGITS`` digits, and a task may hold at most ``max_modules()`` modules (checked
before any module is built). Both size limits can be raised with environment variables
(``RECONFIG_MAX_FILE_BYTES``, ``RECONFIG_MAX_MODULES``; docs/format.md "Limits").
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections import Counter
from typing import Any

import numpy as np

from reconfig.core import lattice
from reconfig.core.io import (
    FormatError,
    env_limit,
    read_json,
    short_json,
    write_json_atomic,
)

TASK_FORMAT = "reconfig-task/1"
PLAN_FORMAT = "reconfig-plan/1"
SUITE_FORMAT = "reconfig-suite/1"


#: Default most modules of one task (``RECONFIG_MAX_MODULES`` overrides it).
MAX_MODULES = 10_000
#: Largest ``bounds``: cell codes ``(2 * bounds + 1) ** 3`` stay exact in int64 and float64.
MAX_BOUNDS = 100_000


def max_modules() -> int:
    """Most modules a task may hold: ``RECONFIG_MAX_MODULES`` or ``MAX_MODULES``."""
    return env_limit("RECONFIG_MAX_MODULES", MAX_MODULES)


@dataclasses.dataclass(frozen=True)
class GoalEntry:
    """A goal cell: a module of ``type`` at ``pos`` whose functional face points along ``facing``."""

    type: str
    pos: tuple[int, int, int]
    facing: int | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
    """A reconfiguration task: typed modules with positions and rotations, and a goal.

    ``rotations[m]`` indexes ``lattice.ROTATIONS``; ``types`` maps each type name to its
    functional body face or ``None`` and its order fixes the integer type ids used by arrays.
    """

    name: str
    bounds: int
    roll_actions: bool
    types: dict[str, int | None]
    module_types: tuple[str, ...]
    positions: np.ndarray  # (N, 3) int64
    rotations: np.ndarray  # (N,) int64
    goal: tuple[GoalEntry, ...]

    @property
    def n_modules(self) -> int:
        return len(self.module_types)

    @property
    def n_rolls(self) -> int:
        """Size of the roll axis of the action array: 4 with roll actions, else 1."""
        return lattice.n_rolls(self.roll_actions)

    @property
    def type_names(self) -> tuple[str, ...]:
        return tuple(self.types)

    def type_ids(self) -> np.ndarray:
        """Integer type id of each module, shape (N,)."""
        names = self.type_names
        return np.array([names.index(t) for t in self.module_types], dtype=np.int64)

    def functional_faces(self) -> np.ndarray:
        """Functional body face per type id, -1 for orientation-free types."""
        return np.array([-1 if f is None else f for f in self.types.values()], dtype=np.int64)

    def poses(self) -> np.ndarray:
        """Pose 6-vectors of the modules, shape (N, 6)."""
        return lattice.POSES[self.rotations]

    def with_state(self, positions, rotations) -> Task:
        """The same task starting from another configuration (no validation)."""
        return dataclasses.replace(
            self,
            positions=np.asarray(positions, dtype=np.int64).copy(),
            rotations=np.asarray(rotations, dtype=np.int64).copy(),
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``reconfig-task/1`` JSON object of this task."""
        return {
            "format": TASK_FORMAT,
            "name": self.name,
            "bounds": int(self.bounds),
            "roll_actions": bool(self.roll_actions),
            "types": dict(self.types),
            "modules": [
                {
                    "type": t,
                    "pos": [int(x) for x in self.positions[m]],
                    "pose": [int(x) for x in lattice.POSES[self.rotations[m]]],
                }
                for m, t in enumerate(self.module_types)
            ],
            "goal": [
                {"type": g.type, "pos": list(g.pos), **({} if g.facing is None else {"facing": g.facing})}
                for g in self.goal
            ],
        }


@dataclasses.dataclass(frozen=True)
class Plan:
    """A move sequence for a task: ``actions[s] = (i, j, k, r)``; ``extra`` holds optional keys."""

    task: str
    planner: str
    actions: tuple[tuple[int, int, int, int], ...]
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": PLAN_FORMAT,
            "task": self.task,
            "planner": self.planner,
            "actions": [list(a) for a in self.actions],
            **self.extra,
        }


# ---------------------------------------------------------------------------------------------
# Field checks


def _fail(path: str, message: str):
    raise FormatError(f"{path}: {message}")


def _require_object(value, path: str, required: set[str], optional: set[str] = frozenset()):
    if not isinstance(value, dict):
        _fail(path, f"expected an object, got {type(value).__name__}")
    for key in value:
        if key not in required and key not in optional:
            _fail(_join(path, key), "unknown key")
    for key in sorted(required):
        if key not in value:
            _fail(_join(path, key), "missing")


def _join(path: str, key) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return key if not path else f"{path}.{key}"


def _int(value, path: str, low: int | None = None, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        _fail(path, f"expected an integer, got {short_json(value)}")
    if low is not None and value < low:
        _fail(path, f"must be >= {low}, got {short_json(value)}")
    if high is not None and value > high:
        _fail(path, f"must be <= {high}, got {short_json(value)}")
    return value


def _str(value, path: str) -> str:
    if not isinstance(value, str) or not value:
        _fail(path, f"expected a non-empty string, got {short_json(value)}")
    return value


def _list(value, path: str) -> list:
    if not isinstance(value, list):
        _fail(path, f"expected a list, got {short_json(value)}")
    return value


def _cell(value, path: str, bounds: int) -> tuple[int, int, int]:
    items = _list(value, path)
    if len(items) != 3:
        _fail(path, f"expected 3 integers, got {len(items)} values")
    cell = tuple(_int(v, _join(path, i)) for i, v in enumerate(items))
    if max(abs(c) for c in cell) > bounds:
        _fail(path, f"{list(cell)} is outside bounds {bounds}")
    return cell


def _type_name(value, path: str, types: dict) -> str:
    name = _str(value, path)
    if name not in types:
        names = ", ".join(list(types)[:20]) + (", ..." if len(types) > 20 else "")
        _fail(path, f"unknown type {name[:60]!r} (types: {names})")
    return name


def _check_connected(cells: list[tuple[int, int, int]], path: str, what: str) -> None:
    index = {c: n for n, c in enumerate(cells)}
    seen = {0}
    stack = [cells[0]]
    while stack:
        cell = stack.pop()
        for nb in lattice.neighbours(cell):
            n = index.get(tuple(int(x) for x in nb))
            if n is not None and n not in seen:
                seen.add(n)
                stack.append(cells[n])
    missing = [n for n in range(len(cells)) if n not in seen]
    if missing:
        n = missing[0]
        _fail(path, f"{what} is not face-connected: {path}[{n}] at {list(cells[n])} is cut off from {path}[0]")


def _check_distinct(cells, path: str) -> None:
    first: dict[tuple, int] = {}
    for n, c in enumerate(cells):
        if c in first:
            _fail(f"{path}[{n}].pos", f"overlaps {path}[{first[c]}] at {list(c)}")
        first[c] = n


def parse_task(data: Any) -> Task:
    """Validate a decoded ``reconfig-task/1`` object and build the ``Task``."""
    _require_object(data, "", {"format", "name", "bounds", "types", "modules", "goal"}, {"roll_actions"})
    if data["format"] != TASK_FORMAT:
        _fail("format", f"expected {TASK_FORMAT!r}, got {json.dumps(data['format'])}")
    name = _str(data["name"], "name")
    bounds = _int(data["bounds"], "bounds", low=0, high=MAX_BOUNDS)
    roll = data.get("roll_actions", False)
    if not isinstance(roll, bool):
        _fail("roll_actions", f"expected true or false, got {json.dumps(roll)}")

    raw_types = data["types"]
    if not isinstance(raw_types, dict) or not raw_types:
        _fail("types", "expected a non-empty object mapping type names to a face or null")
    types: dict[str, int | None] = {}
    for tname, face in raw_types.items():
        _str(tname, "types")
        types[tname] = None if face is None else _int(face, f"types.{tname}", 0, 5)

    modules = _list(data["modules"], "modules")
    if not modules:
        _fail("modules", "must hold at least one module")
    limit = max_modules()
    for key in ("modules", "goal"):
        count = len(data[key]) if isinstance(data[key], list) else 0
        if count > limit:
            _fail(key, f"{count} entries, more than the limit of {limit} modules "
                       "(set RECONFIG_MAX_MODULES to raise it)")
    module_types, positions, rotations = [], [], []
    for m, mod in enumerate(modules):
        path = f"modules[{m}]"
        _require_object(mod, path, {"type", "pos"}, {"pose"})
        module_types.append(_type_name(mod["type"], f"{path}.type", types))
        positions.append(_cell(mod["pos"], f"{path}.pos", bounds))
        pose = mod.get("pose", list(lattice.IDENTITY_POSE))
        _list(pose, f"{path}.pose")
        for i, v in enumerate(pose):
            _int(v, f"{path}.pose[{i}]", 0, 5)
        try:
            rotations.append(lattice.rotation_index(lattice.pose_to_rotation(pose)))
        except ValueError as err:
            _fail(f"{path}.pose", str(err))
    if positions[0] != (0, 0, 0):
        _fail("modules[0].pos", f"module 0 is the fixed base and must be at the origin, got {list(positions[0])}")
    _check_distinct(positions, "modules")
    _check_connected(positions, "modules", "the structure")

    goal_raw = _list(data["goal"], "goal")
    goal: list[GoalEntry] = []
    for g, entry in enumerate(goal_raw):
        path = f"goal[{g}]"
        _require_object(entry, path, {"type", "pos"}, {"facing"})
        tname = _type_name(entry["type"], f"{path}.type", types)
        pos = _cell(entry["pos"], f"{path}.pos", bounds)
        facing = entry.get("facing")
        if facing is not None:
            facing = _int(facing, f"{path}.facing", 0, 5)
            if types[tname] is None:
                _fail(f"{path}.facing", f"type {tname} has no functional face")
        goal.append(GoalEntry(tname, pos, facing))
    if not goal:
        _fail("goal", "must hold at least one entry")
    _check_distinct([g.pos for g in goal], "goal")
    _check_connected([g.pos for g in goal], "goal", "the goal")

    task = Task(
        name=name,
        bounds=bounds,
        roll_actions=roll,
        types=types,
        module_types=tuple(module_types),
        positions=np.array(positions, dtype=np.int64).reshape(-1, 3),
        rotations=np.array(rotations, dtype=np.int64),
        goal=tuple(goal),
    )
    _check_goal_against_modules(task)
    return task


def _facing(task: Task, m: int) -> int | None:
    face = task.types[task.module_types[m]]
    return None if face is None else int(lattice.FACE_DIRECTION[task.rotations[m], face])


def _check_goal_against_modules(task: Task) -> None:
    base_type = task.module_types[0]
    origin = [g for g, e in enumerate(task.goal) if e.pos == (0, 0, 0)]
    if not origin:
        _fail("goal", f"no entry at the origin for module 0 (type {base_type})")
    g0 = origin[0]
    entry = task.goal[g0]
    if entry.type != base_type:
        _fail(f"goal[{g0}].type", f"the origin holds module 0, of type {base_type}, not {entry.type}")
    if entry.facing is not None and entry.facing != _facing(task, 0):
        _fail(
            f"goal[{g0}].facing",
            f"module 0 never moves and faces {lattice.FACE_NAMES[_facing(task, 0)]}, not {lattice.FACE_NAMES[entry.facing]}",
        )
    have = Counter(task.module_types)
    want = Counter(e.type for e in task.goal)
    for tname in task.types:
        if have[tname] != want[tname]:
            _fail("goal", f"type counts differ from modules: {tname} has {have[tname]} in modules, {want[tname]} in goal")
    if task.roll_actions:
        return
    # Without rolls no module ever changes its pose: required facings must exist already.
    available = Counter(
        (task.module_types[m], _facing(task, m)) for m in range(1, task.n_modules) if task.types[task.module_types[m]] is not None
    )
    for g, e in enumerate(task.goal):
        if g == g0 or e.facing is None:
            continue
        if available[(e.type, e.facing)] == 0:
            _fail(
                f"goal[{g}].facing",
                f"no movable {e.type} module left that faces {lattice.FACE_NAMES[e.facing]} ({e.facing}), "
                "and roll_actions is false",
            )
        available[(e.type, e.facing)] -= 1


#: Action components lie in [-INDEX_LIMIT, INDEX_LIMIT] (int32); the rules check the real range.
INDEX_LIMIT = 2**31 - 1


def parse_plan(data: Any) -> Plan:
    """Validate a decoded ``reconfig-plan/1`` object (extra keys are kept in ``Plan.extra``)."""
    if not isinstance(data, dict):
        _fail("", f"expected an object, got {type(data).__name__}")
    for key in ("format", "task", "planner", "actions"):
        if key not in data:
            _fail(key, "missing")
    if data["format"] != PLAN_FORMAT:
        _fail("format", f"expected {PLAN_FORMAT!r}, got {json.dumps(data['format'])}")
    actions = []
    for s, action in enumerate(_list(data["actions"], "actions")):
        items = _list(action, f"actions[{s}]")
        if len(items) != 4:
            _fail(f"actions[{s}]", f"expected [i, j, k, r], got {json.dumps(items)}")
        actions.append(tuple(_int(v, f"actions[{s}][{c}]", -INDEX_LIMIT, INDEX_LIMIT) for c, v in enumerate(items)))
    extra = {k: v for k, v in data.items() if k not in ("format", "task", "planner", "actions")}
    return Plan(_str(data["task"], "task"), _str(data["planner"], "planner"), tuple(actions), extra)


# ---------------------------------------------------------------------------------------------
def _with_file(path, parse, data):
    try:
        return parse(data)
    except FormatError as err:
        raise FormatError(f"{path}: {err}") from None


def load_task(path: str | os.PathLike) -> Task:
    """Read and validate a ``reconfig-task/1`` file."""
    return _with_file(path, parse_task, read_json(path))


def save_task(task: Task, path: str | os.PathLike) -> None:
    write_json_atomic(path, task.to_dict())


def load_plan(path: str | os.PathLike) -> Plan:
    """Read and validate a ``reconfig-plan/1`` file."""
    return _with_file(path, parse_plan, read_json(path))


def save_plan(plan: Plan, path: str | os.PathLike) -> None:
    write_json_atomic(path, plan.to_dict())


@dataclasses.dataclass(frozen=True)
class SuiteEntry:
    """One task of a suite and, when it was made by scrambling, the scramble depth and the
    reversed random walk that solves it (the paper's expert)."""

    task: Task
    scramble_depth: int | None = None
    reference_plan: tuple[tuple[int, int, int, int], ...] | None = None


def parse_suite(data: Any) -> tuple[str, list[SuiteEntry]]:
    """Validate a decoded ``reconfig-suite/1`` object; returns its name and entries."""
    _require_object(data, "", {"format", "name", "tasks"}, {"generator"})
    if data["format"] != SUITE_FORMAT:
        _fail("format", f"expected {SUITE_FORMAT!r}, got {json.dumps(data['format'])}")
    entries = []
    for t, item in enumerate(_list(data["tasks"], "tasks")):
        path = f"tasks[{t}]"
        _require_object(item, path, {"task"}, {"scramble_depth", "reference_plan"})
        try:
            task = parse_task(item["task"])
        except FormatError as err:
            raise FormatError(f"{path}.task.{err}") from None
        depth = item.get("scramble_depth")
        if depth is not None:
            depth = _int(depth, f"{path}.scramble_depth", low=0)
        ref = item.get("reference_plan")
        if ref is not None:
            ref = parse_plan({"format": PLAN_FORMAT, "task": task.name, "planner": "x", "actions": ref}).actions
        entries.append(SuiteEntry(task, depth, ref))
    if not entries:
        _fail("tasks", "must hold at least one task")
    return _str(data["name"], "name"), entries


def suite_to_dict(name: str, entries: list[SuiteEntry], generator: dict | None = None) -> dict:
    items = []
    for e in entries:
        item: dict[str, Any] = {"task": e.task.to_dict()}
        if e.scramble_depth is not None:
            item["scramble_depth"] = e.scramble_depth
        if e.reference_plan is not None:
            item["reference_plan"] = [list(a) for a in e.reference_plan]
        items.append(item)
    out: dict[str, Any] = {"format": SUITE_FORMAT, "name": name}
    if generator is not None:
        out["generator"] = generator
    out["tasks"] = items
    return out


def load_suite(path: str | os.PathLike) -> tuple[str, list[SuiteEntry]]:
    """Read and validate a ``reconfig-suite/1`` file."""
    return _with_file(path, parse_suite, read_json(path))


def save_suite(name: str, entries: list[SuiteEntry], path, generator: dict | None = None) -> None:
    write_json_atomic(path, suite_to_dict(name, entries, generator))
