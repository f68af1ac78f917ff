"""Gymnasium environments over ``envs.Env`` for non-JAX users: NumPy observations and actions,
the JAX work jitted underneath.

- ``GymnasiumEnv``: one ``gymnasium.Env`` (passes ``gymnasium.utils.env_checker.check_env``).
- ``GymnasiumVectorEnv``: a ``gymnasium.vector.VectorEnv`` of ``num_envs`` envs stepped as one
  jitted, vmapped call, auto-resetting in the same step (``autoreset_mode`` ``SAME_STEP``,
  ``envs.AutoReset``): where an episode ended, ``info["final_obs"]`` holds its last observation
  (valid where ``info["_final_obs"]``).

Observations are ``Dict`` spaces of the observation fields; ``action_mask`` is a
``MultiBinary(A)`` of 0/1 (int8), the other integer fields ``Box``es of int32, the float fields
``Box``es of float32. The action is ``Discrete(A)``, the flat action index. ``info`` holds
``solved``, ``illegal``, ``distance`` and ``dead_end``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from envs.adapters import as_dict, observation_shapes
from envs.env import Env
from envs.wrappers import AutoReset

_INFO = ("solved", "illegal", "distance", "dead_end")


def observation_space(env: Env) -> spaces.Dict:
    """The ``Dict`` space of one observation of ``env``."""
    out = {}
    for name, s in observation_shapes(env).items():
        if s.dtype == jnp.bool_ and name == "action_mask":
            out[name] = spaces.MultiBinary(s.shape[0])
        elif s.dtype == jnp.bool_:
            out[name] = spaces.Box(0, 1, s.shape, np.int8)
        elif jnp.issubdtype(s.dtype, jnp.integer):
            info = np.iinfo(np.int32)
            out[name] = spaces.Box(info.min, info.max, s.shape, np.int32)
        else:
            out[name] = spaces.Box(-np.inf, np.inf, s.shape, np.float32)
    return spaces.Dict(out)


def _numpy(obs) -> dict[str, np.ndarray]:
    out = {}
    for name, value in as_dict(obs).items():
        value = np.asarray(value)
        out[name] = value.astype(np.int8) if value.dtype == np.bool_ else value
    return out


def _info(ts) -> dict[str, Any]:
    return {k: np.asarray(ts.extras[k]) for k in _INFO}


def _reset(adapter, seed: int | None):
    """Reset an adapter's jitted env from its key stream (restarted by ``seed``); the time step."""
    if seed is not None:
        adapter._key = jax.random.PRNGKey(seed)
    adapter._key, key = jax.random.split(adapter._key)
    adapter._state, ts = adapter._reset(key)
    return ts


class GymnasiumEnv(gymnasium.Env):
    """One environment; ``reset(seed=s)`` starts from ``jax.random.PRNGKey(s)``."""

    metadata = {"render_modes": []}

    def __init__(self, env: Env, seed: int = 0):
        self.env = env
        self.observation_space = observation_space(env)
        self.action_space = spaces.Discrete(env.num_actions)
        self._reset, self._step = jax.jit(env.reset), jax.jit(env.step)
        self._key = jax.random.PRNGKey(seed)
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ts = _reset(self, seed)
        return _numpy(ts.observation), _info(ts)

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state, ts = self._step(self._state, jnp.int32(action))
        return (_numpy(ts.observation), float(ts.reward), bool(ts.terminated), bool(ts.truncated), _info(ts))


class GymnasiumVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` environments as one jitted, vmapped step, auto-reset in the same step."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, env: Env, num_envs: int, seed: int = 0):
        self.env = env
        self.num_envs = num_envs
        self.single_observation_space = observation_space(env)
        self.single_action_space = spaces.Discrete(env.num_actions)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        auto = AutoReset(env)
        self._reset = jax.jit(lambda key: jax.vmap(auto.reset)(jax.random.split(key, num_envs)))
        self._step = jax.jit(jax.vmap(auto.step))
        self._key = jax.random.PRNGKey(seed)
        self._state = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        ts = _reset(self, seed)
        return _numpy(ts.observation), self._vector_info(ts)

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        self._state, ts = self._step(self._state, jnp.asarray(actions, jnp.int32))
        info = self._vector_info(ts)
        done = np.asarray(ts.last())
        if done.any():
            info["final_obs"] = _numpy(ts.extras["final_observation"])
            info["_final_obs"] = done
        return (_numpy(ts.observation), np.asarray(ts.reward), np.asarray(ts.terminated),
                np.asarray(ts.truncated), info)

    def _vector_info(self, ts) -> dict[str, Any]:
        info = _info(ts)
        return {**info, **{f"_{k}": np.ones(self.num_envs, bool) for k in info}}
