"""The motion file: a whole plan as a timed joint trajectory of the walking arm, with events.

Written by ``reconfig handle`` (``reconfig.arm.handling.execute_plan``), read by physics
validation and rendering; docs/motion.md explains the handling procedure. Stored as NPZ
(``numpy.savez_compressed``, written atomically); every array is indexed by sample ``s`` at a
fixed time step ``dt``:

- ``q`` (T, 5) float64: joint angles J1..J5 in radians, measured from the arm end that is the
  current base; always within ``kinematics.JOINT_LIMITS``, and within ``MAX_JOINT_SPEED``
  between consecutive samples on the same foothold.
- ``foothold`` (T,) int32: index into ``footholds`` of the face the base end is latched to.
- ``footholds`` (F, 2) int32: ``(module, body face)`` of each foothold; ``foothold_frames``
  (F, 4, 4) float64: world transform of the base frame there (DESIGN "The assembly arm"):
  origin at the face centre, z its outward normal, x the first of world +x, +y, +z
  perpendicular to it. World tool pose: ``foothold_frames[foothold[s]] @ FK(q[s])``.
- Walking: the free end latches on the new face (samples still on the old foothold), then the
  ends swap: from the next sample on, ``foothold`` is the new face and ``q`` is reversed
  (``q_new = q_old[::-1]``), the same physical pose seen from the other end (the new base frame
  is the old tool frame turned half a turn about its x axis).
- ``carried`` (T,) int32: module held by the tool, or -1; it is the module from its grasp
  event's sample up to (not including) its release event's sample. Its pose is rigid in the
  tool frame meanwhile.
- ``move`` (T,) int32: plan step this sample belongs to, or -1 (before the first, after the last).
- ``phase`` (T,) int8: index into ``PHASES``: ``walk``, ``approach`` (to the grasp face),
  ``grasp`` (latching), ``retreat`` (pulling the module straight out), ``carry``, ``dock``
  (pushing it straight in), ``release`` (unlatching and lifting off), ``relay`` (the same as
  release where the module is only put down on the way), ``idle`` (first and last sample).
- ``positions`` (M+1, N, 3) int64, ``rotations`` (M+1, N) int64: the structure before each of
  the M moves and after the last; the carried module's cell is the one it left until release.
- ``events``: JSON list of ``{"sample", "kind", "move", "module", ...}`` with kind in
  ``EVENT_KINDS``; ``sample`` is the first sample after the event. ``walk`` adds ``from`` and
  ``to`` (surface-map face ids ``C*6+l``; module -1); ``grasp`` adds ``face`` (the grasped
  face id); ``release`` and ``relay`` add ``cell`` (where the module was put down: the target
  cell, or a relay cell followed by a ``relay`` event); ``unexecutable`` adds ``reason``.
  ``replan`` (after an ``unexecutable`` event, when the handling replans instead of stopping)
  adds ``action`` (the move the arm could not execute), ``reason``, ``replaced`` (the moves
  left of the plan, that one first), ``by`` (the new plan from the structure there, or null if
  none was found: execution stopped), ``status`` and ``planning_time`` of the last planner
  run, and ``tries`` (one ``{"set", "forbidden", "status", "planning_time", "moves"}`` per
  forbidden set asked, ``handling.named_relaxations``; absent in files written before);
  ``move`` is the index the next executed move gets.
- ``report``: JSON list, one object per move executed, in order (with replanning: the moves of
  the plans actually flown; ``executed_actions``), and after a stop the move that failed and
  the rest: ``move``, ``action``, ``executable``,
  ``reason`` (null, or why the arm cannot do it, or "not attempted" after such a move),
  ``footholds`` (face ids the arm carried from), ``walking_steps``, ``relays``,
  ``path_length`` (tool travel in the world, module edges), ``duration`` (s) and
  ``planning_time`` (s of computation).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import zipfile
import zlib

import numpy as np

from reconfig.core.io import FormatError, check_input_file, max_file_bytes, write_bytes_atomic
from reconfig.core.task import max_modules

MOTION_FORMAT = "reconfig-motion/1"
PHASES = ("idle", "walk", "approach", "grasp", "retreat", "carry", "dock", "release", "relay")
EVENT_KINDS = ("walk", "grasp", "release", "relay", "unexecutable", "replan")


@dataclasses.dataclass(frozen=True, eq=False)
class Motion:
    """A timed arm trajectory for a plan; see the module docstring for every field."""

    dt: float
    q: np.ndarray
    foothold: np.ndarray
    footholds: np.ndarray
    foothold_frames: np.ndarray
    carried: np.ndarray
    move: np.ndarray
    phase: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray
    events: list = dataclasses.field(default_factory=list)
    report: list = dataclasses.field(default_factory=list)
    task: str = ""

    @property
    def n_samples(self) -> int:
        return int(self.q.shape[0])

    @property
    def duration(self) -> float:
        return self.n_samples * self.dt

    def __post_init__(self):
        t = self.q.shape[0]
        if self.q.ndim != 2 or self.q.shape[1] != 5:
            raise FormatError(f"q: expected shape (T, 5), got {self.q.shape}")
        for name in ("foothold", "carried", "move", "phase"):
            arr = getattr(self, name)
            if arr.shape != (t,):
                raise FormatError(f"{name}: expected shape ({t},), got {arr.shape}")
        f = self.footholds.shape[0]
        if self.foothold_frames.shape != (f, 4, 4):
            raise FormatError(f"foothold_frames: expected shape ({f}, 4, 4), got {self.foothold_frames.shape}")
        if t and (self.foothold.min() < 0 or self.foothold.max() >= f):
            raise FormatError("foothold: index out of range of footholds")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise FormatError(f"dt: must be a positive finite time step in seconds, got {self.dt}")
        for name in ("q", "foothold_frames"):
            bad = np.argwhere(~np.isfinite(getattr(self, name)))
            if len(bad):
                raise FormatError(f"{name}: not finite at index {bad[0].tolist()}")


def executed_actions(motion: Motion) -> list[tuple[int, int, int, int]]:
    """The moves the motion executes, in order (a legal plan from the task's start)."""
    return [tuple(int(x) for x in r["action"]) for r in motion.report if r["executable"]]


def replans(motion: Motion) -> list[dict]:
    """The motion's ``replan`` events."""
    return [ev for ev in motion.events if ev.get("kind") == "replan"]


@dataclasses.dataclass(frozen=True, eq=False)
class StructureSpan:
    """The structure from sample ``start`` on: ``cells[m]`` is where module ``m`` rests (a carried
    module: the cell it was last put down in); ``moves_done`` indexes ``Motion.positions``."""

    start: int
    moves_done: int
    cells: np.ndarray


def structure_timeline(motion: Motion) -> list[StructureSpan]:
    """Piecewise-constant structure of a motion, from its release events: a release in the
    move's target cell completes the move; a release elsewhere (a relay) only moves that module."""
    spans = [StructureSpan(0, 0, motion.positions[0].copy())]
    for ev in sorted(motion.events, key=lambda e: int(e["sample"])):
        move = int(ev.get("move", -1))
        if ev.get("kind") != "release" or move < 0 or move + 1 >= len(motion.positions):
            continue
        module, after = int(ev["module"]), motion.positions[move + 1]
        cell = np.asarray(ev.get("cell", after[module]), dtype=np.int64)
        if np.array_equal(cell, after[module]):
            spans.append(StructureSpan(int(ev["sample"]), move + 1, after.copy()))
        else:
            cells = spans[-1].cells.copy()
            cells[module] = cell
            spans.append(StructureSpan(int(ev["sample"]), spans[-1].moves_done, cells))
    return spans


def span_index(spans: list[StructureSpan], n_samples: int) -> np.ndarray:
    """For every sample, the index of the span of ``structure_timeline`` it lies in."""
    starts = np.array([sp.start for sp in spans])
    return np.searchsorted(starts, np.arange(n_samples), side="right") - 1


_ARRAYS = ("q", "foothold", "footholds", "foothold_frames", "carried", "move", "phase", "positions", "rotations")


def save_motion(motion: Motion, path: str | os.PathLike) -> None:
    """Write a motion NPZ atomically."""
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        format=np.array(MOTION_FORMAT),
        dt=np.array(motion.dt),
        task=np.array(motion.task),
        events=np.array(json.dumps(motion.events)),
        report=np.array(json.dumps(motion.report)),
        **{name: getattr(motion, name) for name in _ARRAYS},
    )
    write_bytes_atomic(path, buf.getvalue())


#: A motion's arrays may unpack to at most this many times the input file limit.
UNPACKED_FACTOR = 8
_INTEGER_ARRAYS = ("foothold", "footholds", "carried", "move", "phase", "positions", "rotations")


def _check_archive(data) -> None:
    """Cheap checks before any array is unpacked: format, fields, unpacked size."""
    if "format" not in data or str(data["format"]) != MOTION_FORMAT:
        raise FormatError(f"format: not a {MOTION_FORMAT} file")
    missing = [k for k in (*_ARRAYS, "dt", "events", "report") if k not in data]
    if missing:
        raise FormatError(f"{missing[0]}: missing")
    unpacked = sum(info.file_size for info in data.zip.infolist())
    if unpacked > UNPACKED_FACTOR * max_file_bytes():
        raise FormatError(f"its arrays unpack to {unpacked} bytes, more than {UNPACKED_FACTOR} times the input "
                          "limit (set RECONFIG_MAX_FILE_BYTES to raise it)")


def _check_arrays(arrays: dict, dt: np.ndarray) -> None:
    """Dtypes and the structure's shape, before the arrays are trusted."""
    for name, arr in arrays.items():
        if arr.dtype.kind not in ("iu" if name in _INTEGER_ARRAYS else "iuf"):
            raise FormatError(f"{name}: expected {'integers' if name in _INTEGER_ARRAYS else 'numbers'}, "
                              f"got dtype {arr.dtype}")
    if dt.shape != () or dt.dtype.kind not in "iuf":
        raise FormatError("dt: expected one number")
    positions, rotations = arrays["positions"], arrays["rotations"]
    if positions.ndim != 3 or positions.shape[2] != 3 or positions.shape[0] < 1 or rotations.shape != positions.shape[:2]:
        raise FormatError(f"positions, rotations: expected shapes (M+1, N, 3) and (M+1, N), got "
                          f"{positions.shape} and {rotations.shape}")
    if positions.shape[1] > max_modules():
        raise FormatError(f"positions: {positions.shape[1]} modules, more than the limit of {max_modules()} "
                          "(set RECONFIG_MAX_MODULES to raise it)")


def _json_list(text: str, name: str, keys: tuple[str, ...]) -> list:
    try:
        items = json.loads(text)
    except ValueError:
        raise FormatError(f"{name}: not valid JSON") from None
    if not isinstance(items, list):
        raise FormatError(f"{name}: expected a JSON list")
    for n, item in enumerate(items):
        if not isinstance(item, dict) or any(k not in item for k in keys):
            raise FormatError(f"{name}[{n}]: expected an object with {', '.join(keys)}")
        for k in keys:
            if k in ("sample", "move") and (isinstance(item[k], bool) or not isinstance(item[k], int)):
                raise FormatError(f"{name}[{n}].{k}: expected an integer")
    return items


def load_motion(path: str | os.PathLike) -> Motion:
    """Read a motion NPZ; FormatError names the file and the missing or malformed field (a
    non-regular or oversized file, a damaged archive, non-finite angles, a time step <= 0)."""
    try:
        check_input_file(path)  # a regular file within the size limit, before numpy opens it
        with np.load(path, allow_pickle=False) as data:
            _check_archive(data)
            arrays = {name: np.array(data[name]) for name in _ARRAYS}
            dt = data["dt"]
            _check_arrays(arrays, dt)
            return Motion(
                dt=float(dt),
                events=_json_list(str(data["events"]), "events", ("sample", "kind")),
                report=_json_list(str(data["report"]), "report", ("move", "executable")),
                task=str(data["task"]) if "task" in data else "",
                **arrays,
            )
    except FormatError as err:
        if str(err).startswith(f"{path}:"):
            raise
        raise FormatError(f"{path}: {err}") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        raise FormatError(f"{path}: cannot read motion file: {type(err).__name__}: {err}") from None


def mismatch(motion: Motion, task) -> str | None:
    """Why ``motion`` was not made for ``task`` (its name, module count or start structure), or None."""
    if motion.task and motion.task != task.name:
        return f"the motion is of task {motion.task!r}, not {task.name!r}"
    if motion.positions.shape[1] != task.n_modules:
        return f"the motion moves {motion.positions.shape[1]} modules, the task has {task.n_modules}"
    if not (np.array_equal(motion.positions[0], task.positions) and np.array_equal(motion.rotations[0], task.rotations)):
        return "the motion does not start from the task's configuration"
    return None
