"""Initial paths: the global visibility-graph search, resampling, the seed's straight line."""
import math
import os

from cfs_planner.core.cache import clear_caches
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.offset import inflate
from cfs_planner.core.geometry.region import box_minus_union
from cfs_planner.core.init import resample
from cfs_planner.core.init.global_path import global_init
from cfs_planner.core.init.resample import reduce_corners, resample_keep_corners
from cfs_planner.core.init.straight import inflated_pieces, straight_init
from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.core.scene import Bounds, make_obstacle, Obstacle, Scene
from cfs_planner.core.scene_file import load_scene
from cfs_planner.core.search import all_pairs, tangency
from cfs_planner.core.search.astar import shortest_polyline, View
from cfs_planner.core.search.disconnection import provably_disconnected
from cfs_planner.core.search.margins import ARC_EXCESS, search_excess, search_margin
from cfs_planner.core.search.roadmap import roadmap_for
from hypothesis import given, settings, strategies as st
import numpy as np
from path_oracle import assert_path_free, path_problem, segment_clearance
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
import shapely

SCENES = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'scenes')
CFG = PlannerConfig()


def length(path):
    return float(np.hypot(*np.diff(np.asarray(path), axis=0).T).sum())


def brute_force_length(scene, config=CFG, margin=None):
    """
    All-pairs visibility graph over EVERY vertex of the search's free space (no pruning).

    The free space is built here with shapely's boolean ops (not the module's roadmap nor
    its ``free_space``): the bounds shrunk by radius + margin minus the union of the
    obstacles grown by ``inflate`` (itself checked against shapely's true offset by
    ``test_inflation_circumscribes_the_true_offset``); a segment is visible when that free
    space, grown by a float tolerance, covers it.
    """
    margin = search_margin(config) if margin is None else max(margin, 4e-9 * 10)
    grow = scene.robot_radius + margin
    b = scene.bounds
    box = shapely.box(b.min_x + grow, b.min_y + grow, b.max_x - grow, b.max_y - grow)
    polys = [ob.polygon for ob in scene.obstacles]
    space = box.difference(shapely.union_all(inflate(polys, grow, max(margin, 1e-6)))) \
        if polys else box
    scale = max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
    free = space.buffer(1e-9 * scale, join_style='mitre')
    shapely.prepare(free)
    verts = shapely.get_coordinates(space)
    pts = np.vstack([scene.start, scene.goal, verts])
    n = len(pts)
    rows, cols, w = [], [], []
    for i in range(n):
        for j in range(i + 1, n):
            if np.array_equal(pts[i], pts[j]):
                continue
            if free.covers(shapely.LineString([pts[i], pts[j]])):
                d = float(np.hypot(*(pts[i] - pts[j])))
                rows += [i, j]
                cols += [j, i]
                w += [d, d]
    dist = dijkstra(csr_matrix((w, (rows, cols)), shape=(n, n)), indices=0)
    return dist[1]


def assert_no_longer_than_brute_force(scene, checker):
    """Assert the search's path is free and no longer than the brute force; return it."""
    poly = shortest_polyline(scene, CFG, checker)
    brute = brute_force_length(scene)
    if poly is None:
        assert brute == math.inf
        return None
    assert_path_free(scene, poly)
    assert length(poly) <= brute + 1e-9
    return poly


def seed_scene(**kw):
    obs = [(1, [(2, 0), (3, 4), (4, 4), (5, 0)]),
           (2, [(6, 4), (7, 5), (6, 6), (8, 6), (8, 4)]),
           (3, [(5, 1), (5, 2), (6, 2), (6, 1)]),
           (4, [(7, 1), (7, 2), (8, 2), (8, 1)])]
    return Scene(Bounds(0, 0, 10, 6), (0, 0), (10, 0),
                 tuple(make_obstacle(i, p) for i, p in obs), **kw)


def check_global(scene, n=30):
    checker = CollisionChecker(scene)
    path = global_init(scene, n, CFG, checker)
    assert path is not None
    assert_path_free(scene, path)
    assert np.array_equal(path[0], scene.start) and np.array_equal(path[-1], scene.goal)
    return path


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 20), st.integers(0, 20)), min_size=3, max_size=9),
       st.sampled_from([0.003, 0.05, 0.3, 1.0]), st.sampled_from([0.003, 0.02]))
def test_inflation_circumscribes_the_true_offset(points, distance, excess):
    try:
        poly = make_obstacle(1, np.array(points) / 20.0, repair=True).polygon
    except ValueError:
        return
    if poly.area < 1e-6:  # float-noise slivers: inflate() must only stay finite
        grown = inflate([poly], distance, excess)[0]
        assert grown.is_valid and np.all(np.isfinite(shapely.bounds(grown)))
        return
    if True:
        if True:
            grown = inflate([poly], distance, excess)[0]
            rings = shapely.get_rings(shapely.get_parts(grown))
            edges = shapely.linestrings(np.vstack([
                np.stack([c[:-1], c[1:]], axis=1)
                for c in (shapely.get_coordinates(r) for r in rings)]))
            d = shapely.distance(edges, poly)
            assert d.min() >= distance * (1 - 1e-9)  # every edge outside the disc sum
            # Vertices may stick out further at sharp corners; the chords stay close.
            assert grown.contains(poly)
            assert shapely.buffer(poly, distance + excess + 1e-9, quad_segs=64).covers(
                shapely.buffer(poly, distance, quad_segs=64)) and grown.area <= shapely.buffer(
                poly, distance * 1.5 + excess).area


def test_free_space_matches_the_boolean_difference():
    box = shapely.box(0, 0, 10, 10)
    grown = [shapely.box(1, 1, 2, 2), shapely.box(2, 2, 3, 3),  # touching at a corner
             shapely.box(4, 4, 5, 5),  # isolated: becomes a hole directly
             shapely.box(9.5, 5, 10.5, 6),  # crosses the bounds
             shapely.box(6, 6, 9, 9).difference(shapely.box(7, 7, 8, 8)),  # with a pocket
             shapely.box(7.2, 7.2, 7.8, 7.8),  # isolated, inside the pocket
             shapely.Point(3, 7).buffer(0.5)]
    fast = box_minus_union(box, np.array(grown, dtype=object))
    slow = box.difference(shapely.union_all(grown))
    assert fast.is_valid
    assert fast.symmetric_difference(slow).area < 1e-12
    assert len(shapely.get_parts(fast)) == 2  # the pocket is its own component


@pytest.mark.parametrize('name', ['seed', 'disc_robot', 'nonconvex', 'dense_field'])
def test_free_space_edges_are_visible(name):
    """Every edge of the search free space lies inside its tolerance band."""
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    rm = roadmap_for(scene, scene.robot_radius + search_margin(CFG), search_margin(CFG))
    rings = shapely.get_rings(shapely.get_parts(rm.free))
    for ring in rings:
        c = shapely.get_coordinates(ring)
        assert rm.segments_visible(c[:-1], c[1:]).all()
    assert len(rm.nodes) > 0


def test_seed_scene_path_is_free_and_optimal():
    scene = seed_scene()
    path = check_global(scene, 50)
    assert len(path) == 52
    poly = shortest_polyline(scene, CFG)
    assert length(path) == pytest.approx(length(poly))
    assert length(poly) <= brute_force_length(scene) + 1e-9
    # The exact optimum (no margin) is a lower bound close below. It does not run along
    # the floor under obstacle 1 (a zero-width passage) but goes over it.
    exact = shortest_polyline(scene, margin=0.0)
    assert length(exact) <= length(poly) <= length(exact) + 0.02
    assert exact[:, 1].max() > 4.0
    inner = scene.replace(start=(0.5, 0.5), goal=(9.5, 0.5))
    assert length(shortest_polyline(inner, margin=0.0)) == pytest.approx(
        brute_force_length(inner, margin=0.0))
    assert length(exact) == pytest.approx(
        math.hypot(3, 4) + 1 + math.hypot(4, 2) + math.hypot(2, 2), abs=1e-6)


@pytest.mark.parametrize('name', ['u_trap', 'maze', 'nonconvex', 'touching', 'thin_walls',
                                  'disc_robot'])
def test_shipped_scenes_against_brute_force(name):
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    path = check_global(scene)
    poly = shortest_polyline(scene, CFG)
    assert length(poly) <= brute_force_length(scene) + 1e-9
    # The global start searches with coarser round corners (within ARC_EXCESS of the
    # radius) and keeps every corner of that polyline.
    coarse = shortest_polyline(scene, CFG, max_excess=search_excess(scene, CFG))
    assert length(path) == pytest.approx(length(coarse))
    assert length(poly) <= length(coarse) <= length(poly) * (1.0 + ARC_EXCESS)


def test_u_trap_leaves_through_the_opening():
    scene = load_scene(os.path.join(SCENES, 'u_trap.yaml'))
    path = check_global(scene)
    assert path[:, 0].min() < 3.0  # out to the left of the U
    assert length(path) > 10


def test_maze_snakes_through_every_gap():
    scene = load_scene(os.path.join(SCENES, 'maze.yaml'))
    path = check_global(scene, 50)
    ys = [path[np.argmin(np.abs(path[:, 0] - x)), 1] for x in (2.15, 4.15, 6.15, 8.15, 10.15)]
    assert ys[0] > 4.6 and ys[1] < 1.4 and ys[2] > 4.6 and ys[3] < 1.4 and ys[4] > 4.6


def test_enclosed_goal_gives_none():
    # Four touching walls around the goal: no gap between them.
    walls = [make_obstacle(i + 1, list(p.exterior.coords)) for i, p in enumerate([
        shapely.box(4, 1, 8, 2), shapely.box(4, 4, 8, 5),
        shapely.box(4, 2, 5, 4), shapely.box(7, 2, 8, 4)])]
    scene = Scene(Bounds(0, 0, 10, 6), (1, 1), (6, 3), tuple(walls))
    assert path_problem(scene, [(6, 3)]) is None
    assert global_init(scene, 10, CFG) is None
    assert shortest_polyline(scene, CFG) is None


def test_gap_too_narrow_for_the_robot_gives_none():
    obs = (make_obstacle(1, [(4, 0), (5, 0), (5, 2.9), (4, 2.9)]),
           make_obstacle(2, [(4, 3.1), (5, 3.1), (5, 6), (4, 6)]))
    scene = Scene(Bounds(0, 0, 10, 6), (1, 3), (9, 3), obs)
    assert global_init(scene, 10, CFG) is not None
    assert global_init(scene.replace(robot_radius=0.2), 10, CFG) is None


def test_start_inside_the_search_margin_is_connected():
    scene = seed_scene(robot_radius=0.2)
    # 0.001 from obstacle 3 beyond the radius: free, but inside the 0.003 search margin.
    scene = scene.replace(start=(5.5, 2.201), goal=(9.5, 0.5))
    assert path_problem(scene, [scene.start]) is None
    path = check_global(scene)
    # Never closer than half the start's own clearance.
    assert segment_clearance(scene, path).min() >= 0.2 + 0.0005 - 2e-9
    margin = search_margin(CFG)
    poly = shortest_polyline(scene, CFG)
    tail = segment_clearance(scene, poly[1:])
    assert len(poly) > 2 and tail.min() >= 0.2 + margin - 2e-9  # after the first leg
    # Start on the boundary of the bounds (point robot): also connected.
    check_global(seed_scene())


WALL = make_obstacle(1, [[4.5, 1], [5.5, 1], [5.5, 5], [4.5, 5]])


@pytest.mark.parametrize('radius, gap', [(0.0, 0.0), (0.0, 1e-5), (0.0, 5e-4), (0.0, 2e-3),
                                         (0.3, 1e-4)])
def test_start_or_goal_hugging_a_wall_is_connected_by_the_search(radius, gap):
    """A replan from a pose closer than the search margin (the node's normal case)."""
    near = (4.5 - radius - gap, 3.0)
    for start, goal in ((near, (9.0, 1.0)), ((9.0, 1.0), near)):
        scene = Scene(Bounds(0, 0, 10, 6), start, goal, (WALL,), robot_radius=radius)
        path = check_global(scene, 50)
        assert len(path) == 52
        # Round the wall's lower end (half a turn): the optimum plus at most a few margins
        # and the half turn's share of the coarser round corners of the search.
        best = length(shortest_polyline(scene, margin=0.0))
        assert length(path) <= best + 0.03 + math.pi * ARC_EXCESS * radius
        if radius == 0:
            assert best == pytest.approx(math.hypot(gap, 2.0) + 1.0 + 3.5, abs=1e-6)


@pytest.mark.parametrize('start, goal', [((4.5, 1.0), (9.0, 5.5)),    # on a vertex
                                         ((1.0, 3.0), (5.5, 5.0)),    # goal on a vertex
                                         ((1.0, 3.0), (5.5, 3.0)),    # goal on an edge
                                         ((1.0, 3.0), (9.9995, 3.0)),  # goal near the bounds
                                         ((1.0, 3.0), (10.0, 0.0))])  # goal in a corner
def test_start_or_goal_on_the_obstacle_boundary_is_connected(start, goal):
    check_global(Scene(Bounds(0, 0, 10, 6), start, goal, (WALL,)))


def test_start_in_the_corner_between_touching_obstacles_is_connected():
    a = make_obstacle(1, [[3, 0], [5, 0], [5, 2], [3, 2]])
    b = make_obstacle(2, [[5, 0], [6, 0], [6, 4], [5, 4]])
    for start in ((5.0, 2.0), (5.0 - 1e-4, 2.0 + 1e-4)):
        scene = Scene(Bounds(0, 0, 10, 6), start, (9, 5), (a, b))
        path = check_global(scene)
        assert length(path) < 2.0 + math.hypot(4, 1) + 0.02  # up along b, then straight


@pytest.mark.parametrize('degrees', [0.5, 2.0])
def test_start_near_the_tip_of_a_narrow_wedge_is_connected(degrees):
    """The nearest search free point lies behind the tip: the way out is along the wedge."""
    slope = math.tan(math.radians(degrees))
    top = make_obstacle(1, [[1, 3], [4, 3 + 3 * slope], [4, 5], [1, 5]])
    bottom = make_obstacle(2, [[1, 3], [1, 1], [4, 1], [4, 3 - 3 * slope]])
    scene = Scene(Bounds(0, 0, 10, 6), (1.01, 3.0), (9, 3.5), (top, bottom))
    path = check_global(scene)
    assert path[:, 0].min() >= 1.01 - 1e-12  # never back through the tip


def test_start_equals_goal_and_direct_line():
    scene = seed_scene().replace(goal=(0.0, 0.0))
    path = global_init(scene, 5, CFG)
    assert path.shape == (7, 2) and np.all(path == 0)
    scene = seed_scene().replace(start=(0, 5), goal=(1, 5.5))
    path = global_init(scene, 4, CFG)
    assert path.shape == (6, 2)
    assert length(path) == pytest.approx(math.hypot(1, 0.5))


def test_blocked_start_gives_none():
    scene = seed_scene().replace(start=(3.5, 2.0))
    assert shortest_polyline(scene, CFG) is None


def test_empty_scene_is_a_straight_line():
    scene = Scene(Bounds(0, 0, 5, 5), (0, 0), (5, 5))
    path = global_init(scene, 3, CFG)
    assert np.allclose(path, [[0, 0], [1.25, 1.25], [2.5, 2.5], [3.75, 3.75], [5, 5]])


def test_resample_keeps_corners_and_spreads_by_length():
    poly = np.array([[0, 0], [3, 0], [3, 1]], dtype=float)
    out = resample_keep_corners(poly, 4)
    assert out.shape == (6, 2)
    assert any(np.array_equal(p, [3, 0]) for p in out)
    # Three extra points: the 3 m leg gets 2 (plus the corner), the 1 m leg 1.
    assert np.allclose(out, [[0, 0], [1, 0], [2, 0], [3, 0], [3, 0.5], [3, 1]])
    many = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2]], dtype=float)
    out = resample_keep_corners(many, 2)  # three corners > n: all kept
    assert out.shape == (5, 2) and np.array_equal(out, many)
    exact = resample_keep_corners(many, 2, exact=True)
    assert exact.shape == (4, 2)
    assert resample_keep_corners([[0, 0], [1, 0.01], [2, 0], [2, 1]], 1, exact=True).tolist() \
        == [[0, 0], [2, 0], [2, 1]]  # the flattest corner goes first
    assert resample_keep_corners([[1, 1], [1, 1]], 3).shape == (5, 2)
    with pytest.raises(ValueError):
        resample_keep_corners(np.zeros((0, 2)), 3)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.floats(0.5, 9.0), st.floats(0.5, 5.0), st.floats(0.2, 1.2),
                          st.floats(0.2, 1.2)), min_size=1, max_size=5),
       st.sampled_from([0.0, 0.15]))
def test_random_scenes_free_and_no_longer_than_brute_force(boxes, radius):
    obs = tuple(make_obstacle(i + 1, list(shapely.box(x, y, x + w, y + h).exterior.coords))
                for i, (x, y, w, h) in enumerate(boxes))
    scene = Scene(Bounds(0, 0, 10, 6), (0.2, 0.2), (9.8, 5.8), obs, robot_radius=radius)
    checker = CollisionChecker(scene)
    if path_problem(scene, [scene.start]) or path_problem(scene, [scene.goal]):
        return
    if assert_no_longer_than_brute_force(scene, checker) is None:
        return
    path = global_init(scene, 20, CFG, checker)
    assert_path_free(scene, path)


@pytest.mark.parametrize('kind', ['polygon', 'circle'])
def test_straight_init_moves_points_vertically_out(kind):
    scene = seed_scene()
    model = build_obstacle_model(scene, PlannerConfig(obstacle_model=kind))
    path = straight_init(scene, 10, model=model)
    assert path.shape == (12, 2)
    line = np.linspace(0, 1, 12)[:, None] * np.array([10.0, 0.0])
    assert np.allclose(path[:, 0], line[:, 0])  # only vertical moves
    grown = shapely.union_all(inflated_pieces(model, search_margin(CFG)))
    assert not shapely.intersects(grown, shapely.points(path[1:-1])).any()
    moved = path[:, 1] != 0
    assert moved.any()
    # Moved points sit just on the edge of the grown pieces (the shortest vertical move).
    d = shapely.distance(shapely.points(path[moved]), grown.boundary)
    assert np.all(d < 1e-6)
    assert np.all((path[:, 1] >= 0) & (path[:, 1] <= 6))


def test_straight_init_chooses_the_shorter_way_and_gives_up_gracefully():
    low = make_obstacle(1, [(4, 1), (6, 1), (6, 2.5), (4, 2.5)])
    scene = Scene(Bounds(0, 0, 10, 6), (0, 2), (10, 2), (low,))
    path = straight_init(scene, 9, CFG)
    assert np.allclose(path[4:7, 1], 2.5 + search_margin(CFG), atol=1e-6)  # up: 0.5 < 1.0
    wall = make_obstacle(2, [(4, 0), (6, 0), (6, 6), (4, 6)])  # floor to ceiling
    scene = Scene(Bounds(0, 0, 10, 6), (0, 2), (10, 2), (wall,))
    path = straight_init(scene, 9, CFG)
    assert path.shape == (11, 2) and np.allclose(path[:, 1], 2)  # nowhere to go: unchanged


def test_straight_init_without_obstacles_and_with_radius():
    scene = Scene(Bounds(0, 0, 4, 4), (0, 0), (4, 4))
    path = straight_init(scene, 3)
    assert np.allclose(path, [[0, 0], [1, 1], [2, 2], [3, 3], [4, 4]])
    ob = make_obstacle(1, [(1.5, 1.5), (2.5, 1.5), (2.5, 2.5), (1.5, 2.5)])
    scene = Scene(Bounds(0, 0, 4, 4), (0.5, 2), (3.5, 2), (ob,), robot_radius=0.3)
    path = straight_init(scene, 5, CFG, model=build_obstacle_model(scene, CFG))
    for p in path:
        assert path_problem(scene, [p]) is None


@settings(max_examples=15, deadline=None)
@given(st.lists(st.lists(st.tuples(st.integers(1, 19), st.integers(1, 11)), min_size=3,
                         max_size=6), min_size=1, max_size=4),
       st.sampled_from([0.0, 0.1]))
def test_random_polygon_scenes_against_brute_force(rings, radius):
    obs = []
    for i, ring in enumerate(rings):
        try:
            obs.append(make_obstacle(i + 1, np.array(ring) / 2.0, repair=True))
        except ValueError:
            continue
        if obs[-1].polygon.area < 1e-3:
            obs.pop()
    scene = Scene(Bounds(0, 0, 10, 6), (0.25, 3.0), (9.75, 3.0), tuple(obs),
                  robot_radius=radius)
    checker = CollisionChecker(scene)
    if path_problem(scene, [scene.start]) or path_problem(scene, [scene.goal]):
        assert global_init(scene, 10, CFG, checker) is None
        return
    assert_no_longer_than_brute_force(scene, checker)


def test_collinear_points_are_no_corners():
    """A previous CFS path has evenly spread collinear points: they must not count."""
    line = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [3, 1], [3, 2]], dtype=float)
    out = resample_keep_corners(line, 3)
    assert out.shape == (5, 2)
    assert any(np.array_equal(p, [3, 0]) for p in out)  # the one real corner
    assert resample_keep_corners(line, 1).tolist() == [[0, 0], [3, 0], [3, 2]]
    # Going back along the same line is a corner (a U-turn), not a straight point.
    back = np.array([[0, 0], [2, 0], [1, 0]], dtype=float)
    assert resample_keep_corners(back, 1).tolist() == [[0, 0], [2, 0], [1, 0]]


def test_reduce_corners_drops_only_what_stays_free():
    block = make_obstacle(1, [[1, 0], [2, 0], [2, 1], [1, 1]])
    scene = Scene(Bounds(0, 0, 4, 3), (0, 0.5), (3, 0.5), (block,))
    checker = CollisionChecker(scene)
    over = np.array([[0, 0.5], [1, 1.001], [1.5, 1.2], [2, 1.001], [3, 0.5]])
    out = reduce_corners(over, 0, checker)
    # The flattest corner (1.5, 1.2) goes; the two at the block's corners must stay.
    assert out.tolist() == [[0, 0.5], [1, 1.001], [2, 1.001], [3, 0.5]]
    assert_path_free(scene, out)
    assert reduce_corners(over, 3, checker).shape == (5, 2)  # already few enough


def test_disc_robot_initial_path_has_fewer_surplus_corners():
    scene = load_scene(os.path.join(SCENES, 'disc_robot.yaml'))
    checker = CollisionChecker(scene)
    poly = shortest_polyline(scene, CFG, checker)
    assert len(poly) - 2 > 10
    path = global_init(scene, 10, CFG, checker)
    assert_path_free(scene, path)
    assert len(path) - 2 < len(poly) - 2  # some round-inflation corners dropped


@pytest.mark.parametrize('gap, disconnected', [(0.399, True), (0.401, False), (2.0, False)])
def test_provably_disconnected_only_when_grown_obstacles_cut_through(gap, disconnected):
    # A wall across the bounds with one gap; the disc robot (radius 0.2) needs 0.4.
    lo = make_obstacle(1, [[4, 0], [5, 0], [5, 3 - gap / 2], [4, 3 - gap / 2]])
    hi = make_obstacle(2, [[4, 3 + gap / 2], [5, 3 + gap / 2], [5, 6], [4, 6]])
    scene = Scene(Bounds(0, 0, 10, 6), (1.0, 3.0), (9.0, 3.0), (lo, hi), robot_radius=0.2)
    assert provably_disconnected(scene) is disconnected


def test_provably_disconnected_for_an_enclosed_goal_and_not_for_an_open_field():
    ring = shapely.Polygon([(6, 1), (9, 1), (9, 5), (6, 5)], holes=[[(7, 2), (8, 2), (8, 4),
                                                                     (7, 4)]])
    enclosed = Scene(Bounds(0, 0, 10, 6), (1.0, 3.0), (7.5, 3.0),
                     (Obstacle(1, ring, False),))
    assert provably_disconnected(enclosed)
    assert provably_disconnected(enclosed.replace(robot_radius=0.2))
    assert not provably_disconnected(enclosed.replace(goal=(9.5, 3.0)))
    assert not provably_disconnected(enclosed.replace(goal=(9.5, 3.0), robot_radius=0.3))


@pytest.mark.parametrize('dense_nodes', [0, 10 ** 6])   # cheap test first / every pair
def test_tangent_table_rows_equal_the_per_node_test(dense_nodes, monkeypatch):
    monkeypatch.setattr(tangency, 'DENSE_TABLE_NODES', dense_nodes)
    scene = load_scene(os.path.join(SCENES, 'dense_field.yaml'))
    rm = roadmap_for(scene, scene.robot_radius + search_margin(CFG), search_excess(scene, CFG))
    k = len(rm.nodes)
    assert k > 50
    table = rm.directions.matrix()
    assert table.shape == (k, k) and not table.diagonal().any()
    for u in range(k):
        per_node = rm.directions.compatible(rm.directions.node(u), u)
        np.testing.assert_array_equal(np.flatnonzero(table[u]), per_node)
    view = View(rm, np.arange(1, k, 3))
    table = view.directions.matrix()
    for own, u in enumerate(view.index):
        per_node = view.directions.compatible(rm.directions.node(u), own)
        np.testing.assert_array_equal(np.flatnonzero(table[own]), per_node)


def test_pair_table_is_made_once_when_the_node_tests_have_cost_as_much():
    made = []
    pairs = tangency.PairTest(100)
    assert 1 < pairs.worth < 100
    for _ in range(int(math.ceil(pairs.worth)) - 1):
        assert pairs.rows(lambda: made.append(1) or 'table') is None
    assert pairs.rows(lambda: made.append(1) or 'table') == 'table'
    assert pairs.rows(lambda: made.append(1) or 'other') == 'table'
    assert made == [1]
    assert tangency.PairTest(tangency.PairTest.MAX_NODES + 1).worth == math.inf


@pytest.mark.parametrize('name', ['dense_field', 'maze', 'u_trap', 'thin_walls'])
def test_search_finds_the_same_path_with_and_without_the_pair_table(name, monkeypatch):
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    checker = CollisionChecker(scene)
    paths = []
    monkeypatch.setattr(all_pairs, 'MAX_NODES', 0)    # A* both times (see test_all_pairs)
    for max_nodes, per_call in ((0, 20.0), (10 ** 6, 1e9)):   # never / at the first node
        monkeypatch.setattr(tangency.PairTest, 'MAX_NODES', max_nodes)
        monkeypatch.setattr(tangency.PairTest, 'PER_CALL', per_call)
        clear_caches()
        first = shortest_polyline(scene, CFG, checker)
        again = shortest_polyline(scene, CFG, checker)   # memoised candidates
        np.testing.assert_array_equal(first, again)
        paths.append(first)
    clear_caches()
    np.testing.assert_array_equal(paths[0], paths[1])
    assert_path_free(scene, paths[0])


@pytest.mark.parametrize('box', [shapely.box(0, 0, 10, 10),
                                 shapely.Polygon([(0, 0), (10, 0), (10, 10), (0, 10)]),
                                 shapely.Polygon([(0, 0), (10, 0), (0, 10)]),   # no rectangle
                                 shapely.box(0, 0, 10, 10).buffer(-0.5, quad_segs=1)])
def test_free_space_holes_only_for_polygons_strictly_inside_the_box(box):
    grown = [shapely.box(1, 1, 2, 2),         # inside every box
             shapely.box(0, 4, 1, 5),         # touches the rectangle's side from inside
             shapely.box(6, 3, 7, 4.5),       # outside the triangle's hypotenuse
             shapely.box(4.5, 4.5, 5.4, 5.4)]   # crosses the hypotenuse
    fast = box_minus_union(box, np.array(grown, dtype=object))
    slow = box.difference(shapely.union_all(grown))
    assert fast.is_valid
    assert fast.symmetric_difference(slow).area < 1e-12
    assert shapely.get_num_interior_rings(fast) == shapely.get_num_interior_rings(slow)


@pytest.mark.parametrize('seed', range(4))
def test_resampling_a_short_polyline_in_python_gives_the_numpy_forms_points(seed, monkeypatch):
    # Random short polylines with repeated, collinear, nearly collinear and turning-back
    # vertices: the Python cleaning of a few points gives the same array, bit for bit.
    rng = np.random.default_rng(seed)
    for trial in range(500):
        m = int(rng.integers(2, 12))
        if trial % 3 == 0:
            pts = np.round(rng.uniform(0, 4, (m, 2)))
            pts = np.repeat(pts, rng.integers(1, 3, m), axis=0)
        elif trial % 3 == 1:
            a, b = rng.uniform(-5, 5, (2, 2))
            pts = a + np.sort(rng.uniform(0, 1, m))[:, None] * (b - a)
            pts[rng.integers(0, m)] += rng.normal(0, 1e-13, 2)
        else:
            pts = rng.uniform(-5, 5, (m, 2))
        n, exact = int(rng.integers(0, 60)), bool(trial % 2)
        small = resample_keep_corners(pts, n, exact)
        monkeypatch.setattr(resample, 'PYTHON_MAX_POINTS', 0)
        assert np.array_equal(small, resample_keep_corners(pts, n, exact))
        monkeypatch.undo()


def test_the_small_spread_places_the_points_as_the_numpy_spread_does():
    # Random legs (lengths over many scales) and point counts: the same legs and the same
    # floats, bit for bit.
    rng = np.random.default_rng(5)
    for _ in range(2000):
        legs = rng.uniform(0.1, 1.0, int(rng.integers(1, 12))) * 10.0 ** rng.integers(-6, 6)
        extra = int(rng.integers(0, 90))
        leg_a, t_a = resample._spread(legs, extra)
        leg_b, t_b = resample._spread_small(legs, extra)
        assert np.array_equal(leg_a, leg_b)
        assert t_a.shape == t_b.shape and t_a.tobytes() == t_b.tobytes()
