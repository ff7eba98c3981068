"""The replan's A* over a graph inherited from a tabled roadmap: a fresh roadmap's optimum."""
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.search import all_pairs, astar, graph_search, inherit, inherited_graph, \
    roadmap, tangency
import numpy as np
from path_oracle import assert_path_free
import pytest
from search_helpers import assert_same_way, length, pairs_of, random_boxes, search, \
    search_roadmap
import shapely


def _fresh_length(scene, monkeypatch):
    """Return the length of the A*'s path on a roadmap of ``scene`` built from nothing."""
    with monkeypatch.context() as m:
        m.setattr(astar, 'roadmap_for', lambda sc, i, e: roadmap.Roadmap(sc, i, e))
        m.setattr(astar, 'table_for', lambda rm: None)
        found = search(scene)
    return None if found is None else length(found)


def _tabled_field(seed, radius):
    rng = np.random.default_rng(300 + seed)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5),
                  tuple(random_boxes(rng, 14, 18, 2.5)), radius)
    clear_caches()
    base = search_roadmap(scene)
    base.table = all_pairs.NodeTable(base)
    return scene, rng


@pytest.mark.parametrize('seed', range(8))
@pytest.mark.parametrize('radius', [0.0, 0.2])
def test_a_box_dropped_on_the_path_gets_the_fresh_roadmaps_length(seed, radius, monkeypatch):
    # A box of random size at a random point near the middle of the path (where the
    # benchmark drops it): the A* over the inherited graph finds the length of an A* on a
    # roadmap built from nothing, a free path between the same ends, or no path as it does.
    scene, rng = _tabled_field(seed, radius)
    runs = []
    real = graph_search.inherited_astar
    monkeypatch.setattr(graph_search, 'inherited_astar', lambda *a: runs.append(1) or real(*a))
    tried = 0
    for start, goal in pairs_of(scene, rng, 6):
        s = scene.replace(start=start, goal=goal)
        path = search(s)
        if path is None or len(path) < 3:
            continue
        at = float(rng.uniform(0.3, 0.7)) * length(path)
        seg = np.cumsum(np.hypot(*np.diff(path, axis=0).T))
        k = int(np.searchsorted(seg, at))
        c = path[k + 1] + rng.uniform(-0.3, 0.3, 2)
        side = float(rng.uniform(0.2, 0.8))
        box = make_obstacle(900, [(c[0], c[1]), (c[0] + side, c[1]),
                                  (c[0] + side, c[1] + side), (c[0], c[1] + side)])
        replan = s.replace(obstacles=s.obstacles + (box,))
        checker = CollisionChecker(replan)
        if not (checker.point_is_free(start) and checker.point_is_free(goal)):
            continue
        before = len(runs)
        found = search(replan)
        rm = search_roadmap(replan)
        assert rm.inherited is not None and rm.graph_search is not None
        fresh = _fresh_length(replan, monkeypatch)
        assert (found is None) == (fresh is None)
        if found is not None:
            assert len(runs) > before or len(found) == 2     # the A* ran (or a free line)
            assert length(found) == pytest.approx(fresh, rel=1e-9, abs=1e-9)
            assert_path_free(replan, found)
            np.testing.assert_allclose(found[0], start)
            np.testing.assert_allclose(found[-1], goal)
        tried += 1
    assert tried and runs


@pytest.mark.parametrize('seed', range(4))
def test_inherited_edges_the_roadmap_holds_no_answer_for_are_tested_when_walked(
        seed, monkeypatch):
    # The search reads each inherited edge's answer from the roadmap; one it finds unknown
    # is tested then (and stored as GEOS says), so forgetting them all changes no length.
    scene, rng = _tabled_field(seed, 0.2)
    box = make_obstacle(900, [(9.0, 4.5), (9.6, 4.5), (9.6, 5.1), (9.0, 5.1)])
    grown = scene.replace(obstacles=scene.obstacles + (box,))
    rm = search_roadmap(grown)
    assert rm.inherited is not None and rm.inherited.graph is not None
    rm.vis.dense[:] = 0                                   # every answer forgotten
    for start, goal in pairs_of(grown, rng, 4):
        s = grown.replace(start=start, goal=goal)
        assert_same_way(s, search(s), _fresh_length(s, monkeypatch))
    u, v = np.nonzero(rm.vis.dense)
    assert u.size
    np.testing.assert_array_equal(rm.vis.dense[u, v] == 1, rm.node_pairs_visible(u, v))


def test_the_table_graphs_rows_hold_each_edge_both_ways():
    rng = np.random.default_rng(5)
    n = 25
    key = np.unique([a * n + b for a, b in rng.integers(0, n, (80, 2)) if a < b])
    i, j = key // n, key % n
    w = rng.uniform(0.1, 2.0, key.size)
    rows = inherited_graph.TableGraph(n, i, j, w).rows
    assert len(rows) == n
    both = sorted((a, b, c) for a, row in enumerate(rows) for b, c in row)
    expected = sorted([(a, b, c) for a, b, c in zip(i.tolist(), j.tolist(), w.tolist())]
                      + [(b, a, c) for a, b, c in zip(i.tolist(), j.tolist(), w.tolist())])
    assert both == expected


def test_the_known_lines_are_the_known_edges_segments_as_the_list_grows():
    # Kept between replans (made once each): after more edges are stored the earlier lines
    # keep their places, and every line asked for is its edge's segment.
    scene, rng = _tabled_field(1, 0.2)
    base = search_roadmap(scene)
    u, v, _ = base.known_edges()
    first = base.known_lines(u, v, np.arange(0, len(u), 3))
    more = np.arange(min(len(base.nodes), 20))
    base.record_edges(np.zeros(len(more) - 1, dtype=np.int64), more[1:],
                      np.ones(len(more) - 1, dtype=np.int8))
    u, v, _ = base.known_edges()
    at = np.arange(len(u))
    lines = base.known_lines(u, v, at)
    assert lines[::3][:len(first)].tolist() == first.tolist()   # the same objects
    for k in at:
        np.testing.assert_array_equal(shapely.get_coordinates(lines[k]),
                                      base.nodes[[u[k], v[k]]])


@pytest.mark.parametrize('k', [30, 200])
def test_the_fresh_nodes_rows_are_those_of_the_table_of_all_pairs(k):
    # On a grid (many collinear nodes and neighbours: the float-noise cases), at random, and
    # nodes on a line whose neighbours lie a hair to either side of it (lines along it pass
    # the cheap test at the node, and fail the full one there).
    rng = np.random.default_rng(k)
    grid = np.stack(np.meshgrid(np.arange(10.0), np.arange(k // 10)), -1).reshape(-1, 2)
    line = np.stack([np.arange(k, dtype=float), np.zeros(k)], -1)
    hair = np.tile([1.0, 1e-5], (k, 1))         # the even nodes'; the odd ones are corners
    corner_a, corner_b = hair.copy(), -hair
    corner_a[1::2], corner_b[1::2] = (0.0, 1.0), (1.0, 0.0)
    for nodes, steps in ((grid, None), (rng.uniform(0, 10, (k, 2)), None),
                         (line, (corner_a, corner_b))):
        if steps is None:
            steps = rng.integers(-1, 2, (2, len(nodes), 2)).astype(float)
            steps[(steps == 0).all(axis=2)] = (1.0, 0.0)
        dirs = tangency.NodeDirections.of_nodes(nodes, steps[0], steps[1])
        rows = np.sort(rng.choice(len(nodes), 12, replace=False))
        table = dirs.matrix()
        np.testing.assert_array_equal(inherit.compatible_rows(dirs, rows), table[rows])
    rows = np.arange(0, k, 2)
    np.testing.assert_array_equal(inherit.compatible_rows(dirs, rows), table[rows])
    assert table[1::2, 1::2].any() and not table[::2].any()   # corner pairs only


def test_index_of_finds_each_node_at_the_same_place_among_the_new_ones():
    # Points on a coarse grid (repeated places among the new ones) and some gone: a node
    # maps to a row at its own place, and a node whose place is in the new rows maps.
    rng = np.random.default_rng(8)
    scene, _ = _tabled_field(2, 0.2)
    base = search_roadmap(scene)
    for _ in range(3):
        keep = rng.random(len(base.nodes)) < 0.7
        among = np.concatenate([base.nodes[keep], base.nodes[keep][:5],
                                rng.uniform(0, 20, (7, 2))])
        among = among[rng.permutation(len(among))]
        new_of = base.index_of(among)
        hit = new_of >= 0
        np.testing.assert_array_equal(among[new_of[hit]], base.nodes[hit])
        places = {tuple(p) for p in among.tolist()}
        assert [tuple(p) in places for p in base.nodes.tolist()] == hit.tolist()
