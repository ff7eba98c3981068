"""The search's roadmap: one built by adding obstacles to a cached one answers like a new one."""
import math

from cfs_planner.core.cache import clear_caches
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry import region
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.search import all_pairs, roadmap
from cfs_planner.core.search.endpoints import batch_legs, direct_clear, DirectLines, ends
from cfs_planner.core.search.margins import search_margin
import numpy as np
import pytest
from search_helpers import length, search, search_roadmap
import shapely

CFG = PlannerConfig()


def boxes(rng, count, first_id=1):
    out = []
    for k in range(count):
        x, y = rng.uniform(1, 18), rng.uniform(1, 8)
        w, h = rng.uniform(0.2, 2.0), rng.uniform(0.2, 2.0)
        out.append(make_obstacle(first_id + k, [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]))
    return tuple(out)


def clears(scene, path, margin):
    """Tell, with shapely alone, whether every segment keeps radius + margin from every box."""
    line = shapely.LineString(path)
    return all(line.distance(ob.polygon) >= scene.robot_radius + margin - 1e-9
               for ob in scene.obstacles)


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.25])
def test_a_roadmap_with_added_obstacles_finds_the_paths_a_new_one_finds(seed, radius):
    rng = np.random.default_rng(seed)
    base = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), boxes(rng, 12),
                 robot_radius=radius)
    ends = [((0.5, 0.5), (19.5, 9.5)), ((0.5, 9.5), (19.5, 0.5)), ((0.5, 5.0), (19.5, 5.0))]
    clear_caches()
    for start, goal in ends:           # fill the base roadmap's known edges
        search(base.replace(start=start, goal=goal))
    old = search_roadmap(base)
    assert old.known_edges()[0].size
    grown = base.replace(obstacles=base.obstacles + boxes(rng, 3, first_id=100))
    added = search_roadmap(grown)
    # Built from the old one: its edges inherited.
    assert added is not old and added.known_edges()[0].size
    for start, goal in ends:
        scene = grown.replace(start=start, goal=goal)
        checker = CollisionChecker(scene)
        if not (checker.point_is_free(start) and checker.point_is_free(goal)):
            continue
        incremental = search(scene)
        clear_caches()
        fresh = search(scene)
        assert (incremental is None) == (fresh is None)
        if fresh is not None:
            assert length(incremental) == pytest.approx(length(fresh), rel=1e-9)
            assert clears(scene, incremental, search_margin(CFG) / 2)
        # Back to the incremental roadmap for the next pair.
        clear_caches()
        for s, g in ends:
            search(base.replace(start=s, goal=g))
        assert search_roadmap(grown).known_edges()[0].size


def test_an_added_obstacle_blocks_an_edge_known_to_be_visible():
    wall = make_obstacle(1, [(9, 0), (11, 0), (11, 6), (9, 6)])
    base = Scene(Bounds(0, 0, 20, 10), (5, 5), (15, 5), (wall,))
    clear_caches()
    before = search(base)
    assert before is not None and np.max(before[:, 1]) > 6       # over the wall's top
    # A box right above the wall closes the way over it: the old edges must not be reused.
    lid = make_obstacle(2, [(9, 6), (11, 6), (11, 10), (9, 10)])
    closed = base.replace(obstacles=(wall, lid))
    assert search(closed) is None
    gap = make_obstacle(3, [(9, 6.5), (11, 6.5), (11, 10), (9, 10)])
    narrow = base.replace(obstacles=(wall, gap))
    clear_caches()
    search(base)
    # The edge over the wall was known: tested again.
    assert search_roadmap(narrow).known_edges()[0].size
    path = search(narrow)
    assert path is not None and clears(narrow, path, search_margin(CFG) / 2)


def test_an_obstacle_on_a_known_edge_between_surviving_nodes_blocks_it():
    a = make_obstacle(1, [(4, 0), (5, 0), (5, 4), (4, 4)])
    b = make_obstacle(2, [(10, 0), (11, 0), (11, 4), (10, 4)])
    base = Scene(Bounds(0, 0, 15, 10), (2, 2), (13, 2), (a, b))
    clear_caches()
    before = search(base)
    assert before is not None
    assert any(np.allclose(p, (4, 4), atol=0.01) for p in before)    # one edge over both
    # A small box across the edge from (4, 4) to (11, 4); both its ends stay graph nodes.
    c = make_obstacle(3, [(7, 3.5), (8, 3.5), (8, 4.5), (7, 4.5)])
    blocked = base.replace(obstacles=(a, b, c))
    assert search_roadmap(blocked).known_edges()[0].size
    path = search(blocked)
    assert path is not None and clears(blocked, path, search_margin(CFG) / 2)
    clear_caches()
    assert length(path) == pytest.approx(length(search(blocked)), rel=1e-9)


@pytest.mark.parametrize('seed', range(4))
def test_inherited_tangent_candidates_equal_the_ones_tested_anew(seed):
    # A node kept by an added obstacle takes the base's candidates (mapped) plus the new
    # obstacle's compatible nodes; a node the obstacle changed is tested anew. Both must
    # give what testing every node of the new roadmap from scratch gives.
    rng = np.random.default_rng(seed)
    base = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), boxes(rng, 14),
                 robot_radius=0.2)
    clear_caches()
    old = search_roadmap(base)
    for u in range(len(old.nodes)):          # every base node's candidates known
        old.tangent_candidates(u)
    # Without its table of all pairs (a roadmap of more than PairTest.MAX_NODES nodes):
    # the candidates are inherited node by node.
    old.pairs.table = None
    # Two free boxes, and one over a base node: its ring changes, so do its neighbours'.
    x, y = old.nodes[len(old.nodes) // 2] + 0.1
    extra = boxes(rng, 2, first_id=100) + (
        make_obstacle(200, [(x, y), (x + 0.6, y), (x + 0.6, y + 0.5), (x, y + 0.5)]),)
    added = roadmap.Roadmap.with_added(old, [ob.polygon for ob in extra])
    scratch = roadmap.Roadmap.with_added(old, [ob.polygon for ob in extra])
    scratch.inherited = None
    assert np.array_equal(added.nodes, scratch.nodes)
    inherited = 0
    for u in range(len(added.nodes)):
        inherited += added.inherited.candidates(u) is not None
        assert np.array_equal(np.sort(added.tangent_candidates(u)),
                              np.sort(scratch.tangent_candidates(u)))
    assert inherited >= len(added.nodes) // 2     # the test exercised the inheritance


def map_like_base(rng):
    """Return a field of boxes with walls along two sides."""
    walls = (make_obstacle(500, [(0, 0), (20, 0), (20, 0.3), (0, 0.3)]),
             make_obstacle(501, [(0, 0), (0.3, 0), (0.3, 10), (0, 10)]))
    return Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), boxes(rng, 14) + walls,
                 robot_radius=0.2)


@pytest.mark.parametrize('seed', range(4))
def test_an_inherited_table_of_all_pairs_equals_the_table_made_anew(seed):
    # A base with its table passes it on: kept pairs read from it, the fresh nodes' rows and
    # columns computed. It must equal the table of the new roadmap's own nodes, bit for bit.
    rng = np.random.default_rng(seed)
    clear_caches()
    old = search_roadmap(map_like_base(rng))
    old.pairs.table = old.directions.matrix()
    x, y = old.nodes[len(old.nodes) // 3] + 0.1          # one box over a base node
    extra = boxes(rng, 2, first_id=100) + (
        make_obstacle(200, [(x, y), (x + 0.6, y), (x + 0.6, y + 0.5), (x, y + 0.5)]),)
    added = roadmap.Roadmap.with_added(old, [ob.polygon for ob in extra])
    assert added.pair_table() is not None
    fresh = added.directions.matrix()
    assert added.pair_table().shape == fresh.shape
    assert np.array_equal(added.pair_table(), fresh)
    for u in range(len(added.nodes)):
        assert np.array_equal(added.tangent_candidates(u), np.flatnonzero(fresh[u]))


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('local', [False, True])
def test_a_replans_roadmap_equals_one_built_from_scratch(seed, local, monkeypatch):
    # The free space cut locally (region.minus_local, forced on this small scene) or by one
    # difference: the same nodes and the same region as a roadmap of the whole new set.
    if local:
        monkeypatch.setattr(region, 'LOCAL_MIN_VERTICES', 0)
    rng = np.random.default_rng(100 + seed)
    base = map_like_base(rng)
    clear_caches()
    search(base)
    old = search_roadmap(base)
    grown = base.replace(obstacles=base.obstacles + boxes(rng, 3, first_id=100))
    added = search_roadmap(grown)
    assert added is not old and added.known_edges()[0].size     # built from the base
    clear_caches()
    scratch = search_roadmap(grown)
    assert scratch is not added
    order = np.lexsort(added.nodes.T)
    fresh_order = np.lexsort(scratch.nodes.T)
    assert np.array_equal(added.nodes[order], scratch.nodes[fresh_order])
    assert np.allclose(added.prev[order], scratch.prev[fresh_order], atol=1e-9)
    assert shapely.symmetric_difference(added.free, scratch.free).area <= 1e-9
    assert len(added.parts) == len(scratch.parts)
    for k in range(0, len(added.nodes), 7):
        p = added.nodes[k]
        assert added.covers_point(p) and scratch.covers_point(p)


@pytest.mark.parametrize('seed', range(4))
def test_a_replans_lines_meet_the_boundary_of_its_grown_free_space_made_whole(seed):
    # A roadmap built by adding obstacles tests lines against the base's boundary and the
    # cut (the grown free space is not made): the answers of the region itself, made.
    rng = np.random.default_rng(300 + seed)
    base = map_like_base(rng)
    clear_caches()
    search(base)
    old = search_roadmap(base)
    added = search_roadmap(base.replace(obstacles=base.obstacles + boxes(rng, 3, first_id=100)))
    assert added.grown.cut is not None and added.grown._region is None   # not made yet
    k = len(added.nodes)
    u, v = np.triu_indices(k, 1)
    lines = shapely.linestrings(np.stack([added.nodes[u], added.nodes[v]], axis=1))
    composite = added.meets_boundary(lines)
    whole = shapely.intersects(shapely.boundary(added.free_tol), lines)
    assert composite.any() and not composite.all()
    assert np.array_equal(composite, whole)
    # Points: the nodes, and points on a grid, covered alike.
    xs, ys = np.meshgrid(np.linspace(0.05, 19.95, 40), np.linspace(0.05, 9.95, 20))
    pts = np.r_[added.nodes, np.c_[xs.ravel(), ys.ravel()]]
    assert np.array_equal(added.grown.covers(shapely.points(pts)),
                          shapely.covers(added.free_tol, shapely.points(pts)))
    assert old.grown.cut is None


def test_node_directions_from_known_lengths_are_the_unit_vectors():
    # The roadmap passes the neighbours' lengths it computed: the same directions, bit for
    # bit, as unit() makes (zero vectors stay zero), contiguous for the fused test.
    from cfs_planner.core.search.tangency import NodeDirections, unit
    rng = np.random.default_rng(7)
    nodes = rng.random((40, 2)) * 10
    a = rng.normal(size=(40, 2)) * 10.0 ** rng.integers(-9, 3, size=(40, 1))
    b = rng.normal(size=(40, 2))
    a[3] = 0.0
    made = NodeDirections.of_nodes(nodes, a, b, np.hypot(a[:, 0], a[:, 1]),
                                   np.hypot(b[:, 0], b[:, 1]))
    ua, ub = unit(a), unit(b)
    for got, want in ((made.ax, ua[:, 0]), (made.ay, ua[:, 1]), (made.bx, ub[:, 0]),
                      (made.by, ub[:, 1]), (made.x, nodes[:, 0]), (made.y, nodes[:, 1])):
        assert np.array_equal(got, want) and got.flags.c_contiguous
    assert made.ax[3] == 0.0 and made.ay[3] == 0.0


def test_a_roadmap_built_from_another_does_not_keep_it_alive():
    # Obstacle messages on a map build each roadmap from the one before: holding the base
    # would keep the whole chain (each with its k x k visibility table) past the cache.
    import gc
    import weakref
    rng = np.random.default_rng(5)
    base = map_like_base(rng)
    clear_caches()
    search(base)
    old = search_roadmap(base)
    gone = weakref.ref(old)
    grown = base.replace(obstacles=base.obstacles + boxes(rng, 2, first_id=100))
    added = search_roadmap(grown)
    assert added.inherited is not None
    del old
    clear_caches()
    gc.collect()
    assert gone() is None
    assert np.array_equal(added.tangent_candidates(0),             # still usable alone
                          np.flatnonzero(added.directions.matrix()[0]))


@pytest.mark.parametrize('seed', range(8))
@pytest.mark.parametrize('radius', [0.0, 0.25])
def test_a_few_obstacles_free_space_by_one_overlay_is_the_one_made_hole_by_hole(
        seed, radius, monkeypatch):
    # Up to DIRECT_OBSTACLES obstacles (some overlapping, some across the bounds): the free
    # space cut by one overlay and grown by one buffer is the region box_minus_union_tol
    # makes, with the same graph nodes.
    rng = np.random.default_rng(30 + seed)
    obstacles = boxes(rng, roadmap.DIRECT_OBSTACLES - 1 - seed % 3) + (
        make_obstacle(99, [(-1, 4), (3, 4), (3, 5), (-1, 5)]),)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), obstacles,
                  robot_radius=radius)
    inflation = radius + search_margin(CFG)
    direct = roadmap.Roadmap(scene, inflation, search_margin(CFG))
    monkeypatch.setattr(roadmap, 'DIRECT_OBSTACLES', 0)
    by_holes = roadmap.Roadmap(scene, inflation, search_margin(CFG))
    assert direct.free.equals(by_holes.free) and direct.free_tol.equals(by_holes.free_tol)
    assert shapely.normalize(direct.free).wkb == shapely.normalize(by_holes.free).wkb
    assert sorted(map(tuple, direct.nodes.tolist())) == sorted(map(tuple, by_holes.nodes.tolist()))
    assert len(direct.nodes) > 8


def _free_points_by_boxes(seed, radius, side, randoms):
    """
    Return the checker, search roadmap, search margin and free points of a field of boxes.

    The points: the corners of the bounds, one within the search margin of the ``side``
    ('left' or 'right') of each of six boxes, and ``randoms`` uniform ones; those not free
    are left out.
    """
    rng = np.random.default_rng(seed)
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), boxes(rng, 10),
                  robot_radius=radius)
    checker = CollisionChecker(scene)
    margin = search_margin(CFG)
    points = [(0.0, 0.0), (20.0, 10.0)]
    for ob in scene.obstacles[:6]:
        x0, y0, x1, y1 = ob.polygon.bounds
        x = x0 - radius - margin / 3 if side == 'left' else x1 + radius + margin / 3
        points.append((x, 0.5 * (y0 + y1)))
    points += [tuple(rng.uniform((0, 0), (20, 10))) for _ in range(randoms)]
    free = [np.array(p) for p in points if checker.point_is_free(p)]
    return checker, search_roadmap(scene), margin, free


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.25])
def test_direct_lines_answer_as_each_line_tested_alone(seed, radius):
    # Starts and goals anywhere free, many within the search margin of a box (exact lines,
    # exit points): DirectLines tests them in batches, with the answers of direct_clear.
    checker, rm, margin, points = _free_points_by_boxes(60 + seed, radius, 'left', 12)
    kinds, clear = set(), 0
    for a, b in zip(points[::2], points[1::2]):
        sources = ends(rm, np.array(a), checker, margin, memo=False)
        targets = ends(rm, np.array(b), checker, margin, memo=True)
        lines = DirectLines(sources, targets, checker)
        for s in range(len(sources)):
            for t in range(len(targets)):
                expected = direct_clear(sources[s], targets[t], checker)
                assert lines.clear(s, t) == expected
                clear += expected
                kinds.add((len(sources), len(targets)))
    assert clear and (2, 2) in kinds


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.25])
def test_legs_tested_together_answer_as_each_ends_own(seed, radius):
    # The legs of a start and a goal and of their exit points (some within the search
    # margin: exact legs), tested in one call per kind: each status as the end's own
    # free_among finds it, each straight line as direct_clear.
    checker, rm, margin, points = _free_points_by_boxes(80 + seed, radius, 'right', 8)
    every = np.arange(len(rm.nodes))
    tested = 0
    for a, b in zip(points[::2], points[1::2]):
        together = ends(rm, a, checker, margin, memo=False), ends(rm, b, checker, margin,
                                                                  memo=False)
        alone = ends(rm, a, checker, margin, memo=False), ends(rm, b, checker, margin,
                                                               memo=False)
        lines = DirectLines(*together, checker)
        both = together[0] + together[1]
        batch_legs(rm, both, [every] * len(both), lines)
        for mine, own in zip(together[0] + together[1], alone[0] + alone[1]):
            assert np.all(mine.legs.status > 0)
            np.testing.assert_array_equal(mine.legs.free_among(every),
                                          own.legs.free_among(every))
            tested += 1
        for (s, t), clear in lines.known.items():
            assert clear == direct_clear(together[0][s], together[1][t], checker)
    assert tested > 8


@pytest.mark.parametrize('degrees', [0.5, 2.0, 30.0])
def test_an_exit_leg_checked_later_gives_the_exit_point_found_at_once(degrees):
    # Starts within the margin of a wedge's sides and near its tip (where the nearest free
    # point can lie behind the tip, its leg blocked): the exit point whose leg the search
    # checks with its other lines (ends with defer, then exact_first) is the one ends finds
    # checking it at once.
    slope = math.tan(math.radians(degrees))
    top = make_obstacle(1, [[1, 3], [4, 3 + 3 * slope], [4, 5], [1, 5]])
    bottom = make_obstacle(2, [[1, 3], [1, 1], [4, 1], [4, 3 - 3 * slope]])
    margin = search_margin(CFG)
    blocked = 0
    for start in [(1.01, 3.0), (1.001, 3.0), (2.5, 3 + 1.5 * slope - margin / 3),
                  (0.999, 3.0), (3.0, 1 - margin / 2)]:
        scene = Scene(Bounds(0, 0, 10, 6), start, (9, 3.5), (top, bottom))
        checker = CollisionChecker(scene)
        if not checker.point_is_free(start):
            continue
        clear_caches()
        rm = search_roadmap(scene)
        at_once = ends(rm, np.array(start), checker, margin, memo=False)
        later = ends(rm, np.array(start), checker, margin, memo=False, defer=True)
        goal = ends(rm, np.array((9.0, 3.5)), checker, margin, memo=True, defer=True)
        ok = all_pairs.exact_first(rm, later, goal, DirectLines(later, goal, checker))
        if not ok:
            blocked += 1
            later = ends(rm, np.array(start), checker, margin, memo=False)
        assert len(later) == len(at_once)
        for a, b in zip(later, at_once):
            np.testing.assert_array_equal(a.point, b.point)
            assert a.unchecked is None
    assert blocked


@pytest.mark.parametrize('seed', range(4))
def test_points_near_the_bounds_are_covered_as_geos_covers_them(seed):
    # Obstacles on the bounds and sharp corners near them; points within a few tolerances
    # of the shrunk bounds, inside and out, are judged as the grown free space covers them.
    rng = np.random.default_rng(seed)
    walls = (make_obstacle(90, [(3, 0), (4, 0), (3.5, 2)]),
             make_obstacle(91, [(0, 4), (2, 4.02), (0, 4.04)]))
    for radius, count in ((0.0, 3), (0.2, 12)):
        scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5),
                      boxes(rng, count) + walls, robot_radius=radius)
        inflation = radius + search_margin(CFG)
        for built in (roadmap.Roadmap(scene, inflation, inflation),
                      roadmap.Roadmap.with_added(roadmap.Roadmap(scene, inflation, inflation),
                                                 [walls[0].polygon.buffer(-0.1)])):
            lo, hi = inflation, np.array([20.0, 10.0]) - inflation
            eps = built.eps
            edge = rng.uniform(lo, hi, (400, 2))
            side = rng.integers(0, 4, 400)
            offset = rng.choice([-20, -6, -1, -1e-3, 0, 1e-3, 1, 6, 20], 400) * eps
            edge[side == 0, 0] = lo + offset[side == 0]
            edge[side == 1, 0] = hi[0] + offset[side == 1]
            edge[side == 2, 1] = lo + offset[side == 2]
            edge[side == 3, 1] = hi[1] + offset[side == 3]
            truth = shapely.covers(built.free_tol, shapely.points(edge))
            assert truth.any() and not truth.all()
            assert [built.covers_point(p) for p in edge] == truth.tolist()


def _square(corner, side, key=900):
    x, y = float(corner[0]), float(corner[1])
    return make_obstacle(key, [(x, y), (x + side, y), (x + side, y + side), (x, y + side)])


def _in_one_grown_part(rm, p, q) -> bool:
    parts = shapely.get_parts(rm.free_tol)
    a, b = (shapely.covers(parts, shapely.Point(*x)) for x in (p, q))
    return bool((a & b).any())


@pytest.mark.parametrize('seed', range(4))
def test_same_part_after_a_box_is_whether_one_part_of_the_grown_free_space_holds_both(seed):
    # A corridor between two walls, closed by a box across it or not, and points on either
    # side, in it and in the box: the answer without the grown region is the region's, and
    # a yes is given without making the grown region.
    rng = np.random.default_rng(seed)
    walls = (make_obstacle(1, [(0, 0), (20, 0), (20, 4), (0, 4)]),
             make_obstacle(2, [(0, 6), (20, 6), (20, 10), (0, 10)]),
             make_obstacle(3, [(5, 4.8), (5.4, 4.8), (5.4, 5.2), (5, 5.2)]))
    scene = Scene(Bounds(0, -1, 20, 11), (1, 5), (19, 5), walls, 0.2)
    clear_caches()
    base = search_roadmap(scene)
    answers = set()
    for _ in range(6):
        x = float(rng.uniform(3, 17))
        side = float(rng.choice([0.3, 1.0, 2.4]))
        box = _square((x, 5.0 - side / 2), side)
        points = [(float(rng.uniform(0.5, 19.5)), float(rng.uniform(4.0, 6.0)))
                  for _ in range(8)] + [(x + side / 2, 5.0), (1, 5), (19, 5)]
        for k in range(0, len(points) - 1):
            rm = roadmap.Roadmap.with_added(base, [box.polygon])
            p, q = points[k], points[k + 1]
            got = rm.same_part(p, q)
            assert not rm.grown.parts_known() or not got
            expected = rm.covers_point(p) and rm.covers_point(q) and \
                _in_one_grown_part(rm, p, q)
            assert got == expected
            answers.add(got)
    assert answers == {False, True}
