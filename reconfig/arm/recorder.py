"""Recording a motion as it is planned: the arm's state, the samples and events of each move
with ``mark``/``rollback`` to undo a failed one, and the per-move report."""

from __future__ import annotations

import dataclasses

import numpy as np

from reconfig.arm import surface
from reconfig.arm.constants import LATCH_TIME
from reconfig.arm.motion import PHASES


@dataclasses.dataclass
class ArmState:
    """Where the arm is: the face its base is latched to, that base frame, its joint angles."""

    face: int
    frame: np.ndarray
    q: np.ndarray


class Recorder:
    """Accumulates samples and events of a motion; ``mark``/``rollback`` undo a failed move."""

    def __init__(self, dt: float):
        self.dt = dt
        self.q: list[np.ndarray] = []
        self.foothold: list[int] = []
        self.carried: list[int] = []
        self.move: list[int] = []
        self.phase: list[int] = []
        self.footholds: list[tuple[int, int]] = []
        self.frames: list[np.ndarray] = []
        self.events: list[dict] = []

    @property
    def n(self) -> int:
        return len(self.q)

    def foothold_index(self, face: int, base: np.ndarray) -> int:
        key = (*surface.split_face_id(face),)
        for idx, (f, fr) in enumerate(zip(self.footholds, self.frames)):
            if f == key and np.allclose(fr, base):
                return idx
        self.footholds.append(key)
        self.frames.append(base.copy())
        return len(self.footholds) - 1

    def add(self, samples: np.ndarray, phase: str, arm: ArmState, carried: int, move: int) -> None:
        idx = self.foothold_index(arm.face, arm.frame)
        code = PHASES.index(phase)
        for q in np.atleast_2d(samples):
            self.q.append(np.array(q))
            self.foothold.append(idx)
            self.carried.append(carried)
            self.move.append(move)
            self.phase.append(code)

    def hold(self, arm: ArmState, phase: str, carried: int, move: int) -> None:
        steps = max(1, int(round(LATCH_TIME / self.dt)))
        self.add(np.repeat(arm.q[None], steps, axis=0), phase, arm, carried, move)

    def event(self, kind: str, move: int, module: int, **extra) -> None:
        self.events.append({"sample": self.n, "kind": kind, "move": move, "module": module, **extra})

    def mark(self) -> tuple[int, int, int]:
        return (self.n, len(self.events), len(self.footholds))

    def rollback(self, mark: tuple[int, int, int]) -> None:
        n, e, f = mark
        for name in ("q", "foothold", "carried", "move", "phase"):
            del getattr(self, name)[n:]
        del self.events[e:]
        del self.footholds[f:]
        del self.frames[f:]


@dataclasses.dataclass
class MoveReport:
    """What executing one move took, or why it could not be executed."""

    move: int
    action: tuple[int, int, int, int]
    executable: bool
    reason: str | None = None
    footholds: list = dataclasses.field(default_factory=list)
    walking_steps: int = 0
    relays: int = 0
    path_length: float = 0.0
    duration: float = 0.0
    planning_time: float = 0.0

    def to_dict(self) -> dict:
        return dataclasses.asdict(self) | {"action": list(self.action)}
