"""Arm-feasibility mask: the moves that the walking arm cannot execute from any single foothold.

A move ``(i, j, k, r)`` is executed by one transfer (``reconfig.arm.handling``): from a foothold
(free face of a module other than ``i``) the tool latches a free face ``d`` of ``i``, pulls the
module out along ``d`` (P1), carries it to P2 one cell off the target along a free direction
``e``, pushes it in and lets go. Here a move is *feasible* when some foothold and some grasp
face reach all six key tool poses (pre-grasp, grasp, P1, P2, dock, post-dock) within the joint
limits by the closed-form IK, with the faces and cells involved free, as the handling requires.
It is a necessary condition of a single transfer: carry paths, link collisions and relays
(put down elsewhere, walk, regrasp) are not considered, so the physics validator and the
handling remain the judges of a whole plan.

Reach is tabulated once in the base frame (``reach_table``); ``feasibility_mask`` evaluates the
mask of one configuration in JAX, shaped like the env's action mask, and ``arm_mask_fn`` wraps
it with the signature ``envs`` takes as its optional extra mask (``with_arm_mask`` puts it on an
env: TOML ``env.arm_mask``). ``StateReach`` is the same mask in NumPy, one move at a time (for
searches that check only the moves they push). ``ArmAwareModel`` is the search planners' move
model restricted to the moves the mask keeps, or (``relays``, the default) that one of the
relays the handling tries gets through (the relay and then the move each kept by the mask), and
not forbidden (moves the handling found it cannot execute).

Relation to the handling (tested on small tasks, ``tests/arm/test_feasibility.py``): the mask is
exact about reach (the roll joints J1 and J5 span two turns, so the base and tool frames' turn
about their z axes does not matter); it is **conservative** in that a move it masks out can
still be executed by relays (put down elsewhere, regrasp): ``ArmAwareModel`` keeps those that
one relay gets through, as the handling would try them (two nested relays it does not
consider); it is **optimistic** in that a move it keeps can fail: the foothold may not be
reachable by walking (the mask takes every free face as a foothold), and carry paths, IK
branches along the lines and link collisions are not checked. Every move the handling executes
in one transfer is kept, and with ``relays`` every move it executes with one relay.
``ArmAwareModel.confirmed`` narrows the optimism about relays for the moves a search commits to
(greedy): it asks the handling's own transfer planning of the move after one relay
(``handling.plans``: carry paths, grasp and dock lines, link collisions), leaving out the walks.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from reconfig.arm import handling
from reconfig.arm.reach import (  # noqa: F401  (re-exported: the tables and StateReach)
    BASE_ROTATIONS,
    LOCAL_DIRECTION,
    ROLLED_DIRECTION,
    SHIFTS,
    WINDOW,
    StateReach,
    reach_table,
    world_reach_table,
)
from reconfig.arm.transfer import Scenes
from reconfig.core import lattice, moves, rules
from reconfig.core.successors import MoveModel
from reconfig.core.task import Task


def _occupied(cells, positions, skip=None):
    """``cells`` (..., 3) occupied by a module (other than index ``skip`` (...,) if given)."""
    same = jnp.all(cells[..., None, :] == positions, axis=-1)  # (..., N)
    if skip is not None:
        same = same & (jnp.arange(positions.shape[0]) != skip[..., None])
    return jnp.any(same, axis=-1)


def feasibility_mask(positions, rotations, n_rolls: int = 1) -> jax.Array:
    """(N*N*6*n_rolls,) bool, flat like the env's action mask: True where some foothold reaches
    every key pose of the move. Rule legality is not part of it (AND it with the legal mask)."""
    table = jnp.asarray(reach_table())
    base_rot = jnp.asarray(BASE_ROTATIONS)
    local_dir = jnp.asarray(LOCAL_DIRECTION)
    normals = jnp.asarray(lattice.FACE_NORMALS)
    positions = jnp.asarray(positions)
    rotations = jnp.asarray(rotations)
    n = positions.shape[0]
    w = WINDOW

    def reach(cell, d, s, c_pos, f):
        """Reach of face d of ``cell`` at shift s from footholds (c_pos (F,3), f (F,)): (..., F)."""
        delta = cell[..., None, :] - c_pos  # (..., F, 3)
        local = jnp.einsum("fji,...fj->...fi", base_rot[f], delta) + w
        inside = jnp.all((local >= 0) & (local <= 2 * w), axis=-1)
        local = jnp.clip(local, 0, 2 * w)
        dl = local_dir[f, d[..., None]]
        return inside & table[s, local[..., 0], local[..., 1], local[..., 2], dl]

    # footholds: every (module c, face direction f), F = 6N
    c_index = jnp.repeat(jnp.arange(n), 6)
    f_dir = jnp.tile(jnp.arange(6), n)
    c_pos = positions[c_index]
    f_cell = c_pos + normals[f_dir]  # cell the foothold face looks into
    f_free = ~_occupied(f_cell, positions)  # (F,)

    looks = lambda cell: jnp.all(cell[..., None, :] == f_cell, axis=-1)  # noqa: E731
    zero, one = jnp.int32(0), jnp.int32(1)

    # grasp side, over (i, d, F): pre-grasp, grasp and P1 reached; the foothold is free, not on
    # module i, and does not look into the cell the module is pulled into
    i = jnp.arange(n)[:, None]
    d = jnp.arange(6)[None, :]
    src = jnp.broadcast_to(positions[i], (n, 6, 3))
    dd = jnp.broadcast_to(d, (n, 6))
    pulled = src + normals[dd]
    grasp_side = (
        reach(src, dd, one, c_pos, f_dir) & reach(src, dd, zero, c_pos, f_dir) & reach(pulled, dd, zero, c_pos, f_dir)
        & f_free & (c_index != i[..., None]) & ~looks(pulled)
    )  # (N, 6, F)
    grasp_free = ~_occupied(pulled, positions, jnp.broadcast_to(i, (n, 6)))  # (N, 6)

    # dock side, over (j, k, r, d[, e], F): dock, post-dock and P2 reached; the foothold does
    # not look into the target, the release cell or the approach cell
    r = jnp.arange(n_rolls)[None, None, :, None]
    d4 = jnp.arange(6)[None, None, None, :]
    shape = (n, 6, n_rolls, 6)
    direction, cells = moves.all_targets(positions, rotations)  # (N_j, 6), (N_j, 6, 3)
    axis = jnp.broadcast_to(direction[:, :, None, None], shape)
    target = jnp.broadcast_to(cells[:, :, None, None, :], (*shape, 3))  # (N, 6, R, 6, 3)
    d_after = jnp.asarray(ROLLED_DIRECTION)[axis, jnp.broadcast_to(r, shape), jnp.broadcast_to(d4, shape)]
    dock_side = (
        reach(target, d_after, zero, c_pos, f_dir) & reach(target, d_after, one, c_pos, f_dir)
        & ~looks(target) & ~looks(target + normals[d_after])
    )  # (N, 6, R, 6, F)
    e = jnp.arange(6)
    approach = target[..., None, :] + normals[e]  # (N, 6, R, 6, 6, 3)
    da_e = jnp.broadcast_to(d_after[..., None], shape + (6,))
    p2_side = reach(approach, da_e, zero, c_pos, f_dir) & ~looks(approach)  # (N, 6, R, 6, 6, F)
    e_allowed = e != jnp.asarray(lattice.OPPOSITE_FACE)[d_after[..., None]]  # (N, 6, R, 6, 6)

    # cells that must be free once i has left its cell: depend on i too
    ii = jnp.arange(n)[:, None, None, None, None, None]
    release_free = ~_occupied(target + normals[d_after], positions, jnp.arange(n)[:, None, None, None, None])
    approach_free = ~_occupied(approach, positions, ii)  # (N_i, N, 6, R, 6, 6)

    both = (
        grasp_side[:, None, None, None, :, None, :]
        & dock_side[None, :, :, :, :, None, :]
        & p2_side[None]
    )  # (N_i, N_j, 6, R, 6_d, 6_e, F)
    ok = jnp.any(both, axis=-1) & approach_free & e_allowed[None]
    per_grasp = jnp.any(ok, axis=-1) & release_free & grasp_free[:, None, None, None, :]
    return jnp.any(per_grasp, axis=-1).reshape(-1)


def arm_mask_fn(roll_actions: bool = False):
    """The mask as ``envs``' optional ``arm_mask_fn(task, positions, rotations) -> (A,) bool``."""
    n_rolls = lattice.n_rolls(roll_actions)

    def fn(task, positions, rotations):
        return feasibility_mask(positions, rotations, n_rolls)

    return fn


def with_arm_mask(env, on: bool = True):
    """``env`` with the feasibility mask AND-ed into its action mask (unchanged if not ``on``)."""
    return env.replace(arm_mask_fn=arm_mask_fn(env.roll_actions)) if on else env


_MASK = jax.jit(feasibility_mask, static_argnums=2)
#: ``_FACE_TOWARD[q][d]``: the body face that points along world direction ``d`` under rotation ``q``.
_FACE_TOWARD = lattice.BODY_FACE.tolist()
_ROLL = lattice.ROLL.tolist()


class ArmVerdicts:
    """What ``ArmAwareModel`` computes about states and moves that does not depend on its
    ``forbidden`` set or on its search, kept for the models of later searches of the same task
    (``planners.arm_replanner``: a replan's tries, the replans after it and the first plan):
    ``handling.plans`` verdicts (``plans``), ``relayed`` verdicts, feasibility masks and the
    structures' ``transfer.Scenes``. Each is the same pure function of the same state and move
    (the move model's cell codes, which depend only on the task's bounds), so a model that
    takes a kept one decides as one that computes it. Where a replan starts on the first
    plan's path, greedy asks most of its moves again (heldout-n64 task 13). The masks and
    relay verdicts are dropped when they exceed ``MAX_MASKS`` and ``MAX_RELAYED``. The verdicts
    hold for one task's rules, goal and bounds: ``bind`` empties the store for a model of
    another task (the start may differ: a replan's task starts where the arm failed)."""

    MAX_MASKS = 2048
    MAX_RELAYED = 1 << 16

    def __init__(self):
        self._task = None
        self.plans: dict[tuple, bool] = {}
        self.relayed: dict[tuple, bool] = _Bounded(self.MAX_RELAYED)
        self.masks: dict[tuple, np.ndarray] = _Bounded(self.MAX_MASKS)
        self.scenes = Scenes()

    def bind(self, task: Task) -> ArmVerdicts:
        """The store for a model of ``task``: emptied first if its last task differs in anything
        but the start (name, bounds, rolls, types, modules' types, goal)."""
        what = (task.name, task.bounds, task.roll_actions, tuple(task.types.items()), task.module_types, task.goal)
        if what != self._task:
            self.__init__()
            self._task = what
        return self


class _Bounded(dict):
    """A dict emptied when an insertion would take it past ``size`` entries."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def __setitem__(self, key, value):
        if key not in self and len(self) >= self.size:
            self.clear()
        super().__setitem__(key, value)


class ArmAwareModel(MoveModel):
    """The search planners' move model with only arm-feasible moves: a successor (module, target
    cell, facing) is kept when ``feasibility_mask`` keeps one of its actions (anchors and rolls
    tried in order; the first kept one is its action), or else, with ``relays``, when one of its
    actions goes by a relay (``relayed``; the first such), and the step from the state's identity to
    the successor's is not in ``forbidden``, a set that may grow between searches
    (``handling.execute_plan`` adds the moves the handling could not execute): ``(key, child
    key)`` forbids one move, ``(key, element)`` every move of the module with that identity code
    from that state, ``(("site", element, new element), site cells)`` (``handling.move_site``)
    the move between those identity codes from every state with the same ``handling.site_cells``
    (site cells None: from every state), ``(("cell", type id, cell), None)``
    (``handling.target_cell``) every move of a module of that type into that cell. With
    ``confirm`` (the default), ``confirmed`` checks a move that needs a relay by the handling's
    transfer planning (``handling.plans``), for searches to ask of the moves they commit to
    (``greedy``).

    ``successors`` checks every successor with the JAX mask of the state; ``candidates`` and
    ``resolve`` split the same thing in two for searches that check a successor only when they
    need it (``search.best_first``): ``candidates`` yields the legal, not forbidden successors in
    the same order, ``resolve`` keeps one (with its action) or drops it, by ``StateReach``."""

    #: Configurations whose ``StateReach`` is kept (a search re-expands recent states).
    CACHED_STATES = 256
    #: Largest structure on which ``confirmed`` takes a move ``StateReach`` keeps directly on
    #: trust and greedy ranks as without the arm; above it the direct transfer is planned too
    #: (heldout-n64 task 1: a direct move the mask keeps failed in the handling twice) and
    #: greedy fills goal cells before they close (``keeps_cells_open``).
    CONFIRM_DIRECT_ABOVE = 16

    def __init__(self, task: Task, forbidden: set | frozenset = frozenset(), relays: bool = True,
                 confirm: bool = True, verdicts: ArmVerdicts | None = None):
        super().__init__(task)
        self.forbidden = forbidden
        self.relays = relays
        self.confirm = confirm
        self.verdicts = (ArmVerdicts() if verdicts is None else verdicts).bind(task)
        self._confirmed: dict[tuple, bool] = {}
        self._scenes = self.verdicts.scenes
        self._rejected: set[tuple] = set()
        self._relayed = self.verdicts.relayed
        self._masks = self.verdicts.masks
        self._kept_plans = self.verdicts.plans
        self._reach: dict[tuple, StateReach] = {}
        self._index: dict[tuple, set] = {}
        self._sites: dict[tuple, set] = {}
        self._cells: set[tuple[int, int]] = set()
        self._indexed = 0

    @property
    def keeps_cells_open(self) -> bool:
        """Whether greedy fills a goal cell before a move leaves it one free side or none
        (``greedy._Greedy.openings``): above ``CONFIRM_DIRECT_ABOVE`` modules with ``confirm``
        (heldout-n64 task 1: cell (0, 2, 0), which antennas reach with two free sides and none
        with one)."""
        return self.confirm and self.n > self.CONFIRM_DIRECT_ABOVE

    def arm_mask(self, cells, rotations) -> np.ndarray:
        """The feasibility mask of a state, (N, N, 6, R) bool, cached per state."""
        state = (cells, rotations)
        mask = self._masks.get(state)
        if mask is None:
            mask = np.asarray(_MASK(self.positions(cells), np.asarray(rotations), self.n_rolls))
            mask = self._masks[state] = mask.reshape(self.n, self.n, 6, self.n_rolls)
        return mask

    def state_reach(self, cells, rotations) -> StateReach:
        """The ``StateReach`` of a state (the last ``CACHED_STATES`` are kept)."""
        state = (cells, rotations)
        reach = self._reach.pop(state, None)
        if reach is None:
            reach = StateReach(self.positions(cells), rotations)
            if len(self._reach) >= self.CACHED_STATES:
                del self._reach[next(iter(self._reach))]
        self._reach[state] = reach
        return reach

    def _forbidden_from(self, key) -> set:
        """What ``forbidden`` holds about moves from the state with identity ``key`` (and the
        index of its ``handling.move_site`` entries brought up to date)."""
        if len(self.forbidden) != self._indexed:
            self._index, self._sites, self._cells = {}, {}, set()
            for at, what in self.forbidden:
                if at[0] == "cell":
                    self._cells.add(at[1:])
                elif handling.is_site((at, what)):
                    self._sites.setdefault(at[1:], set()).add(what)
                else:
                    self._index.setdefault(at, set()).add(what)
            self._indexed = len(self.forbidden)
        return self._index.get(key, ())

    def _excluded(self, cells, key, no, i: int, t: int, old: int, rotation: int, cell_rule: bool = True) -> bool:
        """Whether ``forbidden`` excludes moving module ``i`` (identity code ``old``) to cell
        ``t`` with ``rotation``: that step from this state (``key``, its entries ``no``), a
        failed move with the same identity codes and the same site cells, or (``cell_rule``) a
        ``handling.target_cell`` entry of its type and cell."""
        if cell_rule and (int(self.type_ids[i]), t) in self._cells:
            return True
        new = self.element(i, t, rotation)
        if key is not None and self.replace_element(key, old, new) in no:
            return True
        near = self._sites.get((old, new))
        return bool(near) and (None in near or handling.site_cells(self, cells, i, t) in near)

    def candidates(self, cells, rotations, wanted=None, cell_rule: bool = True):
        """The legal successors that ``forbidden`` does not exclude, before the arm check: one
        ``(action, cell, rotation)`` per (module, target cell, facing), in order of first
        appearance, with its first legal action (``wanted`` as in ``moves``). Without
        ``cell_rule`` the ``handling.target_cell`` entries exclude nothing (greedy's freeings:
        the mover's own surroundings opened, ``greedy._Greedy.freeings``)."""
        no = self._forbidden_from(self.key(cells, rotations)) if self.forbidden else ()
        key = self.key(cells, rotations) if no else None
        check = bool(no or (self.forbidden and (self._sites or self._cells)))
        for i, t, anchors in self.moves(cells, wanted):
            if check:
                old = self.element(i, cells[i], rotations[i])
                if old in no:
                    continue
            if self.n_rolls == 1:
                j, d = anchors[0]
                if not check or not self._excluded(cells, key, no, i, t, old, rotations[i], cell_rule):
                    yield (i, j, _FACE_TOWARD[rotations[j]][d], 0), t, rotations[i]
                continue
            seen = set()
            for j, d in anchors:
                for r in range(self.n_rolls):
                    q = _ROLL[d][r][rotations[i]]
                    facing = self.facing(i, q)
                    if facing in seen:
                        continue
                    seen.add(facing)
                    if check and self._excluded(cells, key, no, i, t, old, q, cell_rule):
                        continue
                    yield (i, j, _FACE_TOWARD[rotations[j]][d], r), t, q

    def relayed(self, cells, rotations, action) -> bool:
        """Whether the move can go by one relay of those the handling tries (``handling.relays``):
        the relay kept by ``StateReach`` here, the move legal after it and kept there (the
        surface map without the module from the state's kept ``transfer.Scene``)."""
        key = (cells, rotations, action)
        verdict = self._relayed.get(key)
        if verdict is None:
            before = rules.State(self.positions(cells), np.asarray(rotations, dtype=np.int64))
            here = self.state_reach(cells, rotations)
            surf_without = self._scenes.of(before).without(action[0])[0]
            verdict = any(StateReach(mid.positions, mid.rotations).feasible(action)
                          for _relay, mid in handling.kept_relays(self.task, before, action, here, surf_without))
            self._relayed[key] = verdict
        return verdict

    def confirmed(self, cells, rotations, action) -> bool:
        """Whether the handling's transfer planning gets a move through (``handling.plans``:
        directly or by one relay, carry paths and link collisions included, walks not asked):
        closer to the handling than the mask and far dearer, so a search asks it only of the
        moves it commits to (``greedy``). On structures of at most ``CONFIRM_DIRECT_ABOVE``
        modules, True for a move ``StateReach`` keeps directly (asking those too cost arm-aware
        greedy seconds a task at N = 8, against hundredths, and changed no plan of heldout-n8/n16);
        True without ``confirm``. Cached per move; a
        rejected move is also remembered by its ``handling.move_site`` and a move with the same
        one is rejected without asking (greedy returns to the same move after every other move:
        on heldout-n64 task 1, 3 to 25 s each time; a rule of thumb, as in replanning). The
        structures' ``transfer.Scene`` objects are kept (``transfer.Scenes``) for the next moves
        asked from the same state."""
        if not self.confirm or (self.n <= self.CONFIRM_DIRECT_ABOVE
                                and self.state_reach(cells, rotations).feasible(action)):
            return True
        key = (cells, rotations, tuple(action))
        verdict = self._confirmed.get(key)
        if verdict is None:
            state = rules.State(self.positions(cells), np.asarray(rotations, dtype=np.int64))
            site = handling.move_site(self, state, action)
            verdict = site not in self._rejected and self._plans(state, key)
            if not verdict:
                self._rejected.add(site)
            self._confirmed[key] = verdict
        return verdict

    def _plans(self, state: rules.State, key: tuple) -> bool:
        """``handling.plans`` of the move ``key`` (cells, rotations, action) from ``state``, kept
        in ``verdicts`` (as it was bound to this model's task)."""
        verdict = self._kept_plans.get(key)
        if verdict is None:
            verdict = self._kept_plans[key] = handling.plans(self.task, state, key[2], self._scenes)
        return verdict

    def _resolve(self, cells, rotations, item, kept) -> tuple | None:
        """``item`` of ``candidates`` with the first of its actions that ``kept(action)`` keeps;
        with ``relays``, else the first that goes by a relay (``relayed``)."""
        found = self._first_kept(cells, rotations, item, kept)
        if found is None and self.relays:
            found = self._first_kept(cells, rotations, item, lambda a: self.relayed(cells, rotations, a))
        return found

    def _first_kept(self, cells, rotations, item, kept) -> tuple | None:
        action, t, q = item
        if self.n_rolls == 1:
            return item if kept(action) else None
        i = action[0]
        facing = self.facing(i, q)
        occupied = {c: m for m, c in enumerate(cells)}
        anchors = sorted((occupied[c], int(lattice.OPPOSITE_FACE[d]))
                         for d, c in enumerate(self.neighbours[t]) if c in occupied and occupied[c] != i)
        for j, d in anchors:
            for r in range(self.n_rolls):
                q2 = _ROLL[d][r][rotations[i]]
                if self.facing(i, q2) != facing:
                    continue
                a = (i, j, _FACE_TOWARD[rotations[j]][d], r)
                if kept(a):
                    return a, t, q2
        return None

    def resolve(self, cells, rotations, item) -> tuple | None:
        """A successor of ``candidates`` as ``successors`` yields it, or None if the mask drops it."""
        return self._resolve(cells, rotations, item, self.state_reach(cells, rotations).feasible)

    def successors(self, cells, rotations, wanted=None):
        """As ``MoveModel.successors`` (``wanted`` as in ``moves``), restricted to arm-feasible,
        not forbidden moves: checked by the state's JAX mask (``arm_mask``) where every move is
        wanted, else (greedy asks only the moves that may lower its score) one move at a time
        by its ``StateReach``, which equals the mask at every action (tested at N = 64 too) and
        spares the whole mask (about a second a state at N = 64)."""
        if wanted is None:
            mask = self.arm_mask(cells, rotations)
            kept = lambda a: bool(mask[a])  # noqa: E731
        else:
            kept = self.state_reach(cells, rotations).feasible
        for item in self.candidates(cells, rotations, wanted):
            item = self._resolve(cells, rotations, item, kept)
            if item is not None:
                yield item
