"""The reconfiguration environment: pure ``reset(key)`` and ``step(state, action)`` (Jumanji
style), safe under ``jit``, ``vmap`` and ``lax.scan``, with static shapes fixed by the number of
modules N and the roll setting."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import factored
from envs import state as st
from envs.bank import StartWords, TaskBank, bank_from_tasks, check_compatible, tasks_of
from envs.observation import Observation, observe
from reconfig.core import lattice, moves
from reconfig.core.task import SuiteEntry, Task, load_suite, load_task

#: ``arm_mask_fn(task, positions, rotations) -> (A,) bool``: moves the arm can execute.
ArmMaskFn = Callable[[st.TaskArrays, jax.Array, jax.Array], jax.Array]


@struct.dataclass
class EnvParams:
    """Episode length and reward weights. Per step, with d the unsatisfied goal entries after the
    move and N the module count: ``-distance_weight * d / N + progress_weight * (d_before - d)
    + success_bonus * solved - step_cost - illegal_penalty * illegal``."""

    max_steps: int = 100
    distance_weight: float = 1.0
    progress_weight: float = 0.0
    success_bonus: float = 1.0
    step_cost: float = 0.01
    illegal_penalty: float = 1.0


@struct.dataclass
class TimeStep:
    """One step's outcome. ``discount`` is 0 at termination (solved, or no legal action left)
    and 1 otherwise, truncation at ``max_steps`` included, so bootstrapping stays right.
    ``extras``: ``illegal`` (the action was a no-op), ``solved``, ``distance``, ``dead_end``."""

    observation: Observation
    reward: jax.Array
    discount: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    extras: dict[str, Any]

    def last(self) -> jax.Array:
        """True where the episode ended here (terminated or truncated)."""
        return self.terminated | self.truncated


class Env(struct.PyTreeNode):
    """Environment over a task source (a ``TaskBank`` or a ``generator.WalkGenerator``: anything
    with ``sample(key) -> TaskArrays``). A pytree: pass it as a jit argument to keep a large bank
    out of the compiled constants. ``actions`` (``envs.factored.ACTION_FORMS``) picks how the
    rules are evaluated: ``"dense"`` (``envs.mask``, N <= 32) or ``"factored"`` (module mask and
    target masks, any N); the flat actions, the masks and every step are the same."""

    source: Any
    params: EnvParams
    n_modules: int = struct.field(pytree_node=False)
    roll_actions: bool = struct.field(pytree_node=False)
    type_names: tuple[str, ...] = struct.field(pytree_node=False)
    arm_mask_fn: ArmMaskFn | None = struct.field(pytree_node=False, default=None)
    actions: str = struct.field(pytree_node=False, default="dense")

    @property
    def n_rolls(self) -> int:
        return lattice.n_rolls(self.roll_actions)

    @property
    def action_shape(self) -> tuple[int, int, int, int]:
        """(N, N, 6, R) view of the flat action index."""
        return (self.n_modules, self.n_modules, 6, self.n_rolls)

    @property
    def num_actions(self) -> int:
        return self.n_modules * self.n_modules * 6 * self.n_rolls

    @property
    def n_types(self) -> int:
        return len(self.type_names)

    @property
    def keeps_neighbourhood(self) -> bool:
        """Whether states carry their ``factored.Neighbourhood`` and ``st.GoalStatus`` (the
        factorised form without an arm mask, whose steps are O(N) but for R5)."""
        return self.actions == "factored" and self.arm_mask_fn is None

    def over(self, source) -> Env:
        """This env drawing its tasks from ``source``; a ``TaskBank`` gets its ``StartWords``
        where the env keeps them (``TaskBank.with_starts``), so resets look nothing up."""
        if self.keeps_neighbourhood and isinstance(source, TaskBank) and source.starts is None:
            source = source.with_starts()
        return self.replace(source=source)

    def observation_of(
        self, task: st.TaskArrays, positions: jax.Array, rotations: jax.Array, steps: jax.Array | int = 0,
        neighbourhood: factored.Neighbourhood | None = None, goals: st.GoalStatus | None = None,
    ) -> Observation:
        """The observation of any configuration of ``task`` (e.g. expert states);
        ``neighbourhood`` and ``goals`` as in ``observe``."""
        arm = None if self.arm_mask_fn is None else self.arm_mask_fn(task, positions, rotations)
        return observe(
            task, positions, rotations, n_types=self.n_types, n_rolls=self.n_rolls,
            steps=steps, max_steps=self.params.max_steps, arm_mask=arm, actions=self.actions,
            neighbourhood=neighbourhood, goals=goals,
        )

    def observe(self, state: st.EnvState) -> Observation:
        return self.observation_of(state.task, state.positions, state.rotations, state.steps, state.neighbourhood,
                                   state.goals)

    def init_state(self, key: jax.Array) -> st.EnvState:
        """A fresh episode's state (``stuck`` and ``moves`` are set from its observation by
        ``observed`` in ``reset``; ``neighbourhood`` and ``goals`` are taken from the bank's
        ``StartWords`` where the env keeps them and the bank has them (``over``), else derived)."""
        key, draw = jax.random.split(key)
        keeps = self.keeps_neighbourhood
        if isinstance(self.source, TaskBank):
            task, start = self.source.sample_start(draw)
        else:
            task, start = self.source.sample(draw), None
        if start is None and keeps:
            start = StartWords.of(task)
        goals = st.GoalStatus.of(task, task.positions, task.rotations) if start is None else start.goals
        return st.EnvState(
            task=task,
            positions=task.positions,
            rotations=task.rotations,
            steps=jnp.int32(0),
            distance=goals.distance,
            stuck=jnp.bool_(False),
            key=key,
            neighbourhood=start.neighbourhood if keeps else None,
            goals=goals if keeps else None,
        )

    def observed(self, state: st.EnvState, obs: Observation) -> st.EnvState:
        """``state`` with what its observation ``obs`` says: ``stuck``, and ``moves`` where the
        observation carries them (``FactoredObservation``)."""
        return state.replace(stuck=~obs.any_legal(), moves=getattr(obs, "moves", None))

    def reset(self, key: jax.Array) -> tuple[st.EnvState, TimeStep]:
        state = self.init_state(key)
        obs = self.observe(state)
        state = self.observed(state, obs)
        zero = jnp.float32(0.0)
        no = jnp.bool_(False)
        extras = {"illegal": no, "solved": state.distance == 0, "distance": state.distance, "dead_end": state.stuck}
        return state, TimeStep(obs, zero, jnp.float32(1.0), no, no, extras)

    def transition(self, state: st.EnvState, action: jax.Array):
        """The move without the observation: ``(next_state, reward, terminated, truncated,
        extras)``; ``next_state.moves`` is ``None`` until ``observed``. The move is checked
        against ``state.moves`` where the state carries them (O(N)), else against the rules;
        a carried ``neighbourhood`` and ``goals`` are moved with the module (O(N),
        ``Neighbourhood.moved``; O(G), ``GoalStatus.moved``).
        Without an arm mask ``stuck`` cannot change (a legal move leaves its inverse legal, an
        illegal one changes nothing); with one it is recomputed from the next mask."""
        n, p = self.n_modules, self.params
        i, j, k, r, in_range = moves.decode(action, n, self.n_rolls)
        if state.moves is None:
            allowed = factored.action_rules(self.actions)[1](state.positions, state.rotations, state.task.bounds, i, j, k)
        else:
            allowed = factored.words_allow(state.moves, state.positions, state.rotations, i, j, k)
        legal = in_range & allowed
        moved_p, moved_q = moves.apply(state.positions, state.rotations, i, j, k, r)
        legal, moved_p, moved_q = factored.kept((legal, moved_p, moved_q))  # read by every select below
        positions = jnp.where(legal, moved_p, state.positions)
        rotations = jnp.where(legal, moved_q, state.rotations)
        near, goals = state.neighbourhood, state.goals
        if near is not None:
            near = select(legal, near.moved(state.positions, i, moved_p[i]), near)
        if goals is None:
            dist = st.distance(state.task, positions, rotations)
        else:
            goals = select(legal, goals.moved(state.task, state.positions, i, moved_p[i], moved_q[i]), goals)
            goals = factored.kept(goals)  # its sum alone: fused, the state's selects rode along (H200 0.36 ms)
            dist = goals.distance
        solved = dist == 0
        steps = state.steps + 1
        if self.arm_mask_fn is None:
            stuck = state.stuck  # a stuck state allows no move; any other keeps one (reversibility)
        else:
            stuck = ~self.observation_of(state.task, positions, rotations).any_legal()
        terminated = solved | stuck
        truncated = (steps >= p.max_steps) & ~terminated
        reward = (
            -p.distance_weight * dist.astype(jnp.float32) / n
            + p.progress_weight * (state.distance - dist).astype(jnp.float32)
            + p.success_bonus * solved.astype(jnp.float32)
            - p.step_cost
            - p.illegal_penalty * (~legal).astype(jnp.float32)
        ).astype(jnp.float32)
        key, _ = jax.random.split(state.key)
        nxt = state.replace(positions=positions, rotations=rotations, steps=steps, distance=dist, stuck=stuck, key=key,
                            moves=None, neighbourhood=near, goals=goals)
        extras = {"illegal": ~legal, "solved": solved, "distance": dist, "dead_end": stuck & ~solved}
        return nxt, reward, terminated, truncated, extras

    def step(self, state: st.EnvState, action: jax.Array) -> tuple[st.EnvState, TimeStep]:
        """Apply flat action ``action`` (an illegal one is a no-op with a penalty)."""
        nxt, reward, terminated, truncated, extras = self.transition(state, action)
        obs = self.observe(nxt)
        nxt = self.observed(nxt, obs)  # its moves; stuck stays what transition gave (the same mask)
        discount = jnp.where(terminated, 0.0, 1.0).astype(jnp.float32)
        return nxt, TimeStep(obs, reward, discount, terminated, truncated, extras)


def select(flag: jax.Array, when_true, when_false):
    """``when_true`` where ``flag``, else ``when_false``, leaf by leaf."""
    return jax.tree.map(lambda a, b: jnp.where(flag, a, b), when_true, when_false)


def from_bank(
    bank, *, n_modules: int, roll_actions: bool, type_names: Sequence[str],
    params: EnvParams | None = None, arm_mask_fn: ArmMaskFn | None = None, actions: str = "dense",
) -> Env:
    """An environment that draws each episode's task from ``bank`` (a ``TaskBank``, or any
    source whose ``tasks`` or ``goals`` stack its task arrays)."""
    stacked = bank.tasks if hasattr(bank, "tasks") else bank.goals
    factored.check_size(n_modules, int(np.max(np.asarray(stacked.bounds))), actions)
    env = Env(None, params or EnvParams(), n_modules, roll_actions, tuple(type_names), arm_mask_fn, actions)
    return env.over(bank)


def from_suite(
    path_or_tasks: str | os.PathLike | Sequence[Task | SuiteEntry], *,
    params: EnvParams | None = None, arm_mask_fn: ArmMaskFn | None = None, actions: str = "dense",
) -> Env:
    """An environment that draws a task of a suite (a ``reconfig-suite/1`` file, or a list of
    tasks or suite entries) uniformly at every reset. All tasks must share N and roll setting;
    ``actions`` as in ``Env``."""
    if isinstance(path_or_tasks, (str, os.PathLike)):
        _name, entries = load_suite(path_or_tasks)
        path_or_tasks = entries
    tasks = tasks_of(path_or_tasks)
    n, roll = check_compatible(tasks)
    names = st.type_vocabulary(tasks)
    return from_bank(
        bank_from_tasks(tasks, names), n_modules=n, roll_actions=roll, type_names=names,
        params=params, arm_mask_fn=arm_mask_fn, actions=actions,
    )


def from_task(
    task: Task | str | os.PathLike, *, params: EnvParams | None = None, arm_mask_fn: ArmMaskFn | None = None,
    actions: str = "dense",
) -> Env:
    """An environment whose every reset starts ``task`` (a ``Task`` or a task file path)."""
    if not isinstance(task, Task):
        task = load_task(task)
    return from_suite([task], params=params, arm_mask_fn=arm_mask_fn, actions=actions)
