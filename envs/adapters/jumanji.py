"""``JumanjiEnv``: ``envs.Env`` as a Jumanji ``Environment`` (``reset(key)``, ``step(state,
action)`` returning Jumanji ``TimeStep``s), with its specs: the observation is our
``Observation`` (one ``specs.Array`` per field, ``action_mask`` a boolean ``BoundedArray``),
the action a ``DiscreteArray`` over the flat action index. Termination (solved, dead end) is a
``LAST`` step with discount 0, truncation at ``max_steps`` a ``LAST`` step with discount 1, as
Jumanji's ``termination`` / ``truncation``; ``extras`` are the env's (``solved``, ``illegal``,
``distance``, ``dead_end``). Jumanji's ``AutoResetWrapper`` and ``VmapAutoResetWrapper`` apply.
"""

from __future__ import annotations

from functools import cached_property

import jax
import jax.numpy as jnp
from jumanji import specs
from jumanji.env import Environment
from jumanji.types import StepType, TimeStep

from envs.adapters import observation_shapes
from envs.env import Env
from envs.observation import Observation


class JumanjiEnv(Environment):
    """A Jumanji environment over ``env``."""

    def __init__(self, env: Env):
        self.env = env
        super().__init__()

    def __repr__(self) -> str:
        return f"JumanjiEnv(N={self.env.n_modules}, actions={self.env.num_actions})"

    def _timestep(self, ts, first: bool) -> TimeStep:
        step_type = StepType.FIRST if first else jnp.where(ts.last(), StepType.LAST, StepType.MID)
        return TimeStep(step_type=step_type, reward=ts.reward, discount=ts.discount,
                        observation=ts.observation.dense(), extras=dict(ts.extras))

    def reset(self, key: jax.Array):
        state, ts = self.env.reset(key)
        return state, self._timestep(ts, first=True)

    def step(self, state, action: jax.Array):
        state, ts = self.env.step(state, jnp.asarray(action, jnp.int32))
        return state, self._timestep(ts, first=False)

    @cached_property
    def observation_spec(self) -> specs.Spec[Observation]:
        fields = {}
        for name, s in observation_shapes(self.env).items():
            if s.dtype == jnp.bool_:
                fields[name] = specs.BoundedArray(s.shape, bool, False, True, name)
            else:
                fields[name] = specs.Array(s.shape, s.dtype, name)
        return specs.Spec(Observation, "ObservationSpec", **fields)

    @cached_property
    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(self.env.num_actions, jnp.int32, "action")
