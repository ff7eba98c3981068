"""What every plan pays: checks of a scene and config seen before, and the free straight line."""
import math

from cfs_planner.core import cache, collision, shapely_calls
from cfs_planner.core.collision import CollisionChecker, TOLERANCE
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.init.straight import evenly_spaced
from cfs_planner.core.path_density import dense_line, densify
from cfs_planner.core.planner import plan
from cfs_planner.core.scene import Bounds, make_obstacle, Obstacle, Scene, SceneError
import numpy as np
import pytest
import shapely

BOUNDS = Bounds(0, 0, 10, 6)


def _box(oid, x0, y0, x1, y1):
    return make_obstacle(oid, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


# ---- a scene's obstacles, checked once per tuple ------------------------------------------

def test_a_checked_tuple_passes_again_and_a_new_tuple_is_checked():
    a, b = _box(1, 1, 1, 2, 2), _box(2, 4, 4, 5, 5)
    obstacles = (a, b)
    for _ in range(2):
        assert Scene(BOUNDS, (0, 0), (9, 5), obstacles).obstacles is obstacles
    # The same obstacles and one of them again, in a new tuple: refused as ever.
    with pytest.raises(SceneError, match='^obstacle 2: id appears more than once$'):
        Scene(BOUNDS, (0, 0), (9, 5), obstacles + (b,))
    with pytest.raises(SceneError, match='^obstacles: expected Obstacle, got Polygon$'):
        Scene(BOUNDS, (0, 0), (9, 5), obstacles + (shapely.box(7, 1, 8, 2),))


def test_a_refused_tuple_is_refused_every_time():
    a = _box(1, 1, 1, 2, 2)
    twice = (a, a)
    for _ in range(3):
        with pytest.raises(SceneError, match='id appears more than once'):
            Scene(BOUNDS, (0, 0), (9, 5), twice)


def test_a_list_of_obstacles_is_checked_at_every_scene():
    a = _box(1, 1, 1, 2, 2)
    obstacles = [a]
    Scene(BOUNDS, (0, 0), (9, 5), obstacles)
    obstacles.append(a)     # a list can change; its tuple is new at every scene
    with pytest.raises(SceneError, match='id appears more than once'):
        Scene(BOUNDS, (0, 0), (9, 5), obstacles)


def test_clear_caches_forgets_the_checked_tuples():
    from cfs_planner.core import scene
    obstacles = (_box(1, 1, 1, 2, 2),)
    Scene(BOUNDS, (0, 0), (9, 5), obstacles)
    assert scene._checked_obstacles.get(id(obstacles)) is obstacles
    cache.clear_caches()
    assert scene._checked_obstacles.get(id(obstacles)) is None


@pytest.mark.parametrize('pose, message', [
    ((math.nan, 1.0), 'coordinates must be finite'),
    ((1.0, math.inf), 'coordinates must be finite'),
    ((1e6 + 0.5, 1.0), 'coordinates beyond'),
    ((1.0, -2e6), 'coordinates beyond')])
def test_a_pose_of_two_floats_is_still_checked(pose, message):
    with pytest.raises(SceneError, match=f'^start: {message}'):
        Scene(Bounds(-1e6, -1e6, 1e6, 1e6), pose, (0.0, 0.0))


def test_a_pose_of_numpy_numbers_is_kept_as_floats():
    scene = Scene(BOUNDS, np.array([1.0, 2.0]), (np.float64(3.0), np.float32(4.0)))
    assert scene.start == (1.0, 2.0) and scene.goal == (3.0, 4.0)
    assert all(type(v) is float for v in scene.start + scene.goal)


# ---- a config, validated once per object ----------------------------------------------------

def test_an_equal_config_is_validated_on_its_own():
    good = PlannerConfig(num_waypoints=50)
    assert good.validate() is good and good.validate() is good
    # Equal to the valid one (50.0 == 50), yet not an integer count: still refused.
    bad = PlannerConfig(num_waypoints=50.0)
    assert bad == good
    for _ in range(2):
        with pytest.raises(ValueError, match='^num_waypoints: must be an integer'):
            bad.validate()


# ---- the straight line in closed form -------------------------------------------------------

def _lines(rng, count, scale):
    for _ in range(count):
        start = tuple((rng.uniform(-scale, scale, 2)).tolist())
        goal = tuple((np.asarray(start) + rng.uniform(-20, 20, 2)).tolist())
        yield start, goal


@pytest.mark.parametrize('scale', [0.0, 10.0, 1e5])
@pytest.mark.parametrize('n, spacing', [(50, 0.05), (7, 0.3), (1, 2.0), (200, 0.001)])
def test_dense_line_is_densify_of_the_evenly_spaced_line(scale, n, spacing):
    rng = np.random.default_rng(7)
    made = 0
    for start, goal in _lines(rng, 40, scale):
        line = dense_line(start, goal, n, spacing)
        waypoints = evenly_spaced(start, goal, n)
        expected = densify(waypoints, spacing)
        if line is None:
            continue
        made += 1
        dense, pieces = line
        assert dense.shape == expected.shape and dense.flags.c_contiguous
        # The waypoints and the ends exactly; the points between them within rounding.
        assert np.array_equal(dense[::pieces], waypoints)
        assert np.array_equal(dense[[0, -1]], np.array([start, goal]))
        size = max(1.0, np.abs(waypoints).max())
        assert np.abs(dense - expected).max() <= 1e-14 * size
    assert made >= 35


def test_dense_line_declines_where_densify_may_cut_otherwise():
    # Segments of the spacing plus densify's 1e-9: its rounding decides 1 or 2 pieces.
    boundary = 51 * 0.3 * (1 + 1e-9)
    assert dense_line((0.0, 0.0), (boundary, 0.0), 50, 0.3) is None
    assert dense_line((0.0, 0.0), (boundary * (1 + 1e-9), 0.0), 50, 0.3)[1] == 2
    assert dense_line((0.0, 0.0), (boundary * (1 - 1e-9), 0.0), 50, 0.3)[1] == 1
    # Beyond the point budget densify widens the spacing.
    assert dense_line((0.0, 0.0), (1000.0, 0.0), 50, 1e-3) is None
    assert dense_line((0.0, 0.0), (1000.0, 0.0), 50, 1e-3, max_points=10 ** 7) is not None


def _beside(gap, resolution=0.05):
    """Return a free line y = 3 over a box whose top edge is ``gap`` beyond the radius."""
    top = 3.0 - 0.2 - gap
    scene = Scene(BOUNDS, (1.0, 3.0), (9.0, 3.0), (_box(1, 4, 1, 6, top),), robot_radius=0.2)
    return scene, PlannerConfig(path_resolution=resolution)


@pytest.mark.parametrize('resolution, goal', [
    (0.05, (9.0, 3.0)), (0.05, (8.3, 5.1)), (None, (8.3, 5.1)), (0.013, (1.5, 3.7)),
    (0.3, (1.0 + 51 * 0.3 * (1 + 1e-9), 3.0))])   # at a piece boundary: densify itself
def test_a_free_line_is_the_densified_evenly_spaced_line(resolution, goal):
    scene, config = _beside(0.05, resolution)
    scene = Scene(Bounds(0, 0, 20, 6), scene.start, goal, scene.obstacles, 0.2)
    result = plan(scene, config)
    assert result.ok and result.iterations == 0 and result.converged, result.reason
    waypoints = evenly_spaced(scene.start, scene.goal, config.num_waypoints)
    expected = densify(waypoints, resolution) if resolution else waypoints
    assert np.array_equal(result.initial_path, waypoints)
    assert result.path.shape == expected.shape
    np.testing.assert_allclose(result.path, expected, rtol=0, atol=1e-13)
    assert result.length == pytest.approx(math.dist(scene.start, goal), rel=1e-15)
    assert result.initial_path is not result.path
    assert CollisionChecker(scene).path_is_free(result.path)


def test_a_line_inside_the_margin_goes_through_the_loop_and_is_densified():
    scene, config = _beside(0.5 * PlannerConfig().safety_margin)
    result = plan(scene, config)
    assert result.ok and result.iterations >= 1, result.reason
    assert result.reason.startswith('Planned from the global search')
    assert np.all(np.hypot(*np.diff(result.path, axis=0).T) <= 0.05 + 1e-9)


@pytest.mark.parametrize('calls', ['direct', 'public'])
@pytest.mark.parametrize('radius', [0.0, 0.2])
def test_segment_clear_is_the_exact_distance_test(radius, calls, monkeypatch):
    # Both forms of shapely_calls: the C tree's own queries (the pinned shapely) and
    # STRtree's public query (any other).
    chosen = shapely_calls.direct_calls() if calls == 'direct' else \
        shapely_calls.public_calls()
    for name, value in (('tree_dwithin', chosen.tree_dwithin), ('_lines', chosen.linestrings),
                        ('tree_intersects', chosen.tree_intersects), ('_points', chosen.points)):
        monkeypatch.setattr(collision, name, value)
    rng = np.random.default_rng(3)
    obstacles = tuple(Obstacle(i, shapely.buffer(shapely.Point(*rng.uniform(1, 9, 2)),
                                                 rng.uniform(0.1, 0.6), quad_segs=3))
                      for i in range(25))
    scene = Scene(Bounds(0, 0, 10, 10), (0.0, 0.0), (1.0, 1.0), obstacles, radius)
    checker = CollisionChecker(scene)
    polygons = shapely.union_all([ob.polygon for ob in obstacles])
    agree = 0
    for _ in range(300):
        p, q = rng.uniform(0, 10, 2), rng.uniform(0, 10, 2)
        extra = float(rng.choice([0.0, 1e-3, 0.1]))
        line = shapely.LineString([p, q])
        d = radius + extra - TOLERANCE
        truth = (not shapely.dwithin(polygons, line, d)) if d > 0 else \
            not shapely.intersects(shapely.buffer(polygons, -TOLERANCE), line)
        assert checker.segment_clear(p, q, extra) == truth
        assert checker.segments_clear(p, q, extra).tolist() == [truth]
        agree += truth
    assert 30 < agree < 270      # both answers are asked about often
