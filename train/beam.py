"""Policy-guided beam search and best-of-K sampling: one jitted program per suite, every task a
vmapped lane, every step of the search ONE vmapped expansion of all its states on the device.

Beam search (``width`` W): at each depth the policy scores every legal action of every beam state;
a candidate's score is the cumulative log-probability of its path, the policy's logits divided by
``temperature`` (above 1 a low-probability move, such as a detour, costs a path less;
``rank="logp+value"`` adds
``value_weight`` times the critic's value of the successor; ``rank="cost"`` ranks by a learned
cost-to-go of the successor, ``train.cost_to_go``, ties by log-probability, and ``"logp+cost"``
by the log-probability minus ``value_weight`` times it; ``"logp+distance"`` by the
log-probability minus ``value_weight`` times the successor's goal distance, its unmet goal
entries, which steers the end game). ``jax.lax.top_k`` over the W x A
candidate scores preselects ``preselect`` x W of them (8 W by default, by log-probability, or
for ``"logp+distance"`` by that ranking itself: every candidate's goal distance follows from
its action in closed form, ``envs.state.distance_after_moves``; the other rankings need the
successors' observations and reorder the preselected ones); among those, duplicates of a
better candidate and states already kept at an earlier depth (a closed set) are dropped, and
the W best distinct successors form the next beam. When fewer than W remain (the preselection
held mostly duplicates and closed states), the beam is refilled from the next-best candidates, a round of ``preselect`` x W at a time, until
it holds W states or no legal move is left (``refill=False`` keeps the first round only: the
behaviour before that fix, for comparison). States are compared by ``state_hash``, which merges
interchangeable modules the way A* does (``reconfig.core.successors.MoveModel.key``). The search
stops at the first depth where a kept candidate solves the task (all paths of a depth
are equally long, so that plan is the shortest the search found), when the beam is empty, or at
``max_steps``.

``width = 1`` is the greedy rollout of ``train.evaluate.episodes`` move for move: the most
likely legal move, moves back to a configuration of the path masked while another exists.

Best-of-K sampling (``samples`` K): K rollouts in lockstep, each drawing its move from the policy
(temperature ``temperature``, Gumbel-max), avoiding states of its own path while one of its 4
best draws allows it; slot 0 takes the most likely move instead of a draw. The first rollout to
solve is the shortest.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import state as st
from envs.bank import bank_from_tasks
from envs.env import Env
from reconfig.core import moves
from reconfig.core.task import SuiteEntry, Task
from train.distributions import masked_logits
from train.evaluate import revisit_mask

RANKINGS = ("logp", "logp+value", "cost", "logp+cost", "logp+distance")
#: Rankings that need a cost-to-go model (``run_search``'s ``cost``).
COST_RANKINGS = ("cost", "logp+cost")
#: Candidates preselected by ``top_k`` per beam slot and refill round, before deduplication.
PRESELECT = 8
#: Draws per rollout tried in order when the first would revisit a state of its path.
SAMPLE_TRIES = 4
_FACINGS = 7  # facing codes: 0 for orientation-free modules, 1 + world direction otherwise


@dataclasses.dataclass(frozen=True)
class SearchOptions:
    """Static options of one search program (see the module docstring)."""

    width: int = 1
    samples: int = 0
    max_steps: int = 32
    rank: str = "logp"
    value_weight: float = 1.0
    temperature: float = 1.0
    preselect: int = PRESELECT
    refill: bool = True

    def __post_init__(self):
        if self.width < 1:
            raise ValueError(f"beam width must be >= 1, got {self.width}")
        if self.samples < 0:
            raise ValueError(f"samples must be >= 0, got {self.samples}")
        if self.samples and self.width > 1:
            raise ValueError("choose a beam width or a number of samples, not both")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {self.max_steps}")
        if self.rank not in RANKINGS:
            raise ValueError(f"unknown ranking {self.rank!r} (choose from {', '.join(RANKINGS)})")
        if self.temperature <= 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature}")
        if self.preselect < 1:
            raise ValueError(f"preselect must be >= 1, got {self.preselect}")

    @property
    def slots(self) -> int:
        return self.samples or self.width


def _mix(x: jax.Array, seed: int) -> jax.Array:
    """A 32-bit integer hash (murmur3's finaliser) of ``x`` with a seed."""
    x = x.astype(jnp.uint32) * jnp.uint32(0x9E3779B1) + jnp.uint32(seed)
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x85EBCA6B)
    x = x ^ (x >> 13)
    x = x * jnp.uint32(0xC2B2AE35)
    return x ^ (x >> 16)


def state_hash(task: st.TaskArrays, positions: jax.Array, rotations: jax.Array) -> jax.Array:
    """(2,) uint32: a 64-bit hash of the multiset of ``(type, facing, cell)`` of the modules,
    ``facing`` the world direction of the functional face (none for orientation-free types).
    Configurations that differ only by swapping interchangeable modules (same type and facing)
    hash equal; the sum of per-module hashes is order-free, so no sort is needed. This is the
    identity A* uses (docs/planners.md "State identity"): goal and future moves depend on nothing
    else of a module's pose."""
    side = 2 * task.bounds + 1
    cell = ((positions[:, 0] + task.bounds) * side + positions[:, 1] + task.bounds) * side + positions[:, 2] + task.bounds
    code = (task.types * _FACINGS + st.facing(task, rotations) + 1) * side**3 + cell
    return jnp.stack([jnp.sum(_mix(code, 17), dtype=jnp.uint32), jnp.sum(_mix(code, 91), dtype=jnp.uint32)])


def _member(hashes: jax.Array, table: jax.Array, valid: jax.Array) -> jax.Array:
    """(K,) bool: which of ``hashes`` (K, 2) equal a ``valid`` row of ``table`` (S, 2)."""
    same = jnp.all(hashes[:, None, :] == table[None, :, :], axis=-1) & valid[None, :]
    return jnp.any(same, axis=1)


@struct.dataclass
class Beam:
    """W search states of one depth, each with its path (``actions`` (W, T), -1 beyond) and,
    for revisit masking, the configurations along it (``hist_p`` (W, T, N, 3), ``hist_q``)."""

    positions: jax.Array
    rotations: jax.Array
    score: jax.Array  # (W,) cumulative log-probability of the path
    alive: jax.Array  # (W,) bool
    actions: jax.Array
    hist_p: jax.Array
    hist_q: jax.Array
    hashes: jax.Array  # (W, T + 1, 2) hashes of the path's states (sampling) or unused (beam)


def _children(beam: Beam, parent, action, n_modules: int, n_rolls: int):
    """Successor configurations of ``(parent slot, flat action)`` pairs, (K, N, 3) and (K, N)."""
    i, j, k, r, _ = moves.decode(action, n_modules, n_rolls)
    return jax.vmap(moves.apply)(beam.positions[parent], beam.rotations[parent], i, j, k, r)


def _rank_key(opt: SearchOptions, ac, params, cost_net, cost_params, obs, score):
    """The ranking of preselected candidates (higher first) by ``opt.rank``, from their observations."""
    if opt.rank == "logp+value":
        return score + opt.value_weight * ac.apply(params, obs)[1]
    to_go = cost_net.estimate(cost_params, obs)
    return -to_go if opt.rank == "cost" else score - opt.value_weight * to_go


def _search_one(env: Env, ac, params, task: st.TaskArrays, key: jax.Array, opt: SearchOptions, cost_net=None,
                cost_params=None):
    n, rolls, w, t_max = env.n_modules, env.n_rolls, opt.slots, opt.max_steps
    sampling = opt.samples > 0
    exact_revisits = not sampling and w == 1  # greedy's rule; wider beams use the closed set
    observe = jax.vmap(lambda p, q, t: env.observation_of(task, p, q, t), in_axes=(0, 0, None))
    hash_many = jax.vmap(lambda p, q: state_hash(task, p, q))
    solved_many = jax.vmap(lambda p, q: st.distance(task, p, q) == 0)

    start_hash = state_hash(task, task.positions, task.rotations)
    beam = Beam(
        positions=jnp.broadcast_to(task.positions, (w, n, 3)),
        rotations=jnp.broadcast_to(task.rotations, (w, n)),
        score=jnp.zeros(w, jnp.float32),
        alive=(jnp.arange(w) == 0) | sampling,
        actions=jnp.full((w, t_max), -1, jnp.int32),
        hist_p=jnp.zeros((w, t_max if exact_revisits else 1, n, 3), jnp.int32),
        hist_q=jnp.zeros((w, t_max if exact_revisits else 1, n), jnp.int32),
        hashes=jnp.zeros((w, t_max + 1, 2), jnp.uint32).at[:, 0].set(start_hash),
    )
    closed = jnp.zeros((t_max + 1, w, 2), jnp.uint32).at[0, 0].set(start_hash)
    closed_ok = jnp.zeros((t_max + 1, w), bool).at[0, 0].set(True)
    solved0 = st.distance(task, task.positions, task.rotations) == 0
    ranking = None
    distance_after = (jax.vmap(lambda p, q: st.distance_after_moves(task, p, q, rolls).reshape(-1))
                      if opt.rank == "logp+distance" and not sampling and w > 1 else None)
    if opt.rank not in ("logp", "logp+distance"):
        ranking = lambda p, q, t, score: _rank_key(opt, ac, params, cost_net, cost_params,  # noqa: E731
                                                   observe(p, q, t), score)

    def expand(carry):
        beam, closed, closed_ok, t, found, _stop, best, nodes, key = carry
        key, draw = jax.random.split(key)
        obs = observe(beam.positions, beam.rotations, t)
        logits = ac.logits(params, obs)  # (W, A)
        mask = obs.action_mask & beam.alive[:, None]
        if exact_revisits:
            hist_p = beam.hist_p.at[:, t].set(beam.positions)
            hist_q = beam.hist_q.at[:, t].set(beam.rotations)
            seen = jnp.arange(t_max) <= t
            fresh = jax.vmap(revisit_mask, in_axes=(0, 0, 0, 0, None, None))(
                beam.positions, beam.rotations, hist_p, hist_q, seen, rolls)
            allowed = mask & fresh
            mask = jnp.where(jnp.any(allowed, axis=1, keepdims=True), allowed, mask)
            beam = beam.replace(hist_p=hist_p, hist_q=hist_q)
        # a beam ranks paths by log-probabilities at ``opt.temperature``; sampling tempers its draws instead
        logp = jax.nn.log_softmax(masked_logits(logits, mask) / (1.0 if sampling else opt.temperature), axis=-1)
        if sampling:
            parent, action, valid, score = _sample_moves(beam, task, logits, logp, mask, draw, t, opt, hash_many,
                                                         n, rolls)
            child_p, child_q = _children(beam, parent, action, n, rolls)
            child_h = hash_many(child_p, child_q)
            solves = valid & solved_many(child_p, child_q)
            winner = jnp.argmax(jnp.where(solves, score, -jnp.inf))
            any_solved, win_parent, win_action = jnp.any(solves), parent[winner], action[winner]
        else:
            # width 1 ranks by the masked logits themselves, exactly greedy's argmax
            ranked = masked_logits(logits, mask) if w == 1 else beam.score[:, None] + logp
            if distance_after is not None:  # every candidate's goal distance in closed form: the ranking preselects
                ranked = ranked - opt.value_weight * distance_after(beam.positions, beam.rotations)
            ranked = jnp.where(mask, ranked, -jnp.inf).reshape(-1)
            kept, (any_solved, win_parent, win_action) = _select(
                opt, beam, ranked, logp, closed.reshape(-1, 2), closed_ok.reshape(-1), t, ranking,
                lambda parent, action: _children(beam, parent, action, n, rolls), hash_many, solved_many)
            parent, action, valid, score, child_p, child_q, child_h = kept
        # the kept candidates fill slots 0, 1, ... (sampling: rollout k stays in slot k)
        slot = jnp.where(valid, jnp.arange(w), w)
        new = Beam(
            positions=beam.positions.at[slot].set(child_p, mode="drop"),
            rotations=beam.rotations.at[slot].set(child_q, mode="drop"),
            score=jnp.full(w, -jnp.inf).at[slot].set(score, mode="drop"),
            alive=jnp.zeros(w, bool).at[slot].set(True, mode="drop"),
            actions=beam.actions.at[slot].set(beam.actions[parent].at[:, t].set(action), mode="drop"),
            hist_p=beam.hist_p.at[slot].set(beam.hist_p[parent], mode="drop"),
            hist_q=beam.hist_q.at[slot].set(beam.hist_q[parent], mode="drop"),
            hashes=beam.hashes.at[slot].set(beam.hashes[parent].at[:, t + 1].set(child_h), mode="drop"),
        )
        best = jnp.where(any_solved, beam.actions[win_parent].at[t].set(win_action), best)
        closed = closed.at[t + 1].set(new.hashes[:, t + 1])
        closed_ok = closed_ok.at[t + 1].set(new.alive)
        nodes = nodes + jnp.sum(beam.alive)
        keep = jnp.any(new.alive)
        beam = jax.tree.map(lambda a, b: jnp.where(keep, a, b), new, beam)
        return beam, closed, closed_ok, t + keep, any_solved, ~keep, best, nodes, key

    def running(carry):
        _beam, _closed, _ok, t, found, stop, _best, _nodes, _key = carry
        return ~found & ~stop & (t < t_max)

    best = jnp.full(t_max, -1, jnp.int32)
    init = (beam, closed, closed_ok, jnp.int32(0), solved0, jnp.bool_(False), best, jnp.int32(0), key)
    beam, _c, _o, depth, found, _s, best, nodes, _k = jax.lax.while_loop(running, expand, init)
    # a solving path was kept in the beam, so ``depth`` counts its moves; unsolved: slot 0's path
    actions = jnp.where(found & ~solved0, best, beam.actions[0])
    return {"solved": found, "moves": depth, "actions": actions, "nodes": nodes}


def _select(opt: SearchOptions, beam: Beam, ranked, logp, closed_h, closed_ok, t, ranking, children, hash_many,
            solved_many):
    """The next beam of a beam search: up to W distinct, not closed successors, packed into
    slots 0, 1, ... as ``(parent, action, valid, score, positions, rotations, hash)`` (W each),
    and the best solving candidate ``(found, parent, action)``.

    A round takes the ``opt.preselect`` x W best remaining candidates of ``ranked`` (W x A, flat;
    -inf: illegal or taken), orders them by ``ranking`` (None: as preselected), drops duplicates
    of a better candidate, states of the closed set and states already kept, and appends the
    rest. With ``opt.refill`` (width > 1) rounds repeat, on the next-best candidates, until W
    are kept, one solves, or no legal candidate is left; otherwise one round, whatever it keeps.
    Each round has the same shapes, so this is one ``lax.while_loop`` inside the jitted step."""
    w, a_count = beam.score.shape[0], logp.shape[1]
    k = 1 if w == 1 else min(w * a_count, opt.preselect * w)
    dedup = w > 1

    def one_round(state):
        ranked, kept, count, found, win_parent, win_action = state
        top, flat = jax.lax.top_k(ranked, k)
        ranked = ranked.at[flat].set(-jnp.inf)
        parent, action = flat // a_count, flat % a_count
        valid = jnp.isfinite(top)
        score = beam.score[parent] + logp[parent, action]
        child_p, child_q = children(parent, action)
        child_h = hash_many(child_p, child_q)
        if ranking is not None:
            order = jnp.argsort(-jnp.where(valid, ranking(child_p, child_q, t + 1, score), -jnp.inf), stable=True)
            parent, action, valid, score = parent[order], action[order], valid[order], score[order]
            child_p, child_q, child_h = child_p[order], child_q[order], child_h[order]
        if dedup:
            same = jnp.all(child_h[:, None, :] == child_h[None, :, :], axis=-1)
            earlier = jnp.arange(k)[None, :] < jnp.arange(k)[:, None]
            duplicate = jnp.any(same & earlier & valid[None, :], axis=1)
            kept_valid, kept_h = kept[2], kept[6]
            valid = (valid & ~duplicate & ~_member(child_h, closed_h, closed_ok)
                     & ~_member(child_h, kept_h, kept_valid))
        solves = valid & solved_many(child_p, child_q)
        rank = count + jnp.cumsum(valid) - 1
        slot = jnp.where(valid & (rank < w), rank, w)
        fresh = (parent, action, valid, score, child_p, child_q, child_h)
        kept = tuple(old.at[slot].set(new, mode="drop") for old, new in zip(kept, fresh, strict=True))
        winner = jnp.argmax(jnp.where(solves, score, -jnp.inf))
        win_parent = jnp.where(found, win_parent, parent[winner])  # a round runs only while none solved
        win_action = jnp.where(found, win_action, action[winner])
        return ranked, kept, jnp.minimum(count + jnp.sum(valid), w), found | jnp.any(solves), win_parent, win_action

    kept = (jnp.zeros(w, jnp.int32), jnp.zeros(w, jnp.int32), jnp.zeros(w, bool), jnp.full(w, -jnp.inf),
            beam.positions, beam.rotations, jnp.zeros((w, 2), jnp.uint32))
    state = one_round((ranked, kept, jnp.int32(0), jnp.bool_(False), jnp.int32(0), jnp.int32(0)))
    if opt.refill and dedup:
        state = jax.lax.while_loop(lambda s: (s[2] < w) & ~s[3] & jnp.any(jnp.isfinite(s[0])), one_round, state)
    _ranked, kept, _count, found, win_parent, win_action = state
    return kept, (found, win_parent, win_action)


def _sample_moves(beam: Beam, task, logits, logp, mask, key, t, opt: SearchOptions, hash_many, n, rolls):
    """Each rollout's move: the first of its ``SAMPLE_TRIES`` best Gumbel-perturbed legal moves
    (slot 0: the most likely ones) whose successor is not a state of its path."""
    w, a_count = logits.shape
    noise = jnp.where((jnp.arange(w) > 0)[:, None], jax.random.gumbel(key, logits.shape), 0.0)
    perturbed = jnp.where(mask, masked_logits(logits, mask) / opt.temperature + noise, -jnp.inf)
    tries = min(SAMPLE_TRIES, a_count)
    top, choices = jax.lax.top_k(perturbed, tries)  # (W, tries)
    parent = jnp.repeat(jnp.arange(w), tries)
    child_p, child_q = _children(beam, parent, choices.reshape(-1), n, rolls)
    hashes = hash_many(child_p, child_q).reshape(w, tries, 2)
    seen_rows = jnp.arange(beam.hashes.shape[1]) <= t
    revisit = jax.vmap(lambda h, table: _member(h, table, seen_rows))(hashes, beam.hashes)  # (W, tries)
    legal = jnp.isfinite(top)
    good = legal & ~revisit
    pick = jnp.where(jnp.any(good, axis=1), jnp.argmax(good, axis=1), 0)
    action = jnp.take_along_axis(choices, pick[:, None], axis=1)[:, 0]
    valid = legal[:, 0] & beam.alive
    return jnp.arange(w), action, valid, beam.score + logp[jnp.arange(w), action]


def search(env: Env, ac, params, tasks: st.TaskArrays, key: jax.Array, opt: SearchOptions, cost_net=None,
           cost_params=None):
    """The search of ``opt`` on every task of the stacked ``tasks`` (M lanes). Returns arrays:
    ``solved`` (M,), ``moves`` (M,), ``actions`` (M, T) flat (the plan is the first ``moves``),
    ``nodes`` (M,) states expanded. ``cost_net`` (``train.cost_to_go.CostNet``, static) and its
    ``cost_params`` serve the cost rankings."""
    m = tasks.types.shape[0]
    one = lambda task, k: _search_one(env, ac, params, task, k, opt, cost_net, cost_params)  # noqa: E731
    return jax.vmap(one)(tasks, jax.random.split(key, m))


_search_jit = jax.jit(search, static_argnums=(1, 5, 6))


def run_search(env: Env, ac, params, tasks: Sequence[Task | SuiteEntry], opt: SearchOptions,
               seed: int = 0, cost=None) -> dict[str, np.ndarray]:
    """Host arrays of ``search`` for a list of tasks, in the env's type vocabulary (jitted once
    per env shape, network and options). ``cost``: a ``train.cost_to_go.CostModel`` of the same
    type vocabulary, for the cost rankings."""
    if (opt.rank in COST_RANKINGS) != (cost is not None):
        raise ValueError(f"rank {opt.rank}: " + ("needs a cost-to-go model" if cost is None else
                                                  "takes no cost-to-go model"))
    if cost is not None and tuple(cost.type_names) != tuple(env.type_names):
        raise ValueError(f"{cost.run_dir}: the cost model's types ({', '.join(cost.type_names)}) are not the "
                         f"policy's ({', '.join(env.type_names)})")
    items = [t.task if isinstance(t, SuiteEntry) else t for t in tasks]
    bank = bank_from_tasks(items, env.type_names)
    cost_net = None if cost is None else cost.net(env.n_modules)
    out = _search_jit(env, ac, params, bank.tasks, jax.random.PRNGKey(seed), opt, cost_net,
                      None if cost is None else cost.params)
    return jax.tree.map(np.array, out)  # writable copies


def describe(opt: SearchOptions) -> str:
    """A short name of the search: ``greedy``, ``beam 16`` or ``best of 8 samples``."""
    if opt.samples:
        return f"best of {opt.samples} samples"
    if opt.width == 1:
        return "greedy"
    weight = opt.rank != "logp" and opt.value_weight != 1 and f"weight {opt.value_weight:g}"
    notes = [n for n in (opt.rank != "logp" and opt.rank, weight, opt.temperature != 1 and f"T {opt.temperature:g}",
                         not opt.refill and "no refill") if n]
    return f"beam {opt.width}" + (f" ({', '.join(notes)})" if notes else "")

