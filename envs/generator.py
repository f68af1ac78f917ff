"""On-device task generator: the paper's reversed random walk. From a solved goal configuration,
take f random legal moves (f drawn per task); the end is the start and the reversed inverse
moves are the expert plan. Pure JAX, no host callbacks.

Every reset through it costs ``max_depth`` mask evaluations; under ``AutoReset`` in a vmapped
batch every step pays that (both branches run). For training at speed, refresh a ``TaskBank``
with ``make_bank`` every so often and step an env over the bank.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
from flax import struct

from envs import factored, tables
from envs import mask as masks
from envs import state as st
from envs.bank import TaskBank, check_compatible, tasks_of
from envs.env import ArmMaskFn, Env, EnvParams, from_bank
from envs.wrappers import pick_legal
from reconfig.core import lattice, moves, rules
from reconfig.core.task import SuiteEntry, Task


@struct.dataclass
class Walk:
    """A generated task: ``task`` starts at the walk's end; ``plan`` (max_depth,) holds the flat
    expert actions in execution order, -1 after ``length`` of them; ``depth`` the f drawn."""

    task: st.TaskArrays
    plan: jax.Array
    length: jax.Array
    depth: jax.Array


def invertible(positions: jax.Array, rotations: jax.Array, n_rolls: int) -> jax.Array:
    """(N, N, 6, R) bool: moves whose exact inverse (position and pose) exists afterwards. A roll
    r != 0 about axis a can only be undone by docking back along a, which needs a module next to
    the old cell along a or -a."""
    words = masks.offset_words(positions)
    occupied = jnp.sum(words & tables.FACE_MASK, axis=1, dtype=jnp.int32)  # (N,) face bits
    axis = moves.all_docking(rotations)  # (N, 6): [j, k] -> a
    opposite = jnp.asarray(tables.OPPOSITE)[axis]
    along = ((occupied[:, None, None] >> axis[None]) | (occupied[:, None, None] >> opposite[None])) & 1
    ok = jnp.broadcast_to((along != 0)[..., None], along.shape + (n_rolls,))
    return ok | (jnp.arange(n_rolls) == 0)


class WalkGenerator(struct.PyTreeNode):
    """Task source (``sample(key) -> TaskArrays``) of reversed random walks from ``goals``: a
    stack of task arrays whose start configuration satisfies their goal; ``actions`` as in
    ``envs.Env`` (how the legal mask of each walk step is computed)."""

    goals: st.TaskArrays
    min_depth: int = struct.field(pytree_node=False)
    max_depth: int = struct.field(pytree_node=False)
    n_rolls: int = struct.field(pytree_node=False)
    actions: str = struct.field(pytree_node=False, default="dense")

    def walk(self, key: jax.Array) -> Walk:
        """One task: f in [min_depth, max_depth] random legal invertible moves, never the same
        module twice in a row while another can move; ends at the last state off the goal."""
        goal_key, depth_key, walk_key = jax.random.split(key, 3)
        goal = jax.tree.map(lambda x: x[jax.random.randint(goal_key, (), 0, x.shape[0])], self.goals)
        depth = jax.random.randint(depth_key, (), self.min_depth, self.max_depth + 1)
        n, rolls = goal.positions.shape[0], self.n_rolls
        legal_mask = factored.action_rules(self.actions)[0]

        def body(carry, xs):
            p, q, last, end_p, end_q, end_len = carry
            t, u = xs
            allowed = legal_mask(p, q, goal.bounds, rolls) & invertible(p, q, rolls)
            other = allowed & (jnp.arange(n) != last)[:, None, None, None]
            allowed = jnp.where(jnp.any(other), other, allowed).reshape(-1)
            action = pick_legal(u, allowed)
            i, j, k, r, _ = moves.decode(action, n, rolls)
            go = (t < depth) & allowed[action]
            p2, q2 = moves.apply(p, q, i, j, k, r)
            inverse = moves.inverse(p, q, p2, q2, i, rolls)
            p2, q2 = jnp.where(go, p2, p), jnp.where(go, q2, q)
            off_goal = go & (st.distance(goal, p2, q2) > 0)
            end_p, end_q = jnp.where(off_goal, p2, end_p), jnp.where(off_goal, q2, end_q)
            end_len = jnp.where(off_goal, t + 1, end_len)
            return (p2, q2, jnp.where(go, i, last), end_p, end_q, end_len), jnp.where(go, inverse, -1)

        steps = jnp.arange(self.max_depth)
        init = (goal.positions, goal.rotations, jnp.int32(-1), goal.positions, goal.rotations, jnp.int32(0))
        (_, _, _, end_p, end_q, length), inverses = jax.lax.scan(
            body, init, (steps, jax.random.uniform(walk_key, (self.max_depth,)))
        )
        back = length - 1 - steps
        plan = jnp.where(back >= 0, inverses[jnp.maximum(back, 0)], -1)
        return Walk(goal.replace(positions=end_p, rotations=end_q), plan, length, depth)

    def sample(self, key: jax.Array) -> st.TaskArrays:
        return self.walk(key).task


def solved_configuration(item: Task | SuiteEntry) -> Task:
    """The task started from a configuration that satisfies its goal: the task itself if solved,
    else its suite entry's reference plan applied (NumPy reference)."""
    task = item.task if isinstance(item, SuiteEntry) else item
    state = rules.State.of(task)
    if rules.solved(task, state):
        return task
    plan = item.reference_plan if isinstance(item, SuiteEntry) else None
    if plan is None:
        raise ValueError(f"task {task.name} is not solved and has no reference plan to reach its goal")
    state = rules.replay(task, plan)[-1]
    if not rules.solved(task, state):
        raise ValueError(f"task {task.name}: its reference plan does not reach the goal")
    return task.with_state(state.positions, state.rotations)


def from_generator(
    goals: Sequence[Task | SuiteEntry], min_depth: int, max_depth: int, *,
    params: EnvParams | None = None, arm_mask_fn: ArmMaskFn | None = None, actions: str = "dense",
) -> Env:
    """An environment whose every reset is a fresh reversed random walk of f in
    [min_depth, max_depth] moves from one of ``goals`` (solved tasks, or entries with plans);
    ``actions`` as in ``envs.Env``."""
    if not 1 <= min_depth <= max_depth:
        raise ValueError(f"need 1 <= min_depth <= max_depth, got {min_depth}, {max_depth}")
    tasks = [solved_configuration(g) for g in goals]
    n, roll = check_compatible(tasks_of(tasks))
    names = st.type_vocabulary(tasks)
    source = WalkGenerator(st.bank_arrays(tasks, names), min_depth, max_depth,
                           lattice.n_rolls(roll), actions)
    return from_bank(source, n_modules=n, roll_actions=roll, type_names=names, params=params,
                     arm_mask_fn=arm_mask_fn, actions=actions)


def make_bank(generator: WalkGenerator, key: jax.Array, count: int) -> tuple[TaskBank, Walk]:
    """``count`` fresh walks at once (vmapped) as a ``TaskBank``, with their expert plans."""
    walks = jax.vmap(generator.walk)(jax.random.split(key, count))
    return TaskBank(walks.task), walks
