"""Policy, critic and discriminator networks (flax.linen), selected by ``[network] kind``.

Every module here works on ONE observation; ``ActorCritic.apply`` and friends ``vmap`` them over a
batch. Two families:

- ``paper``: the paper's configuration matrix (per module: current position and pose, type,
  target position, facing and type; ``Observation.matrix``) through convolutions and dense
  layers to the flat action array (the paper's Fig. 7); fixed N.
- ``attention``: ours. Module and goal tokens through self-attention; a pairwise head scores every
  action (i, j, k, r) from the tokens of i and j, the face k, the roll r and the action's geometry
  (does the target cell hold a goal entry for i's type, how much closer does it bring i). It is
  permutation-equivariant in the modules and works for any N. ``head = "factored"`` replaces the
  pairwise head by ``FactoredHead`` (module logits, then target logits, composed exactly).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from envs import tables
from reconfig.core import moves
from train.config import NetworkConfig
from train.distributions import masked_logits

_FACE_DIRECTION = jnp.asarray(tables.FACE_DIRECTION)
_BODY_FACE = jnp.asarray(tables.BODY_FACE)


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """Static shape of an environment's observations: N, the roll axis and the type vocabulary."""

    n_modules: int
    n_rolls: int
    n_types: int

    @property
    def n_actions(self) -> int:
        return self.n_modules * self.n_modules * 6 * self.n_rolls


def env_spec(env) -> EnvSpec:
    """The ``EnvSpec`` of an ``envs.Env``."""
    return EnvSpec(env.n_modules, env.n_rolls, env.n_types)


def _body_face(rotations, facing):
    """Body face of each module that points along ``facing`` (its functional face), -1 if none."""
    face = jnp.take_along_axis(_BODY_FACE[rotations], jnp.maximum(facing, 0)[..., None], axis=-1)[..., 0]
    return jnp.where(facing >= 0, face, -1)


def _facing(faces, rotations):
    direction = jnp.take_along_axis(_FACE_DIRECTION[rotations], jnp.maximum(faces, 0)[..., None], axis=-1)[..., 0]
    return jnp.where(faces >= 0, direction, -1)


def action_geometry(obs, n_rolls: int, n_types: int):
    """Per-action features of one observation, each (N, N, 6, R) float32.

    ``goal``: the target cell of (i, j, k, r) holds a goal entry that i would satisfy there;
    ``closer``: decrease of i's L1 distance to its nearest unsatisfied goal cell of its type
    (scaled by 1/4); plus per-module flags broadcast over (j, k, r): ``satisfied`` (i already
    satisfies an entry) and ``blocking`` (i sits on a goal cell of an entry it does not satisfy).

    Both per-action features depend on the mover only through its type and its new facing, so
    they are tabulated per type (``n_types``) over the targets (j, k) and looked up: O(T N^2 G)
    work in fused reductions, no (N, N, 6, R, G) array.
    """
    pos, rot = obs.positions, obs.rotations
    faces = _body_face(rot, obs.facing)
    axis, target = moves.all_targets(pos, rot)  # (N_j, 6) docking direction and (N_j, 6, 3) cell of (j, k)
    new_rot = moves.all_turned(rot, axis, n_rolls)  # (N_i, N_j, 6, R)
    new_facing = _facing(faces[:, None, None, None], new_rot)  # (N_i, N_j, 6, R), -1 none
    same_type = obs.types[:, None] == obs.goal_types[None, :]  # (N_i, G)
    of_type = jnp.arange(n_types)[:, None] == obs.goal_types[None, :]  # (T, G)
    at_goal = jnp.all(target[:, :, None, :] == obs.goal_positions[None, None], axis=-1)  # (N_j, 6, G)
    # [t, j, k, f + 1]: a goal entry of type t at the target cell (j, k) accepts facing f (-1: none)
    accepts = (obs.goal_facing[:, None] < 0) | (obs.goal_facing[:, None] == jnp.arange(-1, 6)[None, :])  # (G, 7)
    goal_at = jnp.any(of_type[:, None, None, :, None] & at_goal[None, :, :, :, None] & accepts[None, None, None],
                      axis=3)  # (T, N_j, 6, 7)
    n = pos.shape[0]
    jk = (jnp.arange(n)[:, None, None], jnp.arange(6)[None, :, None])
    goal = goal_at[obs.types[:, None, None, None], jk[0][None], jk[1][None], new_facing + 1]  # (N_i, N_j, 6, R)

    here = jnp.all(pos[:, None, :] == obs.goal_positions[None], axis=-1)  # (N_i, G)
    faced_now = (obs.goal_facing[None, :] < 0) | (obs.facing[:, None] == obs.goal_facing[None, :])
    sat_pairs = here & same_type & faced_now
    satisfied = jnp.any(sat_pairs, axis=1)
    entry_done = jnp.any(sat_pairs, axis=0)  # (G,)
    blocking = jnp.any(here, axis=1) & ~satisfied
    open_goal = same_type & ~entry_done[None, :]  # (N_i, G): entries i could still fill
    big = 1_000
    d_now = jnp.min(jnp.where(open_goal, jnp.abs(pos[:, None, :] - obs.goal_positions[None]).sum(-1), big), axis=1)
    d_cell = jnp.abs(target[:, :, None, :] - obs.goal_positions[None, None]).sum(-1)  # (N_j, 6, G)
    open_of_type = of_type & ~entry_done[None, :]  # (T, G)
    d_type = jnp.min(jnp.where(open_of_type[:, None, None, :], d_cell[None], big), axis=-1)  # (T, N_j, 6)
    d_new = d_type[obs.types]  # (N_i, N_j, 6)
    closer = jnp.clip(d_now[:, None, None] - d_new, -4, 4).astype(jnp.float32) / 4.0
    shape = goal.shape
    return {
        "goal": goal.astype(jnp.float32),
        "closer": jnp.broadcast_to(closer[..., None], shape),
        "satisfied": jnp.broadcast_to(satisfied[:, None, None, None], shape).astype(jnp.float32),
        "blocking": jnp.broadcast_to(blocking[:, None, None, None], shape).astype(jnp.float32),
    }


class MLP(nn.Module):
    sizes: tuple[int, ...]

    @nn.compact
    def __call__(self, x):
        for size in self.sizes:
            x = nn.relu(nn.Dense(size)(x))
        return x


class PaperTorso(nn.Module):
    """Convolutions over the stacked current/target configuration matrices, then dense layers."""

    spec: EnvSpec
    channels: tuple[int, ...]
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs):
        x = obs.matrix[None, :, :, None]  # (1, N, 20, 1): current and target configuration per module
        for c in self.channels:
            x = nn.relu(nn.Conv(c, (3, 3))(x))
        return MLP(self.hidden)(x.reshape(-1))


class PaperActor(nn.Module):
    spec: EnvSpec
    channels: tuple[int, ...]
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs):
        return nn.Dense(self.spec.n_actions)(PaperTorso(self.spec, self.channels, self.hidden)(obs))


class PaperCritic(nn.Module):
    spec: EnvSpec
    channels: tuple[int, ...]
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs):
        return nn.Dense(1)(PaperTorso(self.spec, self.channels, self.hidden)(obs))[0]


class PaperShared(nn.Module):
    spec: EnvSpec
    channels: tuple[int, ...]
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs):
        h = PaperTorso(self.spec, self.channels, self.hidden)(obs)
        return nn.Dense(self.spec.n_actions)(h), nn.Dense(1)(h)[0]


class Block(nn.Module):
    width: int
    heads: int

    @nn.compact
    def __call__(self, x):
        y = nn.LayerNorm()(x)
        x = x + nn.MultiHeadDotProductAttention(num_heads=self.heads, qkv_features=self.width)(y, y)
        y = nn.LayerNorm()(x)
        return x + nn.Dense(self.width)(nn.relu(nn.Dense(2 * self.width)(y)))


class TokenTorso(nn.Module):
    """Module and goal tokens through ``layers`` self-attention blocks; returns (module tokens, pooled)."""

    spec: EnvSpec
    width: int
    layers: int
    heads: int

    @nn.compact
    def __call__(self, obs, geometry):
        flags = jnp.stack([geometry["satisfied"][:, 0, 0, 0], geometry["blocking"][:, 0, 0, 0]], axis=-1)
        modules = nn.Dense(self.width)(jnp.concatenate([obs.module_features, flags], axis=-1))
        goals = nn.Dense(self.width)(obs.goal_features)
        n = modules.shape[0]
        x = jnp.concatenate([modules, goals], axis=0)
        for _ in range(self.layers):
            x = Block(self.width, self.heads)(x)
        x = nn.LayerNorm()(x)
        return x[:n], jnp.mean(x, axis=0)


class PairwiseHead(nn.Module):
    """Score every action (i, j, k, r) from tokens h_i, h_j, the face, the roll and the geometry."""

    width: int

    @nn.compact
    def __call__(self, h, geometry):
        n_rolls = geometry["goal"].shape[-1]
        mover = nn.Dense(self.width)(h)[:, None, None, None, :]
        anchor = nn.Dense(self.width)(h)[None, :, None, None, :]
        face = self.param("face", nn.initializers.normal(0.1), (6, self.width))[None, None, :, None, :]
        roll = self.param("roll", nn.initializers.normal(0.1), (4, self.width))[:n_rolls][None, None, None, :, :]
        geo = jnp.stack([geometry[k] for k in ("goal", "closer", "satisfied", "blocking")], axis=-1)
        x = nn.relu(mover + anchor + face + roll + nn.Dense(self.width)(geo))
        x = nn.relu(nn.Dense(self.width)(x))
        return nn.Dense(1)(x)[..., 0].reshape(-1)


class GeometryScore(nn.Module):
    """``nn.Dense(1)`` of the action geometry's features stacked on a last axis, as a weighted
    sum of the feature arrays instead: the same parameters (``kernel`` (F, 1), ``bias`` (1,)) and
    values, without the (..., F) array (XLA built it and ran a matrix product of inner size F)."""

    @nn.compact
    def __call__(self, features):
        kernel = self.param("kernel", nn.initializers.lecun_normal(), (len(features), 1))
        bias = self.param("bias", nn.initializers.zeros_init(), (1,))
        return sum(kernel[f, 0] * x for f, x in enumerate(features)) + bias[0]


class FactoredHead(nn.Module):
    """The factorised policy (``[network] head = "factored"``): logits of the module i to move
    from h_i, and of its target (j, k, r) by a bilinear form of h_i with h_j plus face and roll
    embeddings, plus a linear term in the action's geometry. Composed exactly: the output is
    ``log p(i) + log p(j, k, r | i)``, each softmax restricted to its mask (modules with a legal
    move; module i's legal targets, both read from the flat ``mask``), so it is the log-probability
    of the factorised distribution over the legal actions (``finfo.min`` elsewhere). No hidden
    layer per action: (N, N, 6, R) scalars where ``PairwiseHead`` holds (N, N, 6, R, width)."""

    width: int

    @nn.compact
    def __call__(self, h, geometry, mask):
        n, n_rolls = h.shape[0], geometry["goal"].shape[-1]
        module = nn.Dense(1)(nn.relu(nn.Dense(self.width)(h)))[:, 0]  # (N,)
        query = nn.Dense(self.width)(h)  # (N_i, width)
        face = self.param("face", nn.initializers.normal(0.1), (6, self.width))
        roll = self.param("roll", nn.initializers.normal(0.1), (4, self.width))[:n_rolls]
        key = nn.Dense(self.width)(h)[:, None, None, :] + face[None, :, None, :] + roll[None, None, :, :]
        geo = GeometryScore(name="Dense_4")([geometry[k] for k in ("goal", "closer", "satisfied", "blocking")])
        target = jnp.einsum("iw,jkrw->ijkr", query, key) / jnp.sqrt(self.width) + geo
        rows = mask.reshape(n, -1)  # [i]: module i's targets
        log_module = jax.nn.log_softmax(masked_logits(module, jnp.any(rows, axis=1)))
        log_target = jax.nn.log_softmax(masked_logits(target.reshape(n, -1), rows), axis=1)
        return masked_logits((log_module[:, None] + log_target).reshape(-1), mask)


class AttentionActor(nn.Module):
    spec: EnvSpec
    width: int
    layers: int
    heads: int
    head: str = "pairwise"

    @nn.compact
    def __call__(self, obs):
        geometry = action_geometry(obs, self.spec.n_rolls, self.spec.n_types)
        h, _ = TokenTorso(self.spec, self.width, self.layers, self.heads)(obs, geometry)
        if self.head == "factored":
            return FactoredHead(self.width)(h, geometry, obs.action_mask)
        return PairwiseHead(self.width)(h, geometry)


class AttentionCritic(nn.Module):
    spec: EnvSpec
    width: int
    layers: int
    heads: int
    hidden: tuple[int, ...]

    def features(self, obs, geometry, pooled):
        """What the value MLP reads: the pooled token (``train.cost_to_go.CostCritic`` adds more)."""
        return pooled

    @nn.compact
    def __call__(self, obs):
        geometry = action_geometry(obs, self.spec.n_rolls, self.spec.n_types)
        _, pooled = TokenTorso(self.spec, self.width, self.layers, self.heads)(obs, geometry)
        return nn.Dense(1)(MLP(self.hidden)(self.features(obs, geometry, pooled)))[0]


class AttentionShared(nn.Module):
    spec: EnvSpec
    width: int
    layers: int
    heads: int
    hidden: tuple[int, ...]
    head: str = "pairwise"

    @nn.compact
    def __call__(self, obs):
        geometry = action_geometry(obs, self.spec.n_rolls, self.spec.n_types)
        h, pooled = TokenTorso(self.spec, self.width, self.layers, self.heads)(obs, geometry)
        if self.head == "factored":
            logits = FactoredHead(self.width)(h, geometry, obs.action_mask)
        else:
            logits = PairwiseHead(self.width)(h, geometry)
        return logits, nn.Dense(1)(MLP(self.hidden)(pooled))[0]


def _batched(module: nn.Module) -> Callable:
    return jax.vmap(module.apply, in_axes=(None, 0))


@dataclasses.dataclass(frozen=True)
class ActorCritic:
    """``init(key, obs) -> params`` for one example observation; ``apply(params, obs_batch) ->
    (logits (B, A), value (B,))``; ``logits(params, obs_batch)`` for the actor alone.

    Params are ``{"actor": ..., "critic": ...}`` or, with ``shared``, ``{"shared": ...}``.
    """

    init: Callable[[jax.Array, Any], dict]
    apply: Callable[[dict, Any], tuple[jax.Array, jax.Array]]
    logits: Callable[[dict, Any], jax.Array]


def _modules(cfg: NetworkConfig, spec: EnvSpec):
    if cfg.kind == "paper":
        args = (spec, cfg.channels, cfg.hidden)
        return PaperActor(*args), PaperCritic(*args), PaperShared(*args)
    actor = AttentionActor(spec, cfg.width, cfg.layers, cfg.heads, cfg.head)
    args = (spec, cfg.width, cfg.layers, cfg.heads, cfg.hidden)
    return actor, AttentionCritic(*args), AttentionShared(*args, cfg.head)


def make_actor_critic(cfg: NetworkConfig, spec: EnvSpec) -> ActorCritic:
    actor, critic, shared = _modules(cfg, spec)
    if cfg.shared:
        both = _batched(shared)

        def init(key, obs):
            return {"shared": shared.init(key, obs)}

        def apply(params, obs):
            return both(params["shared"], obs)

        return ActorCritic(init, apply, lambda params, obs: apply(params, obs)[0])
    pi, v = _batched(actor), _batched(critic)

    def init(key, obs):
        ka, kc = jax.random.split(key)
        return {"actor": actor.init(ka, obs), "critic": critic.init(kc, obs)}

    def logits(params, obs):
        return pi(params["actor"], obs)

    def apply(params, obs):
        return pi(params["actor"], obs), v(params["critic"], obs)

    return ActorCritic(init, apply, logits)


def make_q_network(cfg: NetworkConfig, spec: EnvSpec) -> tuple[Callable, Callable]:
    """A critic with one output per action (the actor architecture): ``(init, apply) -> (B, A)``."""
    q = _modules(cfg, spec)[0]
    return q.init, _batched(q)


class Discriminator(nn.Module):
    """GAIL's D(s, a) logit: the state through an MLP; the action embedded from the rows of the
    moved module i and the anchor j, learned face and roll embeddings and the action's geometry."""

    spec: EnvSpec
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, obs, action):
        rows = obs.module_features
        n, r = self.spec.n_modules, self.spec.n_rolls
        i, j, k, roll = action // (n * 6 * r), action // (6 * r) % n, action // r % 6, action % r
        geometry = action_geometry(obs, r, self.spec.n_types)
        geo = jnp.stack([geometry[g][i, j, k, roll] for g in ("goal", "closer", "satisfied", "blocking")])
        state = MLP(self.hidden)(jnp.concatenate([rows.reshape(-1), obs.goal_features.reshape(-1)]))
        act = jnp.concatenate(
            [rows[i], rows[j], nn.Embed(6, 16)(k), nn.Embed(4, 16)(roll), geo]
        )
        return nn.Dense(1)(MLP(self.hidden)(jnp.concatenate([state, nn.relu(nn.Dense(self.hidden[-1])(act))])))[0]


def make_discriminator(cfg: NetworkConfig, spec: EnvSpec) -> tuple[Callable, Callable]:
    """``(init(key, obs, action), apply(params, obs_batch, action_batch) -> logits (B,))``."""
    d = Discriminator(spec, cfg.hidden)
    return d.init, jax.vmap(d.apply, in_axes=(None, 0, 0))
