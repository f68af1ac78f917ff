"""Expert (observation, action) pairs for behaviour cloning and GAIL: from a suite's reference
plans, from an expert file of ``reconfig.core.experts`` (``imitation.expert``), or from walks generated
on the device.

The paper's expert is a random walk away from the goal, reversed; suites made by scrambling carry
it as ``reference_plan``. Each plan is replayed with the NumPy rules (so a bad plan is an error,
not silent training data) and every (state, action) pair becomes an observation of the JAX env.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from envs import state as st
from envs.generator import make_bank
from reconfig.core import moves, rules
from reconfig.core.experts import load_experts
from reconfig.core.task import SuiteEntry


def pairs_from_plans(entries: Sequence[SuiteEntry]):
    """Host arrays of every (state, action) of the entries' reference plans: task index (M,),
    positions (M, N, 3), rotations (M,N), steps (M,), flat actions (M,)."""
    index, positions, rotations, steps, actions = [], [], [], [], []
    for t, entry in enumerate(entries):
        if entry.reference_plan is None:
            continue
        task = entry.task
        state = rules.State.of(task)
        for s, action in enumerate(entry.reference_plan):
            index.append(t)
            positions.append(state.positions)
            rotations.append(state.rotations)
            steps.append(s)
            actions.append(rules.flat_index(task, action))
            state = rules.apply(task, state, action)
    if not actions:
        raise ValueError("no suite entry has a reference plan to imitate")
    return (np.array(index), np.array(positions), np.array(rotations), np.array(steps), np.array(actions))


def dataset(env, entries: Sequence[SuiteEntry]) -> dict:
    """``{"obs": Observation batch, "action": (M,) int32}`` on the device for ``env``."""
    return observations(env, [e.task for e in entries], *pairs_from_plans(entries))


def from_file(env, path) -> dict:
    """Expert pairs of a ``reconfig-experts/1`` file (``reconfig.core.experts``: A*, greedy or walks)."""
    data = load_experts(path)
    tasks = [data.task(t) for t in range(data.n_tasks)]
    if tasks and tasks[0].n_modules != env.n_modules:
        raise ValueError(f"{path}: {tasks[0].n_modules}-module tasks, the env has {env.n_modules}")
    return observations(env, tasks, *data.pairs())


def observations(env, tasks, index, positions, rotations, steps, actions) -> dict:
    """Observations of (task index, positions, rotations, step) states and their flat actions."""
    if len(actions) == 0:
        raise ValueError("no expert (state, action) pairs")
    bank = st.bank_arrays(tasks, env.type_names)
    tasks = jax.tree.map(lambda x: x[index], bank)
    obs = jax.jit(jax.vmap(env.observation_of))(
        tasks, jnp.asarray(positions, jnp.int32), jnp.asarray(rotations, jnp.int32), jnp.asarray(steps, jnp.int32)
    )
    legal = np.asarray(obs.allows(jnp.asarray(actions, jnp.int32)))
    if not legal.all():
        raise ValueError(f"{int((~legal).sum())} expert actions are illegal in the JAX env's mask")
    return {"obs": obs, "action": jnp.asarray(actions, jnp.int32)}


def from_walks(env, key: jax.Array, count: int) -> dict:
    """Expert pairs of ``count`` fresh reversed random walks of the env's ``WalkGenerator``."""
    _bank, walks = make_bank(env.source, key, count)
    n, rolls = env.n_modules, env.n_rolls

    def replay(task, plan):
        def step(carry, xs):
            p, q = carry
            t, action = xs
            obs = env.observation_of(task, p, q, t)
            i, j, k, r, _ = moves.decode(jnp.maximum(action, 0), n, rolls)
            p2, q2 = moves.apply(p, q, i, j, k, r)
            go = action >= 0
            return (jnp.where(go, p2, p), jnp.where(go, q2, q)), obs

        _, obs = jax.lax.scan(step, (task.positions, task.rotations), (jnp.arange(plan.shape[0]), plan))
        return obs

    obs = jax.jit(jax.vmap(replay))(walks.task, walks.plan)
    valid = np.flatnonzero(np.asarray(walks.plan).reshape(-1) >= 0)
    flat = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:])[valid], obs)
    actions = jnp.asarray(np.asarray(walks.plan).reshape(-1)[valid], jnp.int32)
    if not bool(np.asarray(flat.allows(actions)).all()):
        raise ValueError("a generated expert action is illegal in the env's mask")
    return {"obs": flat, "action": actions}
