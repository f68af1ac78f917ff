"""JAX environments for modular-spacecraft reconfiguration (see docs/env.md).

``from_task`` / ``from_suite`` build an ``Env``; ``env.reset(key)`` and ``env.step(state, action)``
are pure; ``positions`` / ``poses`` read a single state.
"""

from envs.bank import TaskBank, bank_from_tasks
from envs.env import ArmMaskFn, Env, EnvParams, TimeStep, from_bank, from_suite, from_task
from envs.mask import legal_mask
from envs.observation import FactoredObservation, Observation, observe
from envs.state import EnvState, TaskArrays, poses, positions, task_arrays, type_vocabulary
from envs.wrappers import AutoReset, EpisodeStats, batch_reset, random_legal_action, random_rollout, step_many

__all__ = [
    "ArmMaskFn", "AutoReset", "Env", "EnvParams", "EnvState", "EpisodeStats", "FactoredObservation", "Observation",
    "TaskArrays", "TaskBank", "TimeStep", "bank_from_tasks", "batch_reset", "from_bank",
    "from_suite", "from_task", "legal_mask", "observe", "poses", "positions",
    "random_legal_action", "random_rollout", "step_many", "task_arrays", "type_vocabulary",
]
