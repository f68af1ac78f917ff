"""The factorised action form for any N: the module to move, then the target face.

The dense mask of DESIGN "Moves" has N * N * 6 * R entries (393,216 at N = 256 without rolls)
and ``envs.mask`` builds it from N x N pair words and 32-bit R5 rows (at most 32 modules). Here
the same rules are split in two masks, composed exactly: ``module_mask`` (N,) says which modules
have a legal move, ``target_mask(i)`` (N, 6) which body faces ``k`` of which modules ``j``
module ``i`` may dock onto; action ``(i, j, k, r)`` is legal iff ``module_mask[i] &
target_mask(i)[j, k]`` and ``0 <= r < R``. Both come from O(N) per-module words:

- cells are looked up by sorting the modules' cell keys once (``Occupancy``), so each module's
  face neighbours and its 24-bit neighbourhood word (``envs.tables``) cost 24 binary searches
  (on a GPU at moderate N, 24 comparisons with every module's key: ``occupants``); R3, R4, R6
  and R7 follow from those words (``envs.mask.target_bits``);
- R5 for every module at once is Tarjan and Vishkin's parallel biconnectivity
  (``cut_vertices``): a breadth-first spanning tree and the connected components of the
  auxiliary graph on tree edges, each a fixed-point iteration of elementwise gathers over the
  six faces (rounds: the tree's height, or the components' diameter); the preorder numbers and
  subtree sizes by pointer jumping along an Euler tour, the subtrees' low/high values by a
  sparse table, in O(log N) static rounds; no sequential search.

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
#: Module counts for which a GPU looks cells up by comparisons (``occupants``).
_COMPARED_MODULES = range(32, 65)


@jax.custom_batching.custom_vmap
def _take(values: jax.Array, index: jax.Array) -> jax.Array:
    """``values[index]`` for a 1-D ``values`` and in-range ``index`` of any shape (``take``
    with clipping: several times faster than ``values[index]`` on XLA's CPU back end). Under
    ``vmap``, one gather from the lanes' values laid end to end (``_take_lanes``: on an H200
    the N = 64 env step 1.16x as fast)."""
    return jnp.take(values, index, mode="clip")


@_take.def_vmap
def _take_lanes(axis_size: int, in_batched, values: jax.Array, index: jax.Array):
    """``_take`` of a batch of lanes: each lane's index offset into the flattened values, so the
    gather needs no lane number beside each index (``vmap`` of ``take`` concatenates one)."""
    values_batched, index_batched = in_batched
    if not values_batched:
        return _take(values, index), True
    if not index_batched:
        index = jnp.broadcast_to(index, (axis_size,) + index.shape)
    length = values.shape[1]
    lane = (jnp.arange(axis_size, dtype=jnp.int32) * length).reshape((-1,) + (1,) * (index.ndim - 1))
    return _take(values.reshape(-1), jnp.clip(index.astype(jnp.int32), 0, length - 1) + lane), True


def kept(x):
    """``x`` (any pytree), computed once and stored: an ``optimization_barrier``, so that XLA does
    not fuse its producers into the kernels that gather from it. Fused, every element that reads
    it redoes its computation; on an H100 (not an H200) the fusion reading ``cut_vertices``'
    ``joined_up`` re-derived the sparse table of ``_subtree_extremes`` per look-up, 17 % of an
    N = 64 env step (BENCHMARKS "Goal status carried; the step traced on an H100"); on an H200
    the goal distance's sum made one kernel with four of the state's selects, 10 % of it."""
    return lax.optimization_barrier(x)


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


def _compares_cells(n_modules: int) -> bool:
    """Whether ``occupants`` compares every cell with every module instead of sorting and
    searching: off the CPU for ``_COMPARED_MODULES`` (on an H100 the comparisons took 0.80x the
    time at N = 32, 0.83x at 64, 1.6x to 3.1x at 16, 128 and 256; on XLA's CPU back end 7.3x at 64:
    BENCHMARKS "Scaling in modules")."""
    return jax.default_backend() != "cpu" and n_modules in _COMPARED_MODULES


def occupants(positions: jax.Array, cells: jax.Array, compare: bool | None = None) -> jax.Array:
    """The module in each cell (..., 3) of the structure at ``positions`` (N, 3), -1 where
    the cell is empty: by ``Occupancy`` (a sort, then O(log N) gathers a cell) or, with
    ``compare`` (default ``_compares_cells``), by comparing each cell's key with every
    module's (O(N), no gathers)."""
    n = positions.shape[0]
    if not (_compares_cells(n) if compare is None else compare):
        return Occupancy.of(positions).occupant(cells)
    hit = _keys(cells)[..., None] == _keys(positions)
    return jnp.max(jnp.where(hit, jnp.arange(n, dtype=jnp.int32), -1), axis=-1)


#: How ``neighbourhood`` finds the occupants of each module's 24 neighbouring cells
#: (``occupants``): ``sorted``, a sort and binary searches; ``compared``, every module's key.
LOOKUPS = ("sorted", "compared")


def neighbourhood(positions: jax.Array, lookup: str | None = None) -> tuple[jax.Array, jax.Array]:
    """``(faces, hood)``: ``faces[m, d]`` the module next to m along world direction d, -1 if
    none, (N, 6) int32; ``hood[m]`` the 24-bit neighbourhood word of ``envs.tables``, (N,).
    ``lookup``: one of ``LOOKUPS`` (default ``_compares_cells``' choice); the same words each way."""
    if lookup is not None and lookup not in LOOKUPS:
        raise ValueError(f"lookup: expected one of {LOOKUPS}, got {lookup!r}")
    compare = None if lookup is None else lookup == "compared"
    near = occupants(positions, positions[:, None, :] + _NEIGHBOURHOOD, compare=compare)  # (N, 24)
    return near[:, :6], _hood_words(near)


def _hood_bits(offsets: jax.Array) -> jax.Array:
    """The neighbourhood bit (``1 << b`` of ``tables.NEIGHBOURHOOD[b]``) of each offset
    (..., 3), 0 where it is not in the neighbourhood; (...) int32, no search."""
    return masks.offset_bits(offsets) & tables.NEIGHBOURHOOD_MASK


@struct.dataclass
class Neighbourhood:
    """``neighbourhood``'s words of a configuration: ``faces`` (N, 6) int32, the module next to
    each module along each world direction (-1 none), and ``hood`` (N,) int32, the 24-bit
    neighbourhood words. ``moved`` keeps them up to date move by move in O(N), with no look-up."""

    faces: jax.Array
    hood: jax.Array

    @classmethod
    def of(cls, positions: jax.Array, lookup: str | None = None) -> Neighbourhood:
        """The words of the structure at ``positions`` (N, 3), looked up (``neighbourhood``)."""
        return cls(*neighbourhood(positions, lookup))

    def moved(self, positions: jax.Array, i, cell: jax.Array) -> Neighbourhood:
        """The words after module ``i`` leaves ``positions[i]`` for the empty ``cell`` (3,),
        every other module staying at ``positions``; equal to ``of`` the moved structure, in
        O(N): each module's bits of the two cells flip, and module ``i``'s own row is read from
        every module's offset to ``cell``."""
        n = positions.shape[0]
        others = jnp.arange(n) != i
        left = jnp.where(others, _hood_bits(positions[i] - positions), 0)  # (N,): bit of i's old cell
        arrived = jnp.where(others, _hood_bits(cell - positions), 0)  # (N,): bit of its new cell
        hood = (self.hood & ~left) | arrived
        own = jnp.where(others, _hood_bits(positions - cell), 0)  # i's bit of each module
        hood = hood.at[i].set(jnp.sum(own, dtype=jnp.int32))  # distinct cells: distinct bits
        next_to = ((arrived[:, None] >> jnp.arange(6)) & 1) != 0  # [m, d]: cell is next to m along d
        faces = jnp.where(next_to, i, jnp.where(self.faces == i, -1, self.faces))
        beside = ((own[:, None] >> jnp.arange(6)) & 1) != 0  # [m, d]: m is next to cell along d
        row = jnp.max(jnp.where(beside, jnp.arange(n, dtype=faces.dtype)[:, None], -1), axis=0)
        return Neighbourhood(faces.at[i].set(row), hood)


def _hood_words(near: jax.Array) -> jax.Array:
    """The neighbourhood words (...) of the occupants (..., 24) of ``tables.NEIGHBOURHOOD``."""
    return jnp.sum(jnp.where(near >= 0, 1 << jnp.arange(24, dtype=jnp.int32), 0), axis=-1, dtype=jnp.int32)


def module_neighbours(positions: jax.Array) -> jax.Array:
    """``[m, d]``: the module in the cell next to module m along world direction d, -1 if
    none; (N, 6) int32."""
    return neighbourhood(positions)[0]


def r5_dtypes(n_modules: int) -> tuple[str, ...]:
    """The integer types ``cut_vertices`` can number ``n_modules`` modules' tour slots in."""
    return tuple(t for t in ("int8", "int16", "int32") if 2 * n_modules + 1 <= jnp.iinfo(t).max)


def _r5_dtype(n_modules: int):
    """``cut_vertices``' default integer type: int16 where it numbers the tour slots (half the
    bytes every round gathers: on an H100 at B = 65,536 the env 1.11x as fast as with int32 at
    N = 64 and 1.38x at 32; on this CPU about as fast or faster: BENCHMARKS "Scaling in
    modules"), else int32."""
    return jnp.dtype("int16" if "int16" in r5_dtypes(n_modules) else "int32")


def _module_dtype(n_modules: int, dtype):
    """``cut_vertices``' default type of the module numbers, depths and labels (up to N + 2) for
    tour slots of type ``dtype``: off the CPU the narrowest that holds them (its fixed points
    gather them every round: int8 up to 125 modules, half the bytes of the int16 that the tour
    needs beyond 63; on an H200 at N = 64 the env 1.04x as fast), on XLA's CPU back end
    ``dtype`` itself (int8 there 0.76x as fast: BENCHMARKS "Scaling in modules")."""
    if jax.default_backend() == "cpu":
        return dtype
    narrow = jnp.dtype(next(t for t in ("int8", "int16", "int32") if n_modules + 2 <= jnp.iinfo(t).max))
    return min(narrow, dtype, key=lambda t: t.itemsize)


def _fixed_point(f, x, index=None):
    """Iterate ``f`` from ``x`` until nothing changes (``f`` must be idempotent at its fixed
    point); off the CPU ``_GPU_ROUNDS_PER_CHECK`` rounds between checks. With ``index`` (an
    array ``f`` gathers at), ``f(y, index)``: off the CPU the index rides in the loop's state
    and is ``kept`` in every round, so that XLA does not hoist its lanes' int32 flat form
    (``_take_lanes``) out of the loop and read that, four times the bytes of an int8 index,
    every round (on XLA's CPU back end the hoisted form is the faster)."""
    per_check = 1 if jax.default_backend() == "cpu" else _GPU_ROUNDS_PER_CHECK

    def once(c):
        y, i = c
        if i is None:
            return f(y), i
        i = kept(i) if per_check > 1 else i  # kept and carried on: a value of the loop, never hoisted
        return f(y, i), i

    def rounds(c):
        return once(c) if per_check == 1 else lax.fori_loop(0, per_check, lambda _, d: once(d), c)

    def changed(a, b):
        return jnp.any(jnp.stack([jnp.any(u != v) for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b))]))

    def body(carry):
        (y, i), _ = carry
        z, i = rounds((y, i))
        return (z, i), changed(y, z)

    return lax.while_loop(lambda c: c[1], body, ((x, index), jnp.bool_(True)))[0][0]


def cut_vertices(neighbours: jax.Array, dtype=None, module_dtype=None) -> jax.Array:
    """R5 for every module at once: ``[m]`` is True when the structure without m falls apart
    (m is a cut vertex), (N,) bool, for a face-connected structure with ``neighbours`` from
    ``module_neighbours``. Tarjan-Vishkin: in a breadth-first spanning tree from module 0 with
    preorder numbers ``pre`` and subtree sizes (``_tour_ranks``), ``low``/``high`` are the
    least/greatest ``pre`` a non-tree edge from a subtree reaches (``_subtree_extremes``); tree
    edges (named by their child) are joined when a non-tree edge links two unrelated subtrees,
    or when the child's subtree reaches outside its parent's; m is a cut vertex exactly when its
    tree edges fall in two or more components. Two fixed points (the tree's height, the
    components' diameter) and O(log N) static rounds. ``dtype``: the integer type of the tour
    slots and preorder numbers (default ``_r5_dtype``), ``module_dtype`` that of the module
    numbers, depths and labels the fixed points gather (default ``_module_dtype``); the same
    result in any types that hold them."""
    n = neighbours.shape[0]
    dtype = _r5_dtype(n) if dtype is None else jnp.dtype(dtype)
    if dtype.name not in r5_dtypes(n):
        raise ValueError(f"cut_vertices: {dtype} cannot number the {2 * n + 1} tour slots of {n} modules")
    narrow = _module_dtype(n, dtype) if module_dtype is None else jnp.dtype(module_dtype)
    if n + 2 > jnp.iinfo(narrow).max:
        raise ValueError(f"cut_vertices: {narrow} cannot number the depths of {n} modules")
    ids = jnp.arange(n, dtype=narrow)
    big = jnp.asarray(n + 1, narrow)
    has = neighbours >= 0
    nb = jnp.maximum(neighbours, 0).astype(narrow)
    root = ids == 0

    def gather(x):  # x[neighbour] per face, (N, 6)
        return _take(x, nb)

    def least(x, at):  # min of x over the modules ``at`` (N, 6): each one's own where no edge counts
        return jnp.min(_take(x, at), axis=1)

    own = ids[:, None]
    depth = _fixed_point(lambda d, at: jnp.minimum(d, least(d, at) + 1), jnp.where(root, 0, big),
                         jnp.where(has, nb, own))
    up = has & (gather(depth) == depth[:, None] - 1)
    parent_dir = jnp.argmax(up, axis=1).astype(dtype)
    parent = jnp.where(root, jnp.asarray(-1, narrow), jnp.take_along_axis(nb, parent_dir[:, None], axis=1)[:, 0])
    child = has & (gather(parent) == ids[:, None])  # [v, d]: the neighbour across d is v's child
    tree_dir = child | (jnp.arange(6) == parent_dir[:, None]) & ~root[:, None]
    non_tree = has & ~tree_dir

    pre, size = _tour_ranks(nb.astype(dtype), parent.astype(dtype), parent_dir, tree_dir, root)
    low0 = jnp.minimum(pre, jnp.min(jnp.where(non_tree, gather(pre), big.astype(dtype)), axis=1))
    high0 = jnp.maximum(pre, jnp.max(jnp.where(non_tree, gather(pre), jnp.asarray(-1, dtype)), axis=1))
    low, high = _subtree_extremes(pre, size, low0, high0)

    pre_n, size_n = gather(pre), gather(size)
    inside = (pre[:, None] <= pre_n) & (pre_n < (pre + size)[:, None])  # neighbour in v's subtree
    above = (pre_n <= pre[:, None]) & (pre[:, None] < pre_n + size_n)  # v in the neighbour's subtree
    unrelated = non_tree & ~inside & ~above
    ps = jnp.maximum(parent, 0)
    escapes = (low < pre[ps]) | (high >= pre[ps] + size[ps])  # v's subtree reaches outside its parent's
    joined_up = kept(~root & (parent > 0) & escapes)  # edge of v joined to the edge of its parent
    joined = unrelated | (joined_up[:, None] & (jnp.arange(6) == parent_dir[:, None])) \
        | (child & ~root[:, None] & gather(joined_up))

    def spread(label, at):
        label = jnp.minimum(label, least(label, at))
        return _take(label, label)

    label = _fixed_point(spread, ids, jnp.where(joined, nb, own))
    child_label = gather(label)
    split_below = jnp.any(child & (child_label != label[:, None]), axis=1)
    root_split = (jnp.min(jnp.where(child, child_label, big), axis=1)
                  != jnp.max(jnp.where(child, child_label, jnp.asarray(-1, dtype)), axis=1))
    return jnp.where(root, root_split & jnp.any(child, axis=1), split_below)


def _next_tree_face(tree_dir: jax.Array) -> jax.Array:
    """``[u, f]``: the first face after ``f`` in cyclic face order (``f`` itself last) across
    which module u has a tree edge; (N, 6) int32 from ``tree_dir`` (N, 6) bool."""
    after = (jnp.arange(6)[:, None] + jnp.arange(1, 7)[None, :]) % 6  # [f, o]: the o-th face after f
    cand = tree_dir[:, after]  # (N, 6, 6)
    return jnp.take_along_axis(jnp.broadcast_to(after, cand.shape), jnp.argmax(cand, axis=2)[..., None], axis=2)[..., 0]


def _tour_ranks(nb, parent, parent_dir, tree_dir, root):
    """``(pre, size)`` of the rooted spanning tree, by an Euler tour of its edges ranked by
    pointer jumping (``ceil(log2 2N)`` rounds, not the tree's height). Slot v is the edge down
    from v's parent into v, slot N + v the edge back up, slot 2N the tour's end; the tour takes
    each module's tree faces in cyclic order from the face it entered by."""
    n, dtype = nb.shape[0], nb.dtype
    ids = jnp.arange(n, dtype=dtype)
    end = jnp.asarray(2 * n, dtype)
    after = _next_tree_face(tree_dir).astype(dtype)
    first = jnp.argmax(tree_dir[0]).astype(dtype)  # the root's first tree face

    def flat(u, d):  # the index of face d of module u in an (N, 6) array (int32: 6N is beyond int8)
        return 6 * u.astype(jnp.int32) + d

    def slot(u, d):  # the tour slot that leaves module u across face d
        return jnp.where(root[u] & (d == first), end,
                         jnp.where(~root[u] & (d == parent_dir[u]), n + u, _take(nb.reshape(-1), flat(u, d))))

    ps = jnp.maximum(parent, 0)
    back = _OPPOSITE.astype(dtype)[parent_dir]  # the face of the parent that v hangs on
    down_next = slot(ids, jnp.take_along_axis(after, parent_dir[:, None], axis=1)[:, 0])
    up_next = slot(ps, _take(after.reshape(-1), flat(ps, back)))
    succ = jnp.concatenate([jnp.where(root, end, down_next), jnp.where(root, end, up_next), end[None]])
    count = jnp.concatenate([jnp.where(root, 0, 1), jnp.zeros(n + 1, jnp.int32)]).astype(dtype)

    def jump(_, carry):  # count[s]: down edges in the 2^t slots of the tour from s on
        count, succ = carry
        return count + _take(count, succ), _take(succ, succ)

    rounds = (2 * n).bit_length()
    if jax.default_backend() == "cpu":
        count = lax.fori_loop(0, rounds, jump, (count, succ))[0]
    else:  # unrolled, each round kept: a loop copies its slots every round (H100, N = 64: env 1.06x; CPU: slower)
        carry = (count, succ)
        for t in range(rounds):
            carry = kept(jump(t, carry))
        count = carry[0]
    pre = jnp.where(root, 0, n - count[:n])
    size = jnp.where(root, n, count[:n] - count[n:2 * n])
    return pre, size


def _subtree_extremes(pre, size, low0, high0):
    """``(low, high)``: the least ``low0`` and greatest ``high0`` over each module's subtree,
    the preorder interval ``[pre, pre + size)``, by a sparse table (``log2 N`` levels of
    shifts and two look-ups a module, not a fixed point over the tree's height)."""
    n, dtype = pre.shape[0], pre.dtype
    order = jnp.zeros(n, dtype).at[pre].set(jnp.arange(n, dtype=dtype))
    levels = max(n.bit_length() - 1, 0)
    lows, highs = [_take(low0, order)], [_take(high0, order)]
    for t in range(levels):  # each level kept (``kept``), not recomputed inside its readers
        span = 1 << t
        low, high = kept((
            jnp.minimum(lows[-1], jnp.concatenate([lows[-1][span:], jnp.full(span, n + 1, dtype)])),
            jnp.maximum(highs[-1], jnp.concatenate([highs[-1][span:], jnp.full(span, -1, dtype)]))))
        lows.append(low)
        highs.append(high)
    size = size.astype(jnp.int32)  # table indices reach levels * N
    level = 31 - lax.clz(size)
    left = level * n + pre
    right = level * n + pre + size - (1 << level)
    low_table, high_table = kept((jnp.concatenate(lows), jnp.concatenate(highs)))
    return (jnp.minimum(_take(low_table, left), _take(low_table, right)),
            jnp.maximum(_take(high_table, left), _take(high_table, right)))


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


def parts(positions: jax.Array, rotations: jax.Array, bounds: jax.Array, near: Neighbourhood | None = None) -> Parts:
    """The ``Parts`` of a configuration, in O(N log N) work plus R5 of every module
    (``cut_vertices``); ``near``, the configuration's ``Neighbourhood`` where the caller keeps
    it (O(N) then, plus R5), else looked up."""
    n = positions.shape[0]
    faces, hood = (near.faces, near.hood) if near is not None else neighbourhood(positions)
    open_, free = masks.target_bits(positions, hood, bounds)
    grip = (hood & tables.FACE_MASK) != tables.FACE_MASK
    movable = (jnp.arange(n) != 0) & grip & ~cut_vertices(faces)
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
    point from module 0 (rounds: its distance to the farthest module), not the two of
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
    n = positions.shape[0]
    cells = jnp.concatenate([(positions[:, None, :] + _NORMALS).reshape(-1, 3),
                             (positions[jnp.stack([i, j])][:, None, :] + _NEIGHBOURHOOD).reshape(-1, 3)])
    near = occupants(positions, cells)
    faces = near[:6 * n].reshape(n, 6)
    hood = _hood_words(near[6 * n:].reshape(2, -1))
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
