"""Surface map (paper Alg. 2) and A*: hand cases, structure of the graph, networkx as oracle."""

import networkx as nx
import numpy as np
import pytest

from reconfig.arm import surface
from reconfig.core import generate, lattice


def surface_of(cells, rotations=None):
    cells = np.array(cells, dtype=np.int64)
    rots = np.zeros(len(cells), dtype=np.int64) if rotations is None else np.asarray(rotations)
    return surface.build_surface_map(cells, rots)


def kinds(surf):
    out = {k: 0 for k in surface.EDGE_KINDS}
    for _a, _b, k in surf.edge_list():
        out[k] += 1
    return out


def test_single_cube_has_six_faces_and_twelve_convex_edges():
    surf = surface_of([[0, 0, 0]])
    assert surf.nodes == tuple(range(6))
    assert kinds(surf) == {"flat": 0, "convex": 12, "concave": 0}


def test_two_cubes_join_their_side_faces_flat():
    surf = surface_of([[0, 0, 0], [1, 0, 0]])
    assert len(surf.nodes) == 10
    assert kinds(surf) == {"flat": 4, "convex": 16, "concave": 0}
    assert (surface.face_id(1, 1), "flat") in surf.edges[surface.face_id(0, 1)]


def test_l_shape_has_a_concave_corner():
    surf = surface_of([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    a, b = surface.face_id(1, 1), surface.face_id(2, 0)  # +y of (1,0,0) and +x of (0,1,0)
    assert (b, "concave") in surf.edges[a]
    assert surf.cell[a] == surf.cell[b] == (1, 1, 0)


def test_node_ids_use_body_faces():
    rot = lattice.rotation_index(lattice.roll_matrix(4, 1))  # quarter turn about +z
    surf = surface_of([[0, 0, 0]], [rot])
    for node in surf.nodes:
        m, body = surface.split_face_id(node)
        assert lattice.FACE_DIRECTION[rot, body] == surf.direction[node]


@pytest.mark.parametrize("seed", range(8))
def test_map_is_four_regular_symmetric_and_consistent_with_manhattan(seed):
    task = generate.random_goal_task(seed, 12)
    surf = surface.build_surface_map(task.positions, task.rotations)
    occupied = {tuple(p) for p in task.positions.tolist()}
    for node in surf.nodes:
        assert surf.cell[node] not in occupied
        assert len(surf.edges[node]) == 4
        for nb in surf.neighbours(node):
            assert node in surf.neighbours(nb)
            assert surface.manhattan(surf, node, nb) == 1.0


def test_removed_module_is_left_out():
    task = generate.random_goal_task(5, 8)
    surf = surface.build_surface_map(task.positions, task.rotations, removed=(3,))
    assert all(surface.split_face_id(n)[0] != 3 for n in surf.nodes)
    assert surf.faces_into(task.positions[3])  # its neighbours now look into its cell


@pytest.mark.parametrize("seed", range(10))
def test_astar_and_dijkstra_lengths_equal_networkx(seed):
    task = generate.random_goal_task(100 + seed, 4 + seed)
    surf = surface.build_surface_map(task.positions, task.rotations)
    graph = nx.Graph()
    graph.add_nodes_from(surf.nodes)
    graph.add_edges_from((a, b) for a, b, _ in surf.edge_list())
    rng = np.random.default_rng(seed)
    for _ in range(15):
        a, b = (int(x) for x in rng.choice(surf.nodes, 2))
        path = surface.shortest_path(surf, a, b)
        plain = surface.shortest_path(surf, a, b, heuristic=False)
        if not nx.has_path(graph, a, b):
            assert path is None and plain is None
            continue
        expected = nx.shortest_path_length(graph, a, b)
        assert len(path) - 1 == len(plain) - 1 == expected
        assert path[0] == a and path[-1] == b
        assert all(y in surf.neighbours(x) for x, y in zip(path, path[1:]))


def test_enclosed_cavity_is_not_reached():
    # a 3x3x3 block with its centre empty: the inner faces are cut off from the outside
    cells = [c for c in np.ndindex(3, 3, 3) if c != (1, 1, 1)]
    cells.sort(key=lambda c: c != (0, 0, 0))
    surf = surface_of(cells)
    inner = surf.faces_into((1, 1, 1))
    assert len(inner) == 6
    outside = next(n for n in surf.nodes if n not in inner)
    assert surface.shortest_path(surf, outside, inner[0]) is None


def test_path_cells_step_between_free_neighbouring_cells():
    task = generate.random_goal_task(7, 10)
    surf = surface.build_surface_map(task.positions, task.rotations)
    occupied = {tuple(p) for p in task.positions.tolist()}
    a, b = surf.nodes[0], surf.nodes[-1]
    path = surface.shortest_path(surf, a, b)
    cells = surface.path_cells(surf, path)
    assert cells[0] == surf.cell[a] and cells[-1] == surf.cell[b]
    for c, d in zip(cells, cells[1:]):
        assert c not in occupied
        assert np.abs(np.subtract(c, d)).sum() == 1


def test_unknown_face_is_an_error():
    surf = surface_of([[0, 0, 0], [1, 0, 0]])
    with pytest.raises(ValueError):
        surface.shortest_path(surf, 0, 1)  # face +x of module 0 is covered


def test_fig10_draws_the_map_and_path(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("fig10", Path(__file__).parents[2] / "experiments" / "fig10.py")
    fig10 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fig10)
    out = tmp_path / "fig10.png"
    assert fig10.main(["--modules", "6", "--seed", "2", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    astar, dijkstra = printed.split("edges (Dijkstra ")[0].split()[-1], printed.split("(Dijkstra ")[1].split(")")[0]
    assert astar == dijkstra
