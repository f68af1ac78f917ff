"""The factorised action form for any N: the module to move, then the target face.

The dense mask of DESIGN "Moves" has N * N * 6 * R entries (393,216 at N = 256 without rolls)
and ``envs.mask`` builds it from N x N pair words and 32-bit R5 rows (at most 32 modules). Here
the same rules are split in two masks, composed exactly: ``module_mask`` (N,) says which modules
have a legal move, ``target_mask(i)`` (N, 6) which body faces ``k`` of which modules ``j``
module ``i`` may dock onto; action ``(i, j, k, r)`` is legal iff ``module_mask[i] &
target_mask(i)[j, k]`` and ``0 <= r < R``. Both come from O(N) per-module words:

- cells are looked up by sorting the modules' cell keys once (``Occupancy``), so each module's
  face neighbours and its 24-bit neighbourhood word (``envs.tables``) cost 24 binary searches,
  not N pair tests; R3, R4, R6 and R7 follow from those words (``envs.mask.target_bits``);
- R5 for every module at once is Tarjan and Vishkin's parallel biconnectivity
  (``cut_vertices``): a breadth-first spanning tree, preorder numbers and the low/high values of
  its subtrees, and the connected components of the auxiliary graph on tree edges, each a
  fixed-point iteration of elementwise gathers over the six faces (rounds: the tree's height,
  or the components' diameter), no sequential search.

The flat action index is the dense one (``reconfig.core.moves.encode``): module i's targets are
the contiguous block ``[i * N * 6 * R, (i + 1) * N * 6 * R)``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct
from jax import lax

from envs import mask as masks
from envs import tables
from reconfig.core import moves

#: ``Env.actions`` (``[env] actions``): the dense rules of ``envs.mask`` (N <= 32) or these (any N).
ACTION_FORMS = ("dense", "factored")
#: Largest task bound the cell keys hold (10 bits per axis, cells up to ``bounds + 2`` away).
MAX_BOUNDS = 509
_KEY_OFFSET = 512
_NORMALS = jnp.asarray(tables.NORMALS)
_OPPOSITE = jnp.asarray(tables.OPPOSITE)
_FREE_MASK = jnp.asarray(tables.FREE_MASK)
#: Fixed-point rounds between convergence checks off the CPU (fewer loop-condition round trips
#: on a GPU; an inner loop, not unrolled: XLA would fuse the rounds and recompute each gather).
_GPU_ROUNDS_PER_CHECK = 4
_NEIGHBOURHOOD = jnp.asarray(tables.NEIGHBOURHOOD)


def _take(values: jax.Array, index: jax.Array) -> jax.Array:
    """``values[index]`` for a 1-D ``values`` and in-range ``index`` of any shape (``take``
    with clipping: several times faster than ``values[index]`` on XLA's CPU back end)."""
    return jnp.take(values, index, mode="clip")


def _search(keys: jax.Array, query: jax.Array) -> jax.Array:
    """The number of sorted ``keys`` below each ``query`` (``searchsorted``, left), by a static
    binary search of ``floor(log2 N) + 1`` steps (a loop: unrolled, XLA fuses the steps and
    recomputes each one's probes)."""
    n = keys.shape[0]
    steps = n.bit_length()

    def halve(t, below):
        probe = below + (1 << (steps - 1 - t))
        return jnp.where((probe <= n) & (_take(keys, probe - 1) < query), probe, below)

    return lax.fori_loop(0, steps, halve, jnp.zeros(query.shape, jnp.int32))


def _keys(cells: jax.Array) -> jax.Array:
    c = cells + _KEY_OFFSET
    return (c[..., 0] << 20) | (c[..., 1] << 10) | c[..., 2]


@struct.dataclass
class Occupancy:
    """The modules' cells sorted by key, for ``occupant`` look-ups in O(log N)."""

    keys: jax.Array  # (N,) sorted cell keys
    order: jax.Array  # (N,) module of each sorted key

    @classmethod
    def of(cls, positions: jax.Array) -> Occupancy:
        keys = _keys(positions)
        order = jnp.argsort(keys).astype(jnp.int32)
        return cls(_take(keys, order), order)

    def occupant(self, cells: jax.Array) -> jax.Array:
        """The module in each cell (..., 3), -1 where it is empty."""
        key = _keys(cells)
        at = jnp.minimum(_search(self.keys, key), self.keys.shape[0] - 1)
        return jnp.where(_take(self.keys, at) == key, _take(self.order, at), -1)


def neighbourhood(positions: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(faces, hood)``: ``faces[m, d]`` the module next to m along world direction d, -1 if
    none, (N, 6) int32; ``hood[m]`` the 24-bit neighbourhood word of ``envs.tables``, (N,)."""
    near = Occupancy.of(positions).occupant(positions[:, None, :] + _NEIGHBOURHOOD)  # (N, 24)
    return near[:, :6], _hood_words(near)


def _hood_words(near: jax.Array) -> jax.Array:
    """The neighbourhood words (...) of the occupants (..., 24) of ``tables.NEIGHBOURHOOD``."""
    return jnp.sum(jnp.where(near >= 0, 1 << jnp.arange(24, dtype=jnp.int32), 0), axis=-1, dtype=jnp.int32)


def module_neighbours(positions: jax.Array) -> jax.Array:
    """``[m, d]``: the module in the cell next to module m along world direction d, -1 if
    none; (N, 6) int32."""
    return neighbourhood(positions)[0]


def _fixed_point(f, x):
    """Iterate ``f`` from ``x`` until nothing changes (``f`` must be idempotent at its fixed
    point); off the CPU ``_GPU_ROUNDS_PER_CHECK`` rounds between checks."""
    per_check = 1 if jax.default_backend() == "cpu" else _GPU_ROUNDS_PER_CHECK

    def rounds(y):
        return f(y) if per_check == 1 else lax.fori_loop(0, per_check, lambda _, z: f(z), y)

    def changed(a, b):
        return jnp.any(jnp.stack([jnp.any(u != v) for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b))]))

    def body(carry):
        y, _ = carry
        z = rounds(y)
        return z, changed(y, z)

    return lax.while_loop(lambda c: c[1], body, (x, jnp.bool_(True)))[0]


def cut_vertices(neighbours: jax.Array) -> jax.Array:
    """R5 for every module at once: ``[m]`` is True when the structure without m falls apart
    (m is a cut vertex), (N,) bool, for a face-connected structure with ``neighbours`` from
    ``module_neighbours``. Tarjan-Vishkin: in a breadth-first spanning tree from module 0 with
    preorder numbers ``pre`` and subtree sizes, ``low``/``high`` are the least/greatest ``pre``
    a non-tree edge from a subtree reaches; tree edges (named by their child) are joined when a
    non-tree edge links two unrelated subtrees, or when the child's subtree reaches outside its
    parent's; m is a cut vertex exactly when its tree edges fall in two or more components."""
    n = neighbours.shape[0]
    ids = jnp.arange(n, dtype=jnp.int32)
    big = jnp.int32(n + 1)
    has = neighbours >= 0
    nb = jnp.maximum(neighbours, 0)
    root = ids == 0

    def gather(x):  # x[neighbour] per face, (N, 6)
        return _take(x, nb)

    depth = _fixed_point(lambda d: jnp.minimum(d, jnp.min(jnp.where(has, gather(d) + 1, big), axis=1)),
                         jnp.where(root, 0, big))
    up = has & (gather(depth) == depth[:, None] - 1)
    parent_dir = jnp.argmax(up, axis=1).astype(jnp.int32)
    parent = jnp.where(root, -1, jnp.take_along_axis(nb, parent_dir[:, None], axis=1)[:, 0])
    child = has & (gather(parent) == ids[:, None])  # [v, d]: the neighbour across d is v's child
    tree_dir = child | (jnp.arange(6) == parent_dir[:, None]) & ~root[:, None]
    non_tree = has & ~tree_dir

    size = _fixed_point(lambda s: 1 + jnp.sum(jnp.where(child, gather(s), 0), axis=1), jnp.ones(n, jnp.int32))
    sizes = jnp.where(child, gather(size), 0)
    before = jnp.cumsum(sizes, axis=1) - sizes  # [p, d]: sizes of p's children across faces < d
    ps = jnp.maximum(parent, 0)
    offset = 1 + before[ps, _OPPOSITE[parent_dir]]  # parent sees v across the face opposite parent_dir
    pre = _fixed_point(lambda p: jnp.where(root, 0, _take(p, ps) + offset), jnp.zeros(n, jnp.int32))

    low0 = jnp.minimum(pre, jnp.min(jnp.where(non_tree, gather(pre), big), axis=1))
    high0 = jnp.maximum(pre, jnp.max(jnp.where(non_tree, gather(pre), -1), axis=1))
    low, high = _fixed_point(
        lambda lh: (jnp.minimum(low0, jnp.min(jnp.where(child, gather(lh[0]), big), axis=1)),
                    jnp.maximum(high0, jnp.max(jnp.where(child, gather(lh[1]), -1), axis=1))),
        (low0, high0))

    pre_n, size_n = gather(pre), gather(size)
    inside = (pre[:, None] <= pre_n) & (pre_n < (pre + size)[:, None])  # neighbour in v's subtree
    above = (pre_n <= pre[:, None]) & (pre[:, None] < pre_n + size_n)  # v in the neighbour's subtree
    unrelated = non_tree & ~inside & ~above
    escapes = (low < pre[ps]) | (high >= pre[ps] + size[ps])  # v's subtree reaches outside its parent's
    joined_up = ~root & (parent > 0) & escapes  # edge of v joined to the edge of its parent
    joined = unrelated | (joined_up[:, None] & (jnp.arange(6) == parent_dir[:, None])) \
        | (child & ~root[:, None] & gather(joined_up))

    def spread(label):
        label = jnp.minimum(label, jnp.min(jnp.where(joined, gather(label), big), axis=1))
        return _take(label, label)

    label = _fixed_point(spread, ids)
    child_label = gather(label)
    split_below = jnp.any(child & (child_label != label[:, None]), axis=1)
    root_split = jnp.min(jnp.where(child, child_label, big), axis=1) != jnp.max(jnp.where(child, child_label, -1), axis=1)
    return jnp.where(root, root_split & jnp.any(child, axis=1), split_below)


def _pack(flags: jax.Array) -> jax.Array:
    """(..., N) bool -> (..., ceil(N / 32)) uint32 bit sets (bit x % 32 of word x // 32)."""
    n = flags.shape[-1]
    words = -(-n // 32)
    padded = jnp.pad(flags, [(0, 0)] * (flags.ndim - 1) + [(0, 32 * words - n)]).reshape(flags.shape[:-1] + (words, 32))
    return jnp.sum(jnp.where(padded, jnp.uint32(1) << jnp.arange(32, dtype=jnp.uint32), jnp.uint32(0)),
                   axis=-1, dtype=jnp.uint32)


def cut_vertices_bits(neighbours: jax.Array) -> jax.Array:
    """``cut_vertices`` for every module but module 0 (which never moves: ``[0]`` is False) by
    bit sets instead of the Tarjan-Vishkin fixed points: for every removed module v at once, a
    breadth-first search of the structure without v on ceil(N / 32)-word adjacency rows, one
    fixed point whose rounds are the search's depth. O(N^2 / 32) word operations a round against
    O(N) gathers, but no gathers: the form the dense env's R5 (``envs.mask``) takes, for a GPU
    comparison (``experiments/profile_factored.py``); slower on XLA's CPU back end (2.6x to
    3.4x at N = 64, BENCHMARKS "Scaling in modules"), so the env does not use it."""
    n = neighbours.shape[0]
    ids = jnp.arange(n)
    rows = _pack(jnp.any(neighbours[:, :, None] == ids, axis=1))  # (N, W): face neighbours of m
    keep = ids[None, :] != ids[:, None]  # [v, m]: m is in the structure without v

    def grow(reached):  # (V, N) bool: reached from the start without v
        touches = jnp.any((rows[None, :, :] & _pack(reached)[:, None, :]) != 0, axis=-1)
        return reached | (touches & keep)

    reached = _fixed_point(grow, ids[None, :] == jnp.where(ids == 0, 1, 0)[:, None])
    return (ids != 0) & ~jnp.all(reached | ~keep, axis=1)


def cut_vertices_matmul(neighbours: jax.Array) -> jax.Array:
    """``cut_vertices_bits`` with each search round one (N, N) @ (N, N) product of 0/1 matrices
    (the reached sets of every removed module times the adjacency): dense-matrix work for a
    GPU's matrix units, bfloat16 there (sums of at most N ones, exact), float32 on the CPU. A
    GPU comparison (``experiments/profile_factored.py``), not used by the env."""
    n = neighbours.shape[0]
    ids = jnp.arange(n)
    dtype = jnp.float32 if jax.default_backend() == "cpu" else jnp.bfloat16
    adjacency = jnp.any(neighbours[:, :, None] == ids, axis=1).astype(dtype)  # [m, x]: x is next to m
    keep = ids[None, :] != ids[:, None]  # [v, m]: m is in the structure without v

    def grow(reached):  # (V, N) 0/1: reached from the start without v
        touches = jnp.matmul(reached, adjacency, preferred_element_type=jnp.float32) > 0
        return jnp.where(touches & keep, jnp.ones((), dtype), reached)

    start = ids[None, :] == jnp.where(ids == 0, 1, 0)[:, None]
    reached = _fixed_point(grow, start.astype(dtype)) > 0
    return (ids != 0) & ~jnp.all(reached | ~keep, axis=1)


@struct.dataclass
class Parts:
    """The per-module words both masks are composed from (DESIGN "Moves", world directions):
    ``open_`` (N,) 6-bit: the cell next to j along d is in bounds and empty (R3, R4); ``free``:
    it also has an empty neighbour with everyone in place (R7 for any mover); ``movable`` (N,)
    bool: R1, R5, R6; ``positions``, ``rotations``; ``neighbours`` (N, 6), ``module_neighbours``."""

    positions: jax.Array
    rotations: jax.Array
    open_: jax.Array
    free: jax.Array
    movable: jax.Array
    reaches: jax.Array  # (N,) bool: some target of module i passes R2, R3, R4 and R7
    neighbours: jax.Array


#: R5 of every module as ``parts`` (so the env) computes it when given none: ``cut_vertices``;
#: rebind to ``cut_vertices_bits`` or ``cut_vertices_matmul`` before tracing to compare them.
ALL_CUT_VERTICES = cut_vertices


def parts(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, r5=None) -> Parts:
    """The ``Parts`` of a configuration, in O(N log N) work plus R5 of every module (``r5``, a
    function of ``module_neighbours``; default ``ALL_CUT_VERTICES``)."""
    n = positions.shape[0]
    faces, hood = neighbourhood(positions)
    open_, free = masks.target_bits(positions, hood, bounds)
    grip = (hood & tables.FACE_MASK) != tables.FACE_MASK
    movable = (jnp.arange(n) != 0) & grip & ~(r5 or ALL_CUT_VERTICES)(faces)
    # a free target of another module, or an open cell next to i with another neighbour (i leaves it: R7)
    has_free = free != 0
    other_free = jnp.sum(has_free, dtype=jnp.int32) - has_free.astype(jnp.int32) > 0
    anchored = (hood[:, None] & _FREE_MASK[None, :]) != 0  # (N, 6): the cell next to i along e touches another module
    beside = jnp.any(((open_[:, None] >> jnp.arange(6)) & 1).astype(bool) & anchored, axis=1)
    return Parts(positions, rotations, open_, free, movable, other_free | beside, faces)


def module_mask_of(p: Parts) -> jax.Array:
    """(N,) bool: modules that have at least one legal move (R1..R7)."""
    return p.movable & p.reaches


@struct.dataclass
class MoveWords:
    """A configuration's legal moves in 3N bytes (what an ``actions = "factored"`` observation
    carries instead of the flat mask): ``module`` (N,) bool, the module mask; ``open_`` and
    ``free`` (N,) uint8, the 6-bit words of ``Parts``. With the configuration's positions (any
    common offset) and rotations they give every target mask in O(N) (``words_target_mask``)."""

    module: jax.Array
    open_: jax.Array
    free: jax.Array


def move_words(p: Parts) -> MoveWords:
    """The ``MoveWords`` of ``Parts``."""
    return MoveWords(module_mask_of(p), p.open_.astype(jnp.uint8), p.free.astype(jnp.uint8))


def _target_words(positions: jax.Array, open_: jax.Array, free: jax.Array, i) -> jax.Array:
    """(N,) 6-bit words over world directions of the targets next to each j that module i may
    move to (R2, R3, R4, R7): free ones, and open ones next to i's own cell (it leaves it)."""
    return jnp.where(jnp.arange(positions.shape[0]) != i, _reach(positions, open_, free, positions[i]), 0)


def _reach(positions: jax.Array, open_: jax.Array, free: jax.Array, mover: jax.Array) -> jax.Array:
    """6-bit words (...) of the targets next to modules at ``positions`` (..., 3) with words
    ``open_``, ``free`` that a module at cell ``mover`` may move to (R2, R3, R4, R7): free
    ones, and open ones next to the mover's own cell (it leaves it)."""
    touches = jnp.sum(jnp.abs(positions[..., None, :] + _NORMALS - mover), axis=-1) == 1
    beside = jnp.sum(jnp.where(touches, 1 << jnp.arange(6, dtype=jnp.int32), 0), axis=-1, dtype=jnp.int32)
    return free.astype(jnp.int32) | (open_.astype(jnp.int32) & beside)


def target_words(p: Parts, i) -> jax.Array:
    """``_target_words`` of ``Parts``: (N,) 6-bit words of module i's targets next to each j."""
    return _target_words(p.positions, p.open_, p.free, i)


def words_target_mask(words: MoveWords, positions: jax.Array, rotations: jax.Array, i) -> jax.Array:
    """(N, 6) bool: ``[j, k]`` when module ``i`` may dock onto body face ``k`` of module ``j``
    (all False when ``i`` has no legal move); O(N)."""
    direction = moves.all_docking(rotations)  # (N, 6): [j, k] -> d
    ok = _target_words(positions, words.open_, words.free, i)
    return words.module[i] & (((ok[:, None] >> direction) & 1) != 0)


def words_legal_mask(words: MoveWords, positions: jax.Array, rotations: jax.Array, n_rolls: int) -> jax.Array:
    """The dense (N, N, 6, R) mask composed from ``MoveWords`` (O(N^2))."""
    n = positions.shape[0]
    rows = jax.vmap(lambda i: words_target_mask(words, positions, rotations, i))(jnp.arange(n))
    return jnp.broadcast_to(rows[..., None], (n, n, 6, n_rolls))


def words_allow(words: MoveWords, positions: jax.Array, rotations: jax.Array, i, j, k) -> jax.Array:
    """Whether move ``(i, j, k, r)`` (any valid r) is legal, () bool, in O(N)."""
    ok = _target_words(positions, words.open_, words.free, i)[j]
    return words.module[i] & (((ok >> moves.docking(rotations[j], k)) & 1) != 0)


def target_mask_of(p: Parts, i) -> jax.Array:
    """(N, 6) bool: ``[j, k]`` when module ``i`` may dock onto body face ``k`` of module ``j``
    (all False when ``i`` cannot move)."""
    return words_target_mask(move_words(p), p.positions, p.rotations, i)


def module_mask(positions: jax.Array, rotations: jax.Array, bounds: jax.Array) -> jax.Array:
    """(N,) bool: modules that have at least one legal move (R1..R7)."""
    return module_mask_of(parts(positions, rotations, bounds))


def target_mask(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, i) -> jax.Array:
    """(N, 6) bool: ``[j, k]`` when module ``i`` may dock onto body face ``k`` of module ``j``."""
    return target_mask_of(parts(positions, rotations, bounds), i)


def separates(neighbours: jax.Array, i) -> jax.Array:
    """R5 for one module: () bool, True when the face-connected structure without module ``i``
    (``i != 0``) falls apart (equal to ``cut_vertices(neighbours)[i]``). One breadth-first fixed
    point from module 0 (rounds: its distance to the farthest module), not the five of
    ``cut_vertices``."""
    ids = jnp.arange(neighbours.shape[0], dtype=jnp.int32)
    step = (neighbours >= 0) & (neighbours != i)
    nb = jnp.maximum(neighbours, 0)
    keep = ids != i
    reached = _fixed_point(lambda r: r | (keep & jnp.any(step & _take(r, nb), axis=1)), ids == 0)
    return ~jnp.all(reached | ~keep)


def action_legal(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, i, j, k) -> jax.Array:
    """Whether move ``(i, j, k, r)`` (any valid r) is legal, () bool, for any N: every module's
    face neighbours (O(N log N)), the neighbourhood words of modules ``i`` and ``j`` alone, and R5
    for module ``i`` alone (``separates``)."""
    occupancy = Occupancy.of(positions)
    faces = occupancy.occupant(positions[:, None, :] + _NORMALS)
    hood = _hood_words(occupancy.occupant(positions[jnp.stack([i, j])][:, None, :] + _NEIGHBOURHOOD))
    open_, free = masks.target_bits(positions[j], hood[1], bounds)
    grip = (hood[0] & tables.FACE_MASK) != tables.FACE_MASK
    movable = (i != 0) & grip & ~separates(faces, i)
    ok = jnp.where(j != i, _reach(positions[j], open_, free, positions[i]), 0)
    return movable & (((ok >> moves.docking(rotations[j], k)) & 1) != 0)


def legal_mask(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, n_rolls: int) -> jax.Array:
    """The two masks composed into the dense (N, N, 6, R) form, equal to ``envs.mask.legal_mask``
    (and ``reconfig.core.rules.legal_mask``) for any N."""
    return words_legal_mask(move_words(parts(positions, rotations, bounds)), positions, rotations, n_rolls)


def random_move(key: jax.Array, positions: jax.Array, rotations: jax.Array, bounds: jax.Array, n_rolls: int):
    """A uniformly random legal module, then a uniformly random legal target of it and roll:
    ``(i, j, k, r)`` int32, and whether any move was legal (Gumbel-max over each mask, finite
    ``finfo.min`` logits off it: O(N) per draw, never the dense mask)."""
    n = positions.shape[0]
    pick_module, pick_target, pick_roll = jax.random.split(key, 3)
    p = parts(positions, rotations, bounds)
    movable = module_mask_of(p)
    low = jnp.finfo(jnp.float32).min
    i = jax.random.categorical(pick_module, jnp.where(movable, 0.0, low)).astype(jnp.int32)
    t = jax.random.categorical(pick_target, jnp.where(target_mask_of(p, i).reshape(-1), 0.0, low)).astype(jnp.int32)
    r = jax.random.randint(pick_roll, (), 0, n_rolls)
    return (i, t // 6, t % 6, r), jnp.any(movable) & (n > 1)


def action_rules(actions: str):
    """``(legal_mask, action_legal)`` of an action form (``ACTION_FORMS``), both with the
    signatures of ``envs.mask``'s; the same rules, so the same masks, either way."""
    if actions == "dense":
        return masks.legal_mask, masks.action_legal
    if actions == "factored":
        return legal_mask, action_legal
    raise ValueError(f"actions: expected one of {ACTION_FORMS}, got {actions!r}")


def check_size(n_modules: int, bounds: int, actions: str) -> None:
    """ValueError when an action form cannot hold ``n_modules`` modules or ``bounds``."""
    action_rules(actions)
    if actions == "dense" and n_modules > masks.MAX_MODULES:
        raise ValueError(f"the dense action form holds at most {masks.MAX_MODULES} modules, got {n_modules} "
                         "(actions = \"factored\" holds any N)")
    if actions == "factored" and bounds > MAX_BOUNDS:
        raise ValueError(f"the factorised action form holds bounds up to {MAX_BOUNDS}, got {bounds}")
