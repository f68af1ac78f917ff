"""Task banks: a suite's tasks as stacked arrays on the device, one drawn per reset."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
from flax import struct

from envs import factored
from envs import state as st
from reconfig.core.task import SuiteEntry, Task


@struct.dataclass
class StartWords:
    """What a factorised env's reset derives from a task's start configuration: its
    ``factored.Neighbourhood`` (a look-up of every module's 24 neighbouring cells) and its
    ``st.GoalStatus`` (every module against every goal entry)."""

    neighbourhood: factored.Neighbourhood
    goals: st.GoalStatus

    @classmethod
    def of(cls, task: st.TaskArrays) -> StartWords:
        """The words of ``task``'s start configuration (one task; ``vmap`` it for a bank)."""
        return cls(factored.Neighbourhood.of(task.positions), st.GoalStatus.of(task, task.positions, task.rotations))


@struct.dataclass
class TaskBank:
    """Tasks stacked along a leading axis of size M; ``sample`` draws one uniformly. ``starts``:
    each task's ``StartWords`` where kept (``with_starts``), so that resets (every step of an
    ``AutoReset`` batch) gather them instead of deriving them."""

    tasks: st.TaskArrays
    starts: Any = None  # StartWords stacked like ``tasks``, or None

    @property
    def size(self) -> int:
        return self.tasks.types.shape[0]

    def sample(self, key: jax.Array) -> st.TaskArrays:
        return self.sample_start(key)[0]

    def sample_start(self, key: jax.Array) -> tuple[st.TaskArrays, StartWords | None]:
        """A uniformly drawn task and its ``StartWords`` (``None`` where the bank keeps none)."""
        index = jax.random.randint(key, (), 0, self.size)
        return jax.tree.map(lambda x: x[index], (self.tasks, self.starts))

    def with_starts(self) -> TaskBank:
        """This bank with every task's ``StartWords`` (M look-ups once, not one per reset)."""
        return self.replace(starts=jax.vmap(StartWords.of)(self.tasks))


def tasks_of(items: Sequence[Task | SuiteEntry]) -> list[Task]:
    """The tasks of a list of tasks or suite entries."""
    return [item.task if isinstance(item, SuiteEntry) else item for item in items]


def check_compatible(tasks: Sequence[Task]) -> tuple[int, bool]:
    """Module count and roll setting shared by all ``tasks``; ValueError naming the first misfit."""
    if not tasks:
        raise ValueError("a task bank needs at least one task")
    n, roll = tasks[0].n_modules, tasks[0].roll_actions
    for t, task in enumerate(tasks):
        if task.n_modules != n:
            raise ValueError(f"tasks[{t}] ({task.name}) has {task.n_modules} modules, tasks[0] has {n}")
        if task.roll_actions != roll:
            raise ValueError(f"tasks[{t}] ({task.name}) has roll_actions={task.roll_actions}, tasks[0] has {roll}")
    return n, roll


def bank_from_tasks(tasks: Sequence[Task], type_names: Sequence[str]) -> TaskBank:
    """A bank of same-size tasks, type ids from ``type_names``."""
    check_compatible(tasks)
    return TaskBank(st.bank_arrays(tasks, type_names))
