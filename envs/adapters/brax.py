"""``BraxEnv``: ``envs.Env`` as a ``brax.envs.Env``, so Brax's training wrappers
(``brax.envs.wrappers.training``: ``VmapWrapper``, ``EpisodeWrapper``, ``AutoResetWrapper``,
or ``wrap`` for all three) run it.

Brax's interface carries it: ``State.pipeline_state`` is our ``EnvState``, ``obs`` a dict of the
observation fields (``action_mask`` among them), ``action`` the flat action index (int32), and
``done`` 1.0 where our episode ends (solved, dead end, or ``max_steps``); ``metrics`` hold
``solved``, ``illegal`` and ``distance``. ``action_size`` is the number of discrete actions.
What does not carry over: Brax's own agents (``brax.training.agents``) sample continuous
tanh-normal actions, so they cannot train on this discrete, masked action space; use ``train/``
or any discrete-action learner on top of these wrappers. Brax's ``AutoResetWrapper`` restarts
an episode from the state its lane was first reset to (the same task), where
``envs.AutoReset`` draws a new task.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env as _BraxBase
from brax.envs.base import State

from envs.adapters import as_dict, observation_shapes
from envs.env import Env


class BraxEnv(_BraxBase):
    """A Brax environment over ``env`` (keys are ``jax.random.PRNGKey`` arrays, as in Brax)."""

    def __init__(self, env: Env):
        self.env = env

    @staticmethod
    def _fields(inner, ts) -> dict:
        metrics = {k: ts.extras[k].astype(jnp.float32) for k in ("solved", "illegal", "distance")}
        return {"pipeline_state": inner, "obs": as_dict(ts.observation), "reward": ts.reward,
                "done": ts.last().astype(jnp.float32), "metrics": metrics}

    def reset(self, rng: jax.Array) -> State:
        return State(**self._fields(*self.env.reset(rng)))

    def step(self, state: State, action: jax.Array) -> State:
        """One move; ``state.info`` (the wrappers' counters) passes through untouched."""
        return state.replace(**self._fields(*self.env.step(state.pipeline_state, action.astype(jnp.int32))))

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        return {name: s.shape for name, s in observation_shapes(self.env).items()}

    @property
    def action_size(self) -> int:
        return self.env.num_actions

    @property
    def backend(self) -> str:
        return "jax"
