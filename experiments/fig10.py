"""Figure 10 of the paper: the surface map of a structure and an A* face path from Ps to Pt.

    .venv/bin/python experiments/fig10.py [--seed 0] [--modules 16] [--start F --goal F] [--out out/fig10.png]

The structure is the start configuration of the paper-style 16-module task of ``--seed``
(``reconfig.core.generate.paper_task``) or, with ``--modules`` other than 16, a random polycube.
Without ``--start``/``--goal`` the two faces farthest apart on the map are used. Nodes are
free-face centres; edges are drawn by kind (flat, convex, concave); the path is thick.
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from reconfig.arm import surface
from reconfig.core import generate  # noqa: E402

EDGE_COLOURS = {"flat": "#4c72b0", "convex": "#55a868", "concave": "#c44e52"}


def cube_faces(centre) -> list[np.ndarray]:
    corners = np.array(list(itertools.product((-0.5, 0.5), repeat=3))) + centre
    faces = []
    for axis in range(3):
        for side in (-0.5, 0.5):
            quad = corners[np.isclose(corners[:, axis] - centre[axis], side)]
            order = [0, 1, 3, 2]
            faces.append(quad[order])
    return faces


def farthest_pair(surf: surface.SurfaceMap) -> tuple[int, int]:
    """Two faces of the largest component with the longest shortest path between them."""
    first = surface.hop_distances(surf, surf.nodes[0])
    a = max(first, key=lambda f: (first[f], -f))
    from_a = surface.hop_distances(surf, a)
    return a, max(from_a, key=lambda f: (from_a[f], -f))


def draw(positions, surf: surface.SurfaceMap, path: list[int], out: Path, title: str) -> None:
    fig = plt.figure(figsize=(9, 8))
    ax = fig.add_subplot(projection="3d")
    quads = [q for p in positions for q in cube_faces(np.asarray(p, dtype=float))]
    ax.add_collection3d(Poly3DCollection(quads, facecolor=(0.75, 0.75, 0.8, 0.25), edgecolor=(0.3, 0.3, 0.35, 0.5), lw=0.5))
    for kind, colour in EDGE_COLOURS.items():
        segs = [(surf.centre[a], surf.centre[b]) for a, b, k in surf.edge_list() if k == kind]
        ax.add_collection3d(Line3DCollection(segs, colors=colour, linewidths=0.8, alpha=0.7, label=f"{kind} edge"))
    centres = np.array([surf.centre[n] for n in surf.nodes])
    ax.scatter(*centres.T, s=6, c="k", depthshade=False)
    route = np.array([surf.centre[n] for n in path])
    ax.plot(*route.T, c="#dd8452", lw=3.0, label=f"A* path, {len(path) - 1} edges")
    for node, name in ((path[0], "Ps"), (path[-1], "Pt")):
        c = surf.centre[node]
        ax.scatter(*c, s=60, c="#dd8452", edgecolors="k", depthshade=False)
        ax.text(*(c + 0.15), f"{name} ({node})", fontsize=11, weight="bold")
    lo, hi = np.min(positions, axis=0) - 1, np.max(positions, axis=0) + 1
    span = float(np.max(hi - lo))
    for setter, low in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), lo):
        setter(low, low + span)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.set_title(title)
    ax.legend(loc="upper left", fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp.png")
    fig.savefig(tmp, dpi=130, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(out)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--modules", type=int, default=16)
    parser.add_argument("--start", type=int, default=None, help="start face id C*6+l (Ps)")
    parser.add_argument("--goal", type=int, default=None, help="goal face id C*6+l (Pt)")
    parser.add_argument("--out", default="out/fig10.png")
    args = parser.parse_args(argv)
    if args.modules == 16:
        task = generate.paper_task(args.seed).task
    else:
        task = generate.random_goal_task(args.seed, args.modules)
    surf = surface.build_surface_map(task.positions, task.rotations)
    start, goal = farthest_pair(surf)
    start = start if args.start is None else args.start
    goal = goal if args.goal is None else args.goal
    if start not in surf.direction or goal not in surf.direction:
        parser.error(f"--start and --goal must be free faces; free faces are {list(surf.nodes)}")
    path = surface.shortest_path(surf, start, goal)
    if path is None:
        parser.error(f"faces {start} and {goal} are not connected on the surface")
    plain = surface.shortest_path(surf, start, goal, heuristic=False)
    print(f"{task.name}: {len(surf.nodes)} free faces, {len(surf.edge_list())} edges")
    print(f"A* path {start} -> {goal}: {len(path) - 1} edges (Dijkstra {len(plain) - 1}): {' -> '.join(map(str, path))}")
    draw(task.positions, surf, path, Path(args.out), f"Surface map of {task.name} and the A* path from Ps to Pt")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
