"""``GymnaxEnv``: ``envs.Env`` as a gymnax ``Environment``: ``reset(key, params)`` ->
``(obs, state)`` and ``step(key, state, action, params)`` -> ``(obs, state, reward,
terminated, truncated, info)``, auto-resetting as gymnax does (``info["final_observation"]``).

``GymnaxParams`` carries ``max_steps_in_episode`` and our ``EnvParams`` (reward weights), both
traced, so one compiled step serves a ``vmap`` over parameters. The observation is our
``Observation`` pytree (``action_mask`` in it); ``action_space`` is ``Discrete(A)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from envs.adapters import observation_shapes
from envs.env import Env, EnvParams


@struct.dataclass
class GymnaxParams(environment.EnvParams):
    """gymnax parameters: the episode limit and our reward parameters (``env.max_steps`` is
    replaced by ``max_steps_in_episode``)."""

    env: EnvParams = EnvParams()


class GymnaxEnv(environment.Environment):
    """A gymnax environment over ``env``."""

    def __init__(self, env: Env):
        self.env = env

    @property
    def default_params(self) -> GymnaxParams:
        return GymnaxParams(max_steps_in_episode=self.env.params.max_steps, env=self.env.params)

    def _core(self, params: GymnaxParams) -> Env:
        return self.env.replace(params=params.env.replace(max_steps=params.max_steps_in_episode))

    def reset_env(self, key: jax.Array, params: GymnaxParams):
        state, ts = self._core(params).reset(key)
        return ts.observation.dense(), state

    def step_env(self, key: jax.Array, state, action, params: GymnaxParams):
        state, ts = self._core(params).step(state, jnp.asarray(action, jnp.int32))
        return ts.observation.dense(), state, ts.reward, ts.terminated, {"discount": ts.discount, **ts.extras}

    def is_truncated(self, state, params: GymnaxParams) -> jax.Array:
        return state.steps >= params.max_steps_in_episode

    @property
    def name(self) -> str:
        return f"Reconfig-N{self.env.n_modules}"

    @property
    def num_actions(self) -> int:
        return self.env.num_actions

    def action_space(self, params: GymnaxParams | None = None) -> spaces.Discrete:
        return spaces.Discrete(self.env.num_actions)

    def observation_space(self, params: GymnaxParams | None = None) -> spaces.Dict:
        out = {}
        for name, s in observation_shapes(self.env).items():
            if s.dtype == jnp.bool_:
                out[name] = spaces.Box(0, 1, s.shape, jnp.bool_)
            elif jnp.issubdtype(s.dtype, jnp.integer):
                info = jnp.iinfo(s.dtype)
                out[name] = spaces.Box(int(info.min), int(info.max), s.shape, s.dtype)
            else:
                out[name] = spaces.Box(-jnp.inf, jnp.inf, s.shape, s.dtype)
        return spaces.Dict(out)
