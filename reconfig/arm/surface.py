"""The surface map of a structure (paper Alg. 2) and A* over it (paper eq. 3).

Nodes are the free faces: face ``l`` (body frame) of module ``C`` is node ``C*6 + l`` when the
cell across it holds no module. Every free face has exactly four edges of weight 1, one per
tangent direction ``t`` (the four world directions perpendicular to its outward normal ``n``),
to the first of these that applies:

- **concave** corner: the cell ``C + n + t`` holds module ``D``: join face ``-t`` of ``D``
  (both faces look into the same free cell ``C + n``);
- **flat** neighbour: the cell ``C + t`` holds module ``E``: join face ``n`` of ``E`` (same
  plane, adjacent free cells);
- **convex** edge: otherwise join face ``t`` of ``C`` itself (around the edge of one module,
  through the free corner cell ``C + n + t``).

Faces are joined exactly when the arm's end, or a module carried one cell off the surface,
can pass from one to the other along the surface. The rule is symmetric. The map of a
configuration minus the carried module is built with ``removed=(i,)``, after each grab and
release. Each edge changes the Manhattan distance between face centres by exactly one, so
that distance is an admissible, consistent A* heuristic.
"""

from __future__ import annotations

import dataclasses
import heapq
import itertools

import numpy as np

from reconfig.core import lattice

EDGE_KINDS = ("flat", "convex", "concave")


def face_id(module: int, body_face: int) -> int:
    """Surface-map node id ``C*6 + l`` (paper eq. 2, 0-based)."""
    return int(module) * 6 + int(body_face)


def split_face_id(node: int) -> tuple[int, int]:
    """``(module, body face)`` of a node id."""
    return divmod(int(node), 6)


@dataclasses.dataclass(frozen=True, eq=False)
class SurfaceMap:
    """Free faces and their edges. ``direction[node]`` is the world direction (0..5) of the
    face's outward normal, ``centre[node]`` its centre, ``cell[node]`` the free cell across it;
    ``edges[node]`` lists ``(neighbour, kind)``."""

    direction: dict[int, int]
    centre: dict[int, np.ndarray]
    cell: dict[int, tuple[int, int, int]]
    edges: dict[int, tuple[tuple[int, str], ...]]

    @property
    def nodes(self) -> tuple[int, ...]:
        return tuple(sorted(self.direction))

    def neighbours(self, node: int) -> tuple[int, ...]:
        return tuple(n for n, _kind in self.edges[node])

    def faces_into(self, cell) -> tuple[int, ...]:
        """Free faces that look into ``cell``."""
        c = tuple(int(x) for x in cell)
        return tuple(n for n in self.nodes if self.cell[n] == c)

    def edge_list(self) -> list[tuple[int, int, str]]:
        """Each undirected edge once, as ``(a, b, kind)`` with ``a < b``."""
        return [(a, b, k) for a in self.nodes for b, k in self.edges[a] if a < b]


def _cell(v) -> tuple[int, int, int]:
    return tuple(int(x) for x in v)


def build_surface_map(positions, rotations, removed=()) -> SurfaceMap:
    """The surface map of the modules at ``positions`` with ``rotations``, ignoring ``removed``."""
    positions = np.asarray(positions, dtype=np.int64)
    rotations = np.asarray(rotations, dtype=np.int64)
    skip = {int(m) for m in removed}
    occupant = {_cell(p): m for m, p in enumerate(positions) if m not in skip}

    def node(module: int, direction: int) -> int:
        return face_id(module, lattice.POSES[rotations[module]][direction])

    direction, centre, cell = {}, {}, {}
    for c, m in occupant.items():
        for d, n in enumerate(lattice.FACE_NORMALS):
            across = _cell(np.asarray(c) + n)
            if across not in occupant:
                f = node(m, d)
                direction[f], cell[f] = d, across
                centre[f] = np.asarray(c, dtype=np.float64) + 0.5 * n
    edges = {}
    for f, d in direction.items():
        m, _ = split_face_id(f)
        c = positions[m]
        n = lattice.FACE_NORMALS[d]
        out = []
        for td, t in enumerate(lattice.FACE_NORMALS):
            if td == d or td == lattice.OPPOSITE_FACE[d]:
                continue
            corner = occupant.get(_cell(c + n + t))
            side = occupant.get(_cell(c + t))
            if corner is not None:
                out.append((node(corner, lattice.OPPOSITE_FACE[td]), "concave"))
            elif side is not None:
                out.append((node(side, d), "flat"))
            else:
                out.append((node(m, td), "convex"))
        edges[f] = tuple(out)
    return SurfaceMap(direction, centre, cell, edges)


def manhattan(surface: SurfaceMap, a: int, b: int) -> float:
    """Manhattan distance between the centres of faces ``a`` and ``b``."""
    return float(np.abs(surface.centre[a] - surface.centre[b]).sum())


def shortest_path(surface: SurfaceMap, start: int, goal: int, heuristic: bool = True) -> list[int] | None:
    """A shortest face path from ``start`` to ``goal`` (both included), or None if unconnected.

    A* with the Manhattan heuristic between face centres; ``heuristic=False`` is Dijkstra.
    """
    if start not in surface.direction or goal not in surface.direction:
        raise ValueError(f"faces {start} and {goal} must both be free faces of the map")
    h = (lambda f: manhattan(surface, f, goal)) if heuristic else (lambda f: 0.0)
    tie = itertools.count()
    frontier = [(h(start), next(tie), start)]
    cost = {start: 0}
    parent: dict[int, int] = {}
    closed = set()
    while frontier:
        _f, _t, node = heapq.heappop(frontier)
        if node == goal:
            path = [node]
            while path[-1] in parent:
                path.append(parent[path[-1]])
            return path[::-1]
        if node in closed:
            continue
        closed.add(node)
        for nb in surface.neighbours(node):
            g = cost[node] + 1
            if g < cost.get(nb, np.inf):
                cost[nb] = g
                parent[nb] = node
                heapq.heappush(frontier, (g + h(nb), next(tie), nb))
    return None


def hop_distances(surface_map: SurfaceMap, start: int) -> dict[int, int]:
    """Number of edges from ``start`` to every face reachable from it (breadth-first)."""
    dist, frontier = {start: 0}, [start]
    while frontier:
        nxt = []
        for f in frontier:
            for nb in surface_map.neighbours(f):
                if nb not in dist:
                    dist[nb] = dist[f] + 1
                    nxt.append(nb)
        frontier = nxt
    return dist


def path_cells(surface: SurfaceMap, path: list[int]) -> list[tuple[int, int, int]]:
    """Free cells a module carried one cell off the surface visits along a face path: the
    cells across each face, with the corner cell of each convex edge, without repeats."""
    cells: list[tuple[int, int, int]] = []
    for a, b in zip(path, path[1:] + [None]):
        if not cells or cells[-1] != surface.cell[a]:
            cells.append(surface.cell[a])
        if b is not None and dict(surface.edges[a])[b] == "convex":
            corner = _cell(np.asarray(surface.cell[a]) + lattice.FACE_NORMALS[surface.direction[b]])
            cells.append(corner)
    return cells
