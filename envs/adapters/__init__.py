"""Adapters that let other libraries' training code run ``envs.Env`` unchanged (docs/env.md):

- ``envs.adapters.brax.BraxEnv``: a ``brax.envs.Env`` for Brax's training wrappers.
- ``envs.adapters.jumanji.JumanjiEnv``: a Jumanji ``Environment`` with its specs.
- ``envs.adapters.gymnax.GymnaxEnv``: a gymnax ``Environment``, ``reset(key, params)`` /
  ``step(key, state, action, params)``.
- ``envs.adapters.gymnasium.GymnasiumEnv`` / ``GymnasiumVectorEnv``: NumPy in and out for non-JAX
  users (one env, or a jitted, vmapped batch).

Each imports its library, an optional extra (``pip install -e ".[gymnasium]"`` etc.; brax is a
dependency). The action is the flat action index; the legal-action mask is in the observation
(``action_mask``), where the library has no place for it. An ``actions = "factored"`` env's
observation is given in the dense form (``Observation``, its mask composed each step).
"""

from __future__ import annotations

import dataclasses

import jax

from envs.env import Env
from envs.observation import Observation


def observation_shapes(env: Env) -> dict[str, jax.ShapeDtypeStruct]:
    """Shape and dtype of each observation field of ``env`` (dense form), without running it."""
    return jax.eval_shape(lambda key: as_dict(env.reset(key)[1].observation), jax.random.PRNGKey(0))


def as_dict(obs) -> dict[str, jax.Array]:
    """An observation (either form) as a plain dict of the dense ``Observation``'s fields (for
    libraries that want mappings)."""
    obs = obs.dense()
    return {f.name: getattr(obs, f.name) for f in dataclasses.fields(Observation)}
