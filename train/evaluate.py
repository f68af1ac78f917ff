"""Evaluate a policy on a whole suite at once: every task is one lane of a single vmapped, jitted
greedy rollout (no Python loop over tasks). Reports success, moves, the per-step reward curve and,
where a search planner finishes, the gap to its plan length."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import state as st
from envs.bank import bank_from_tasks
from envs.env import Env
from reconfig.core import moves
from reconfig.core.task import SuiteEntry, Task
from train.distributions import MaskedCategorical


@struct.dataclass
class FixedTask:
    """A task source that always gives the same task (one lane of a suite)."""

    task: st.TaskArrays

    def sample(self, key: jax.Array) -> st.TaskArrays:
        return self.task


def revisit_mask(positions, rotations, history_p, history_q, seen, n_rolls: int) -> jax.Array:
    """(A,) bool: False for the legal moves whose resulting configuration is one of the ``seen``
    entries of the history (T, N, 3) / (T, N). Moves change only the mover, so an entry that
    differs from the present in exactly one module i blocks just the moves of i onto that
    entry's cell and pose: T * N * 6 * R work a step, not T * N * N * 6 * R. (An entry equal to
    the present blocks nothing: no legal move leaves the configuration as it is.)"""
    n, steps = positions.shape[0], history_p.shape[0]
    differs = jnp.any(history_p != positions[None], axis=-1) | (history_q != rotations[None])  # (T, N)
    one = seen & (jnp.sum(differs, axis=1) == 1)  # (T,)
    mover = jnp.argmax(differs, axis=1)  # (T,)
    cell, pose = history_p[jnp.arange(steps), mover], history_q[jnp.arange(steps), mover]  # (T, 3), (T,)
    direction, target = moves.all_targets(positions, rotations)  # (N_j, 6), (N_j, 6, 3)
    turned = moves.all_turned(rotations, direction, n_rolls)  # (N_i, N_j, 6, R)
    lands = one[:, None, None] & jnp.all(target[None] == cell[:, None, None], axis=-1)  # (T, N_j, 6)
    hit = lands[..., None] & (turned[mover] == pose[:, None, None, None])  # (T, N_j, 6, R)
    blocked = jnp.zeros((n,) + hit.shape[1:], jnp.int32).at[mover].add(hit)  # (N_i, N_j, 6, R)
    return (blocked == 0).reshape(-1)


def episodes(env: Env, logits_fn: Callable, params, tasks: st.TaskArrays, key: jax.Array, max_steps: int,
             no_revisit: bool = True):
    """Greedy episodes of all ``tasks`` (stacked TaskArrays, M lanes) for ``max_steps`` steps.
    With ``no_revisit`` moves back to a configuration already visited in the episode are masked
    (while another legal move exists), so a deterministic policy cannot cycle.

    Returns arrays: ``actions`` (M, T) flat, ``rewards`` (M, T) (0 once finished), ``distance``
    (M, T + 1), ``active`` (M, T) (the step was taken), ``solved`` (M,), ``moves`` (M,).
    """

    def one(task, key):
        lane = env.replace(source=FixedTask(task))
        state, ts = lane.reset(key)

        def step(carry, _):
            state, obs, done, hist_p, hist_q, seen, t = carry
            hist_p, hist_q, seen = hist_p.at[t].set(state.positions), hist_q.at[t].set(state.rotations), seen.at[t].set(True)
            logits = logits_fn(params, jax.tree.map(lambda x: x[None], obs))[0]
            mask = obs.action_mask
            if no_revisit:
                allowed = mask & revisit_mask(state.positions, state.rotations, hist_p, hist_q, seen, env.n_rolls)
                mask = jnp.where(jnp.any(allowed), allowed, mask)
            action = MaskedCategorical.create(logits, mask).mode()
            nxt, ts = lane.step(state, action)
            keep = ~done
            state = jax.tree.map(lambda a, b: jnp.where(keep, a, b), nxt, state)
            obs = jax.tree.map(lambda a, b: jnp.where(keep, a, b), ts.observation, obs)
            out = {"action": action, "reward": jnp.where(keep, ts.reward, 0.0), "active": keep,
                   "distance": state.distance, "solved": ts.extras["solved"] & keep}
            return (state, obs, done | ts.last(), hist_p, hist_q, seen, t + 1), out

        n = state.positions.shape[0]
        init = (state, ts.observation, ts.extras["solved"], jnp.zeros((max_steps, n, 3), jnp.int32),
                jnp.zeros((max_steps, n), jnp.int32), jnp.zeros(max_steps, bool), jnp.int32(0))
        _, out = jax.lax.scan(step, init, None, length=max_steps)
        solved = ts.extras["solved"] | jnp.any(out["solved"])
        first = jnp.concatenate([state.distance[None], out["distance"]])
        return {"actions": out["action"], "rewards": out["reward"], "active": out["active"],
                "distance": first, "solved": solved, "moves": jnp.sum(out["active"])}

    m = tasks.types.shape[0]
    return jax.vmap(one)(tasks, jax.random.split(key, m))


def evaluate(env: Env, logits_fn: Callable, params, tasks: Sequence[Task | SuiteEntry], *,
             max_steps: int | None = None, seed: int = 0, no_revisit: bool = True) -> dict[str, np.ndarray]:
    """Host arrays of ``episodes`` for a list of tasks, in the env's type vocabulary."""
    items = [t.task if isinstance(t, SuiteEntry) else t for t in tasks]
    bank = bank_from_tasks(items, env.type_names)
    steps = env.params.max_steps if max_steps is None else max_steps
    run = jax.jit(episodes, static_argnums=(1, 5, 6))
    out = run(env, logits_fn, params, bank.tasks, jax.random.PRNGKey(seed), steps, no_revisit)
    return jax.tree.map(np.asarray, out)


def summary(result: dict[str, np.ndarray], reference_moves: Sequence[int | None] = ()) -> dict[str, float]:
    """Success rate, mean moves of solved tasks, and the mean ratio of moves to the reference
    planner's where both solved (``gap`` = ratio - 1)."""
    solved = result["solved"]
    moves = result["moves"]
    out = {"tasks": int(solved.size), "success_rate": float(solved.mean()),
           "mean_moves": float(moves[solved].mean()) if solved.any() else float("nan")}
    pairs = [(int(moves[m]), ref) for m, ref in enumerate(reference_moves) if ref and solved[m]]
    if pairs:
        out["reference_tasks"] = len(pairs)
        out["mean_reference_moves"] = float(np.mean([r for _, r in pairs]))
        out["mean_policy_moves_on_those"] = float(np.mean([p for p, _ in pairs]))
        out["gap"] = out["mean_policy_moves_on_those"] / out["mean_reference_moves"] - 1.0
    return out


def reward_curve(result: dict[str, np.ndarray]) -> np.ndarray:
    """Mean per-step reward over the tasks still running at each step (NaN once all finished)."""
    active = result["active"]
    total = np.where(active, result["rewards"], 0.0).sum(axis=0)
    count = active.sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)
