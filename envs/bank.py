"""Task banks: a suite's tasks as stacked arrays on the device, one drawn per reset."""

from __future__ import annotations

from collections.abc import Sequence

import jax
from flax import struct

from envs import state as st
from reconfig.core.task import SuiteEntry, Task


@struct.dataclass
class TaskBank:
    """Tasks stacked along a leading axis of size M; ``sample`` draws one uniformly."""

    tasks: st.TaskArrays

    @property
    def size(self) -> int:
        return self.tasks.types.shape[0]

    def sample(self, key: jax.Array) -> st.TaskArrays:
        index = jax.random.randint(key, (), 0, self.size)
        return jax.tree.map(lambda x: x[index], self.tasks)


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
