"""Scene and obstacle validation: every bad input is refused with a message that says why."""
import math

from cfs_planner.core.scene import Bounds, make_obstacle, Scene, SceneError, try_make_obstacles
import numpy as np
import pytest
import shapely

SQUARE = [[1, 1], [2, 1], [2, 2], [1, 2]]


@pytest.mark.parametrize('points, problem', [
    ([[0, 0], [1, 1]], 'at least 3 distinct'),
    ([[0, 0], [0, 0], [1, 1], [1, 1]], 'at least 3 distinct'),
    ([[0, 0], [1, 1], [2, 2], [3, 3]], 'collinear'),
    ([[0, 0.9], [0.05, 0.85], [0.1, 0.8]], 'collinear'),
    ([[0, 0], [1, 0], [math.nan, 1]], 'finite'),
    ([[0, 0], [1, 0], [math.inf, 1]], 'finite'),
    ([[0, 0], [1e300, 0], [0, 1e300]], 'not supported'),
    ([[0, 0], [2, 2], [2, 0], [0, 2]], 'not simple'),
    ([[0, 0], ['a', 0], [0, 1]], 'two numbers'),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], 'two numbers'),
    (5, 'list of [x, y]'),
])
def test_bad_polygons_are_refused_with_the_obstacle_and_the_problem(points, problem):
    with pytest.raises(SceneError) as err:
        make_obstacle(7, points)
    assert 'obstacle 7' in str(err.value)
    assert problem in str(err.value)


def test_rings_of_either_orientation_closed_or_open_describe_the_same_region():
    variants = [SQUARE, SQUARE[::-1], SQUARE + [SQUARE[0]], [SQUARE[0]] + SQUARE + SQUARE[:1]]
    polys = [make_obstacle(1, v).polygon for v in variants]
    for p in polys:
        assert p.is_valid and p.area == pytest.approx(1.0)
        assert p.symmetric_difference(polys[0]).area == pytest.approx(0.0)


def test_bow_tie_is_repaired_only_when_asked_and_keeps_both_lobes():
    bow_tie = [[0, 0], [2, 2], [2, 0], [0, 2]]
    ob = make_obstacle(3, bow_tie, repair=True)
    assert ob.repaired
    assert ob.polygon.area == pytest.approx(2.0)
    assert ob.polygon.contains(shapely.Point(0.2, 1.0))
    assert ob.polygon.contains(shapely.Point(1.8, 1.0))
    assert not make_obstacle(4, SQUARE, repair=True).repaired


def test_scene_refuses_poses_outside_the_bounds_and_bad_radius():
    bounds = Bounds(0, 0, 10, 6)
    with pytest.raises(SceneError, match='goal'):
        Scene(bounds, (0, 0), (11, 0))
    with pytest.raises(SceneError, match='start'):
        Scene(bounds, (math.nan, 0), (1, 0))
    with pytest.raises(SceneError, match='robot_radius'):
        Scene(bounds, (0, 0), (1, 0), robot_radius=-0.1)
    with pytest.raises(SceneError, match='bounds'):
        Bounds(0, 0, 0, 6)
    ob = make_obstacle(1, SQUARE)
    with pytest.raises(SceneError, match='obstacle 1: id appears more than once'):
        Scene(bounds, (0, 0), (1, 0), obstacles=(ob, ob))


def test_a_valid_scene_keeps_its_values():
    ob = make_obstacle(1, SQUARE)
    scene = Scene(Bounds(0, 0, 10, 6), [0, 0], [10, 0], [ob], robot_radius=0.25)
    assert scene.start == (0.0, 0.0) and scene.goal == (10.0, 0.0)
    assert scene.obstacles == (ob,)
    assert scene.replace(goal=(5, 5)).goal == (5.0, 5.0)


# ---- the edges the mutation run of scene.py found untested ------------------------------


@pytest.mark.parametrize('args', [(0, 10, 20, 5), (10, 0, 5, 20), (0, 2, 1, 2), (3, 0, 3, 1)])
def test_bounds_need_min_below_max_on_each_axis_and_say_so_exactly(args):
    lo, hi = f'[{args[0]:g}, {args[1]:g}]', f'[{args[2]:g}, {args[3]:g}]'
    with pytest.raises(SceneError) as err:
        Bounds(*args)
    assert str(err.value) == (f'bounds: min must be below max on both axes, got min {lo} '
                              f'and max {hi}')


def test_bounds_keep_each_value_in_its_place():
    b = Bounds(1, 2, 3, 4)
    assert b.as_list() == [1.0, 2.0, 3.0, 4.0]
    assert (b.min_x, b.min_y, b.max_x, b.max_y) == (1.0, 2.0, 3.0, 4.0)
    assert b.polygon.bounds == (1.0, 2.0, 3.0, 4.0)


@pytest.mark.parametrize('ok, bad', [((1e6, 0.0), (1e6 + 0.5, 0.0)),
                                     ((0.0, 1e6), (0.0, 1e6 + 0.5)),
                                     ((-1e6, -1e6), (-1e6, -1e6 - 0.5))])
def test_coordinates_up_to_a_million_are_accepted_and_none_beyond(ok, bad):
    bounds = Bounds(-1e6, -1e6, 1e6, 1e6)
    assert Scene(bounds, ok, (0, 0)).start == ok
    with pytest.raises(SceneError, match='^start: coordinates beyond ±1e[+]06 are not supported'):
        Scene(bounds, bad, (0, 0))


@pytest.mark.parametrize('value', [None, 3, ['a', 1], [1, 2, 3], [1]])
def test_a_pose_that_is_not_two_numbers_is_refused(value):
    with pytest.raises(SceneError, match=r'^start: expected two numbers \[x, y\], got '):
        Scene(Bounds(0, 0, 10, 6), value, (1, 1))


@pytest.mark.parametrize('radius', [None, 'x', [0.1]])
def test_a_radius_that_is_not_a_number_is_refused(radius):
    with pytest.raises(SceneError, match='^robot_radius: expected a number, got '):
        Scene(Bounds(0, 0, 10, 6), (0, 0), (1, 1), robot_radius=radius)


def test_a_pose_outside_the_bounds_is_named_with_its_coordinates():
    with pytest.raises(SceneError) as err:
        Scene(Bounds(0, 0, 10, 6), (12, 3), (1, 1))
    assert str(err.value) == 'start: [12, 3] lies outside the bounds [0.0, 0.0, 10.0, 6.0]'
    with pytest.raises(SceneError) as err:
        Scene(Bounds(0, 0, 10, 6), (1, 1), (4, -2))
    assert str(err.value) == 'goal: [4, -2] lies outside the bounds [0.0, 0.0, 10.0, 6.0]'


def test_defaults_equality_and_immutability():
    from dataclasses import FrozenInstanceError
    ob = make_obstacle(1, SQUARE)
    scene = Scene(Bounds(0, 0, 10, 6), (0, 0), (1, 1), (ob,))
    assert scene.robot_radius == 0.0 and scene.frame_id == 'map' and scene.name is None
    assert not ob.repaired
    from cfs_planner.core.scene import Obstacle
    assert not Obstacle(2, shapely.box(0, 0, 1, 1)).repaired
    assert scene == scene.replace(name='another name')   # the name is no part of the problem
    for thing, field in ((scene, 'robot_radius'), (ob, 'id'), (scene.bounds, 'min_x')):
        with pytest.raises(FrozenInstanceError):
            setattr(thing, field, 1)


def test_an_obstacle_built_directly_must_be_a_valid_polygon():
    from cfs_planner.core.scene import Obstacle
    with pytest.raises(SceneError, match='obstacle 3: expected a polygon, got Point'):
        Obstacle(3, shapely.Point(0, 0))
    spike = shapely.Polygon([(0, 0), (2, 0), (2, 2), (1, 2), (1, 3), (1, 2), (0, 2)])
    assert not spike.is_valid and spike.area > 0
    with pytest.raises(SceneError, match='obstacle 3: polygon must be valid'):
        Obstacle(3, spike)
    with pytest.raises(SceneError, match='obstacle 3: polygon must be valid'):
        Obstacle(3, shapely.Polygon())


def test_rings_are_the_vertices_without_the_closing_point():
    ob = make_obstacle(1, SQUARE)
    rings = ob.rings()
    assert len(rings) == 1 and rings[0].shape == (4, 2)
    assert {tuple(p) for p in rings[0]} == {tuple(map(float, p)) for p in SQUARE}
    bow = make_obstacle(2, [[0, 0], [2, 2], [2, 0], [0, 2]], repair=True)
    assert bow.polygon.geom_type == 'MultiPolygon'
    assert sorted(r.shape for r in bow.rings()) == [(3, 2), (3, 2)]


@pytest.mark.parametrize('points', [
    [(0, 0), (2, 0), (2, 2), (0, 2), (2, 0)],      # the last vertex repeats the second
    [(0, 0), (2, 0), (2, 2), (0, 0), (0, 2)],      # the first vertex again, one before the end
    [(0, 0), (2, 0), (0, 0), (2, 2), (0, 2)],      # the first vertex again, mid-ring
])
def test_only_repeated_neighbours_and_the_closing_point_are_dropped(points):
    with pytest.raises(SceneError, match='not simple'):
        make_obstacle(1, points)


@pytest.mark.parametrize('points, ok', [
    ([(0, 0), (10, 0), (5, 1e-12)], False),    # area 5e-12 against a noise of 1e-10
    ([(0, 0), (10, 0), (5, 1e-11)], False),    # 5e-11: still below
    ([(0, 0), (10, 0), (5, 1e-10)], True),     # 5e-10: above
    ([(0, 0), (1e-3, 0), (5e-4, 1e-9)], True),  # tiny, 5e-13 against a noise of 1e-18
    ([(1000, 0), (1001, 0), (1001, 1e-6), (1000, 1e-6)], True),   # far from the origin
    ([(0, 1000), (1e-6, 1000), (1e-6, 1001), (0, 1001)], True),
])
def test_zero_area_is_judged_against_the_obstacle_s_own_extent(points, ok):
    """The noise floor is 1e-12 times the squared extent of the polygon, wherever it lies."""
    if ok:
        assert make_obstacle(1, points).polygon.area > 0
    else:
        with pytest.raises(SceneError, match='zero area'):
            make_obstacle(1, points)


def test_a_repaired_ring_whose_parts_are_slivers_has_zero_area():
    # Its hull (2e-10) passes the collinear check; the bow tie's two lobes hold 5e-11.
    with pytest.raises(SceneError, match='obstacle 1: polygon has zero area .its parts cancel'):
        make_obstacle(1, [(0, 0), (10, 2e-11), (10, 0), (0, 2e-11)], repair=True)


@pytest.mark.parametrize('oid', [None, 'x', [1]])
def test_an_obstacle_id_that_is_not_an_integer_is_refused(oid):
    with pytest.raises(SceneError, match='^obstacle id must be an integer, got '):
        make_obstacle(oid, SQUARE)


def _refused_as_one_by_one(items) -> int:
    """Check try_make_obstacles against make_obstacle item by item; return how many it refused."""
    refused = 0
    for (oid, points), quick in zip(items, try_make_obstacles(items)):
        try:
            one = make_obstacle(oid, points)
        except SceneError:
            assert quick is None
            refused += 1
            continue
        assert quick is not None and quick == one
        assert quick.polygon.wkb == one.polygon.wkb
    return refused


def test_obstacles_made_at_once_are_those_made_one_by_one():
    # Random rings, many of them self-crossing, some with repeated or collinear points:
    # each is the same Obstacle as make_obstacle's, or None where make_obstacle refuses it.
    rng = np.random.default_rng(3)
    items = []
    for k in range(300):
        ring = np.round(rng.uniform(0, 4, (int(rng.integers(3, 8)), 2)), 1).tolist()
        if k % 5 == 0:
            ring = ring + ring[:1]                      # closed
        if k % 7 == 0:
            ring.insert(1, list(ring[1]))               # a repeated point
        if k % 11 == 0:
            ring = [[0, 0], [1, 1], [2, 2], [3, 3]]     # collinear
        items.append((k, [tuple(float(v) for v in p) for p in ring]))
    assert 30 < _refused_as_one_by_one(items) < 270


def test_slivers_near_the_area_noise_are_judged_at_once_as_one_by_one():
    # Thin triangles and quadrilaterals whose areas run from below to above the noise
    # (1e-12 * extent**2): the quick test computes the hull's area only near it.
    items = []
    for k, height in enumerate(np.geomspace(2e-13, 1e-10, 40)):
        items.append((k, [(0.0, 0.0), (1.0, 0.0), (0.5, float(height))]))
        items.append((100 + k, [(0.0, 0.0), (1.0, 0.0), (1.0, float(height)),
                                (0.0, float(height) / 3)]))
    assert 10 < _refused_as_one_by_one(items) < 70


def test_obstacles_made_at_once_warn_of_nothing_for_a_polygon_that_is_not_simple():
    """The validity test without shapely's warnings guard: GEOS still says nothing."""
    import warnings
    bowtie = [(0.0, 0.0), (2.0, 2.0), (2.0, 0.0), (0.0, 2.0)]
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        made = try_make_obstacles([(1, bowtie), (2, [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0)])])
    assert made[0] is None and made[1] is not None and made[1].id == 2


def test_the_area_noise_of_a_few_bounds_is_the_numpy_forms(monkeypatch):
    """The Python floats' form (a few polygons) against the numpy form, bit for bit."""
    from cfs_planner.core import scene as scene_mod
    rng = np.random.default_rng(5)
    lo = rng.normal(size=(20, 2)) * 10.0 ** rng.integers(-3, 4, (20, 1))
    size = rng.uniform(0, 3, (20, 2)) * 10.0 ** rng.integers(-6, 4, (20, 1))
    lo[:3], size[:3] = 0.0, [[1e-160, 0.0], [0.0, 3e-155], [1e-300, 2e-300]]  # tiny ones
    size[3] = 0.0                                   # a point: the floor 1e-300
    size[4, 0] = size[4, 1]                         # a square: both the larger
    bounds = np.hstack([lo, lo + size])
    width, height = bounds[:, 2] - bounds[:, 0], bounds[:, 3] - bounds[:, 1]
    assert (width > height).sum() > 3 and (height > width).sum() > 3
    few = scene_mod._area_noise(bounds)
    monkeypatch.setattr(scene_mod, 'FEW_BOUNDS', -1)
    general = scene_mod._area_noise(bounds)
    assert few.dtype == general.dtype and few.tobytes() == general.tobytes()
    with_nan = bounds.copy()
    with_nan[7] = np.nan                            # an empty polygon's bounds
    monkeypatch.undo()
    assert np.isnan(scene_mod._area_noise(with_nan)[7])
    assert scene_mod._area_noise(with_nan)[:7].tobytes() == general[:7].tobytes()
