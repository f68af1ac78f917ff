"""``train.networks.action_geometry`` tabulated per type equals the direct (N, N, 6, R, G) form
it replaced, with and without rolls, on scrambles (many entries satisfied) and independent pairs."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from reconfig.core import generate, moves
from train.networks import _body_face, _facing, action_geometry


def _direct_geometry(obs, n_rolls: int):
    """The per-action features computed over every (i, j, k, r, g) at once (before issue 15)."""
    pos, rot = obs.positions, obs.rotations
    faces = _body_face(rot, obs.facing)
    axis, target = moves.all_targets(pos, rot)
    new_facing = _facing(faces[:, None, None, None], moves.all_turned(rot, axis, n_rolls))
    same_type = obs.types[:, None] == obs.goal_types[None, :]
    at_goal = jnp.all(target[:, :, None, :] == obs.goal_positions[None, None], axis=-1)
    facing_ok = (obs.goal_facing[None, None, None, None, :] < 0) | (new_facing[..., None] == obs.goal_facing)
    goal = jnp.any(same_type[:, None, None, None, :] & at_goal[None, :, :, None, :] & facing_ok, axis=-1)
    here = jnp.all(pos[:, None, :] == obs.goal_positions[None], axis=-1)
    faced_now = (obs.goal_facing[None, :] < 0) | (obs.facing[:, None] == obs.goal_facing[None, :])
    sat_pairs = here & same_type & faced_now
    open_goal = same_type & ~jnp.any(sat_pairs, axis=0)[None, :]
    d_now = jnp.min(jnp.where(open_goal, jnp.abs(pos[:, None, :] - obs.goal_positions[None]).sum(-1), 1_000), axis=1)
    d_new = jnp.abs(target[:, :, None, :] - obs.goal_positions[None, None]).sum(-1)
    d_new = jnp.min(jnp.where(open_goal[:, None, None, :], d_new[None], 1_000), axis=-1)
    closer = jnp.clip(d_now[:, None, None] - d_new, -4, 4).astype(jnp.float32) / 4.0
    return {"goal": goal.astype(jnp.float32), "closer": jnp.broadcast_to(closer[..., None], goal.shape)}


@pytest.mark.parametrize("rolls", [False, True])
def test_geometry_per_type_equals_the_direct_form(rolls):
    entries = (generate.make_suite("scramble", 7, 3, seed=4, depth=3, bounds=3, roll_actions=rolls)
               + generate.make_suite("independent", 7, 3, seed=4, bounds=3, roll_actions=rolls))
    env = envs.from_suite(entries)
    _, ts = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.key(0), 12))
    new = jax.jit(jax.vmap(lambda o: action_geometry(o, env.n_rolls, env.n_types)))(ts.observation)
    old = jax.jit(jax.vmap(lambda o: _direct_geometry(o, env.n_rolls)))(ts.observation)
    for name in ("goal", "closer"):
        np.testing.assert_array_equal(np.asarray(new[name]), np.asarray(old[name]), err_msg=name)
    assert 0 < float(new["goal"].mean()) < 1 and np.any(np.asarray(new["closer"]) > 0)
