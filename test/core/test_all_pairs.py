"""The all-pairs table of a small roadmap, and its whole-graph search: the A*'s optimum."""
import os

from cfs_planner.core.cache import clear_caches
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.scene_file import load_scene
from cfs_planner.core.search import all_pairs, astar, graph_search, roadmap
from cfs_planner.core.search.endpoints import batch_legs
from cfs_planner.core.search.margins import search_margin
from cfs_planner.core.search.table_legs import tangents
import numpy as np
from path_oracle import assert_path_free
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from search_helpers import assert_same_way, free_points, length, pairs_of, random_boxes, \
    search, search_roadmap
SCENES = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'scenes')


def a_star_only(scene, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(astar, 'table_for', lambda rm: None)
        return search(scene)


@pytest.mark.parametrize('name', ['seed', 'dense_field', 'maze', 'u_trap', 'thin_walls'])
def test_the_table_finds_the_lengths_the_a_star_finds(name, monkeypatch):
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    rng = np.random.default_rng(7)
    clear_caches()
    search(scene)                                  # the roadmap's first search: A*
    assert search_roadmap(scene).table is None
    used = 0
    nodes = len(search_roadmap(scene).nodes)
    due = max(all_pairs.MIN_SEARCHES, nodes // all_pairs.NODES_PER_SEARCH)
    for start, goal in [(scene.start, scene.goal)] + pairs_of(scene, rng, 12):
        s = scene.replace(start=start, goal=goal)
        by_table = search(s)
        used += search_roadmap(s).table is not None
        by_a_star = a_star_only(s, monkeypatch)
        assert (by_table is None) == (by_a_star is None)
        if by_table is None:
            continue
        assert length(by_table) == pytest.approx(length(by_a_star), rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(by_table[0], start)
        np.testing.assert_allclose(by_table[-1], goal)
        assert_path_free(s, by_table)
    assert used == 13 - (due - 1)             # from the search after the due count on


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.3])
def test_the_table_agrees_on_random_boxes_and_ends_near_obstacles(seed, radius, monkeypatch):
    # Ends drawn anywhere free: many lie within the search margin of an obstacle (legs
    # checked exactly, exit points), and some pairs have no path.
    rng = np.random.default_rng(seed)
    boxes = random_boxes(rng, 10, 16, 3)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), tuple(boxes), radius)
    clear_caches()
    for start, goal in pairs_of(scene, rng, 10):
        s = scene.replace(start=start, goal=goal)
        by_table = search(s)
        assert_same_way(s, by_table, a_star_only(s, monkeypatch))
    assert search_roadmap(scene).table is not None


def test_large_roadmaps_keep_the_a_star(monkeypatch):
    scene = load_scene(os.path.join(SCENES, 'dense_field.yaml'))
    monkeypatch.setattr(all_pairs, 'MAX_NODES', 3)
    clear_caches()
    calls = []
    real = astar._search
    monkeypatch.setattr(astar, '_search', lambda *a: calls.append(1) or real(*a))
    for _ in range(3):
        search(scene)
    assert search_roadmap(scene).table is None and len(calls) >= 3


@pytest.mark.parametrize('name', ['seed', 'dense_field', 'maze', 'thin_walls'])
@pytest.mark.parametrize('seed', range(3))
def test_a_replan_on_a_tabled_roadmap_finds_the_fresh_searchs_length(
        name, seed, monkeypatch):
    # A box dropped on the path of a roadmap with its table: the new roadmap's first
    # searches are one Dijkstra over its whole graph (GraphSearch). The same length as the
    # A* on a roadmap of the new obstacles built from nothing, and a free path.
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    rng = np.random.default_rng(seed)
    monkeypatch.setattr(all_pairs, 'NODES_PER_SEARCH', 10 ** 6)    # the table from search 2
    clear_caches()
    ends = pairs_of(scene, rng, 8)
    for start, goal in ends:
        search(scene.replace(start=start, goal=goal))
    assert search_roadmap(scene).table is not None
    tried = 0
    for start, goal in ends:
        s = scene.replace(start=start, goal=goal)
        path = search(s)
        if path is None or len(path) < 3:
            continue
        c = path[len(path) // 2] + 0.05                # a box beside a corner of the path
        box = make_obstacle(900, [(c[0], c[1]), (c[0] + 0.4, c[1]), (c[0] + 0.4, c[1] + 0.4),
                                  (c[0], c[1] + 0.4)])
        replan = s.replace(obstacles=s.obstacles + (box,))
        checker = CollisionChecker(replan)
        if not (checker.point_is_free(start) and checker.point_is_free(goal)):
            continue
        found = search(replan)
        assert search_roadmap(replan).graph_search is not None     # GraphSearch was used
        _assert_as_a_fresh_search(replan, found, monkeypatch)
        if found is not None:
            np.testing.assert_allclose(found[0], start)
            np.testing.assert_allclose(found[-1], goal)
        tried += 1
    assert tried


def _assert_as_a_fresh_search(scene, found, monkeypatch):
    """Check that ``found`` is as long as the path of an A* on a fresh roadmap, and free."""
    with monkeypatch.context() as m:
        m.setattr(astar, 'roadmap_for', lambda sc, i, e: roadmap.Roadmap(sc, i, e))
        fresh = a_star_only(scene, monkeypatch)
    assert_same_way(scene, found, fresh)


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.3])
def test_replans_agree_with_a_fresh_search_for_ends_near_obstacles(seed, radius, monkeypatch):
    # As above, after two boxes are added to a roadmap with its table: ends within the
    # search margin (exact legs, exit points with their cost) and pairs with no path.
    rng = np.random.default_rng(50 + seed)
    boxes = random_boxes(rng, 12, 16, 3)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), tuple(boxes[:10]), radius)
    monkeypatch.setattr(all_pairs, 'NODES_PER_SEARCH', 10 ** 6)
    clear_caches()
    for start, goal in [(scene.start, scene.goal)] * 3:
        search(scene.replace(start=start, goal=goal))
    assert search_roadmap(scene).table is not None
    monkeypatch.setattr(all_pairs, 'NODES_PER_SEARCH', 1)   # no table for the new roadmap
    grown = scene.replace(obstacles=tuple(boxes))
    # Half the starts beside a box, closer than the search margin (legs checked exactly,
    # an exit point whose leg counts in the cost).
    gap = radius + search_margin(PlannerConfig()) / 2
    beside = [(float(np.min(b.polygon.exterior.xy[0])) - gap,
               float(np.mean(b.polygon.exterior.xy[1][:4]))) for b in boxes]
    checker = CollisionChecker(grown)
    beside = [p for p in beside if checker.point_is_free(p)]
    assert beside
    ends = pairs_of(grown, rng, 10)
    ends = [((p if k % 2 else a), b) for k, ((a, b), p) in enumerate(
        zip(ends, beside * len(ends)))]
    used = 0
    for start, goal in ends:
        s = grown.replace(start=start, goal=goal)
        found = search(s)
        used += search_roadmap(s).graph_search is not None
        assert search_roadmap(s).table is None
        _assert_as_a_fresh_search(s, found, monkeypatch)
    assert used


@pytest.mark.parametrize('seed', range(4))
def test_the_inherited_graph_equals_the_graph_tested_anew(seed):
    # GraphSearch takes the base's edges between unchanged nodes (tested again near the new
    # obstacle) and tests the fresh nodes' pairs: every edge of the new roadmap's graph.
    rng = np.random.default_rng(70 + seed)
    boxes = random_boxes(rng, 14, 18, 2)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), tuple(boxes[:11]), 0.2)
    clear_caches()
    base = search_roadmap(scene)
    base.table = all_pairs.NodeTable(base)
    rm = search_roadmap(scene.replace(obstacles=tuple(boxes)))
    assert rm.inherited is not None and rm.inherited.fresh.size
    i, j, length = all_pairs.inherited_edges(rm)
    fi, fj, flength = all_pairs.visible_edges(rm)
    mine = sorted(zip(i.tolist(), j.tolist()))
    anew = sorted(zip(fi.tolist(), fj.tolist()))
    assert mine == anew and len(mine) > len(rm.nodes)
    # And the roadmap's visibility of each edge agrees with a roadmap built from nothing.
    scratch = roadmap.Roadmap(scene.replace(obstacles=tuple(boxes)), rm.inflation,
                              rm.max_excess)
    at = {tuple(p): k for k, p in enumerate(scratch.nodes.tolist())}
    a = np.array([at[tuple(rm.nodes[u].tolist())] for u in i])
    b = np.array([at[tuple(rm.nodes[v].tolist())] for v in j])
    assert scratch.node_pairs_visible(a, b).all()


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.3])
def test_a_small_roadmaps_first_search_over_its_whole_graph_finds_the_a_stars_length(
        seed, radius, monkeypatch):
    # A roadmap of a few boxes is searched over its whole graph from its first search on
    # (GraphSearch over every tangent pair): as long as the A*'s path, and free. Ends drawn
    # anywhere free, many within the search margin of a box (exact legs, exit points).
    rng = np.random.default_rng(90 + seed)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5),
                  tuple(random_boxes(rng, 5, 16, 3)), radius)
    monkeypatch.setattr(all_pairs, 'WHOLE_GRAPH_NODES', 10 ** 6)   # the rounded corners too
    used = []
    real = graph_search.GraphSearch.search
    monkeypatch.setattr(graph_search.GraphSearch, 'search',
                        lambda *a: used.append(1) or real(*a))
    for start, goal in pairs_of(scene, rng, 8):
        s = scene.replace(start=start, goal=goal)
        clear_caches()
        found = search(s)
        rm = search_roadmap(s)
        assert rm.table is None
        if rm.graph_search is not None:
            # Its pairs were tested with the legs: the roadmap holds what GEOS says of each.
            i, j = all_pairs.tangent_pairs(rm)
            np.testing.assert_array_equal(rm.vis[i, j] == 1, rm.node_pairs_visible(i, j))
            assert (rm.vis[i, j] != 0).all()
        clear_caches()
        by_a_star = a_star_only(s, monkeypatch)
        assert (found is None) == (by_a_star is None)
        if found is not None:
            assert length(found) == pytest.approx(length(by_a_star), rel=1e-9, abs=1e-9)
            np.testing.assert_allclose(found[0], start)
            np.testing.assert_allclose(found[-1], goal)
            assert_path_free(s, found)
    assert used


def test_replans_to_one_goal_reuse_its_legs_and_find_the_a_stars_length(monkeypatch):
    # A robot's replans keep the goal: its clear legs are remembered in the roadmap (for
    # the goal and its exit point), and each new start still gets the A*'s length.
    scene = load_scene(os.path.join(SCENES, 'seed.yaml'))
    rng = np.random.default_rng(11)
    clear_caches()
    starts = free_points(scene, rng, 8)
    for k, start in enumerate(starts):
        s = scene.replace(start=start)
        found = search(s)
        if k >= 2:
            assert len(search_roadmap(s).reach_memo) == 2     # the goal and its exit point
        by_a_star = a_star_only(s, monkeypatch)
        assert length(found) == pytest.approx(length(by_a_star), rel=1e-9, abs=1e-9)
        assert_path_free(s, found)


@pytest.mark.parametrize('seed', range(5))
def test_the_small_graphs_dijkstra_gives_scipys_distances(seed):
    # Random graphs of random weights (no ties): the same distances, bit for bit, as
    # scipy's Dijkstra from a start joined to some nodes, and ways of those lengths.
    rng = np.random.default_rng(seed)
    n = 40
    key = np.unique([a * n + b for a, b in rng.integers(0, n, (150, 2)) if a < b])
    i, j = key // n, key % n                       # one edge per pair, as the roadmap's
    w = rng.uniform(0.1, 3.0, key.size)
    first = np.unique(rng.integers(0, n, 5))
    first_length = rng.uniform(0.1, 2.0, first.size)
    rows = [[] for _ in range(n)]
    for a, b, c in zip(i.tolist(), j.tolist(), w.tolist()):
        rows[a].append((b, c))
        rows[b].append((a, c))
    distance, previous = graph_search._dijkstra(rows, first.tolist(), first_length.tolist(), n)
    graph = csr_matrix((np.r_[w, w, first_length], (np.r_[i, j, np.full(first.size, n)],
                                                    np.r_[j, i, first])), shape=(n + 1, n + 1))
    expected = dijkstra(graph, directed=True, indices=n)[:n]
    assert np.array_equal(distance, expected)
    weight = {(a, b): c for a, b, c in zip(np.r_[i, j], np.r_[j, i], np.r_[w, w])}
    for v in np.flatnonzero(np.isfinite(distance)).tolist():
        total, u = 0.0, v
        while previous[u] != n:
            total += weight[(previous[u], u)]
            u = previous[u]
        total += first_length[first.tolist().index(u)]
        assert total == pytest.approx(distance[v], rel=1e-12)


@pytest.mark.parametrize('seed', range(3))
def test_the_small_graphs_rows_are_the_compressed_rows_in_their_order(seed, monkeypatch):
    # The Python search's (neighbour, length) lists hold each node's edges in the order of
    # the compressed rows scipy's search reads (ties between equal ways break alike).
    rng = np.random.default_rng(seed)
    n = 30
    key = np.unique([a * n + b for a, b in rng.integers(0, n, (120, 2)) if a != b])
    i, j = key // n, key % n
    w = rng.choice([0.5, 1.0, 1.5], key.size)        # ties on purpose
    small = graph_search.GraphSearch(type('Rm', (), {'nodes': np.zeros((n, 2))})(), (i, j))
    small._graph(i, j, w)
    monkeypatch.setattr(graph_search, 'SMALL_GRAPH_NODES', 0)
    large = graph_search.GraphSearch(small.rm, (i, j))
    large._graph(i, j, w)
    assert small.rows is not None and large.rows is None
    for u in range(n):
        at = slice(large.indptr[u], large.indptr[u + 1])
        assert small.rows[u] == list(zip(large.indices[at].tolist(), large.data[at].tolist()))


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('ellipse', ['rounds', 'narrow'])
def test_the_ellipse_rounds_join_ends_within_the_margin_as_the_whole_search(
        seed, ellipse, monkeypatch):
    # Ends within the search margin of a box (exact legs, exit points, the straight lines
    # between them waiting in the heap): the A* over growing ellipses (or, narrowed, over
    # every node in the order of reach) finds the length of the search over every node.
    rng = np.random.default_rng(40 + seed)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5),
                  tuple(random_boxes(rng, 10, 16, 3)), 0.0)
    gap = search_margin(PlannerConfig()) / 2
    checker = CollisionChecker(scene)
    beside = [(float(np.min(b.polygon.exterior.xy[0])) - gap,
               float(np.mean(b.polygon.exterior.xy[1][:4]))) for b in scene.obstacles]
    beside = [p for p in beside if checker.point_is_free(p)]
    monkeypatch.setattr(astar, 'table_for', lambda rm: None)
    tried = 0
    for start, goal in zip(beside, beside[::-1]):
        s = scene.replace(start=start, goal=goal)
        clear_caches()
        whole = search(s)
        monkeypatch.setattr(astar, 'ELLIPSE_MIN_NODES', 0)
        monkeypatch.setattr(astar, 'ELLIPSE_FULL', 2.0)
        if ellipse == 'narrow':
            monkeypatch.setattr(astar, 'NARROW_NODES', 1)
        clear_caches()
        rounds = search(s)
        monkeypatch.setattr(astar, 'ELLIPSE_MIN_NODES', 10 ** 6)
        assert_same_way(s, rounds, whole)
        tried += whole is not None
    assert tried


@pytest.mark.parametrize('name', ['seed', 'dense_field', 'maze', 'u_trap'])
def test_the_table_tests_legs_as_needed_and_finds_the_way_all_legs_give(name, monkeypatch):
    # A table search tests the legs of the cheapest ways first. With every tangent leg
    # tested beforehand (the table's argmin over all clear legs) it must find the same
    # path, bit for bit; left to itself it leaves some legs untested. Starts and goals
    # anywhere free (some within the margin: exact legs, exit points), and some at a node
    # (a leg of zero length).
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    rng = np.random.default_rng(3)
    monkeypatch.setattr(all_pairs, 'NODES_PER_SEARCH', 10 ** 6)    # the table from search 2
    clear_caches()
    search(scene)
    search(scene)
    rm = search_roadmap(scene)
    assert rm.table is not None
    checker = CollisionChecker(scene)
    nodes = [tuple(p) for p in rm.nodes[rng.choice(len(rm.nodes), 4, replace=False)]]
    ends = pairs_of(scene, rng, 12) + [(nodes[0], nodes[1]), (nodes[2], scene.goal),
                                       (scene.start, nodes[3])]
    untested = tested = 0
    real = rm.table.search
    for start, goal in ends:
        s = scene.replace(start=start, goal=goal)
        if not (checker.point_is_free(start) and checker.point_is_free(goal)):
            continue
        seen = []

        def everything_first(sources, targets, direct):
            every = list(sources) + list(targets)
            batch_legs(rm, every, tangents(rm, every), direct)
            for end in every:
                end.legs.free_among(end.tangent)
            return real(sources, targets, direct)

        def watched(sources, targets, direct):
            found = real(sources, targets, direct)
            seen.extend((e.legs.status[e.tangent] == 0).sum() for e in sources + targets)
            seen.extend(e.tangent.size for e in sources + targets)
            return found

        monkeypatch.setattr(rm.table, 'search', everything_first)
        eager = search(s)
        monkeypatch.setattr(rm.table, 'search', watched)
        for key in list(rm.leg_memo):      # the goal's legs as a new goal's (none known)
            del rm.leg_memo[key]
        lazy = search(s)
        assert (eager is None) == (lazy is None)
        if eager is not None:
            np.testing.assert_array_equal(lazy, eager)
            assert_path_free(s, lazy)
        half = len(seen) // 2
        untested += sum(seen[:half])
        tested += sum(seen[half:]) - sum(seen[:half])
    assert 0 < untested < untested + tested
