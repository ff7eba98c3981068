"""
Reliability of the planning core: degenerate scenes, odd obstacles, bad options, faults.

Every ok path is checked here independently of the planner's own checker (plain shapely
on the original vertices), and every failure must be a status with an empty path: never
an exception other than the documented SceneError / ValueError for bad input.
"""
import math
import pathlib

from cfs_planner.core import planner, qp
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.planner import plan, Planner
from cfs_planner.core.result import Status
from cfs_planner.core.scene import Bounds, make_obstacle, Scene, SceneError
from cfs_planner.core.scene_file import load_scene
from hypothesis import event, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
import shapely

BOUNDS = Bounds(0.0, 0.0, 10.0, 6.0)
SEED_FILE = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'scenes' / 'seed.yaml'


def square(cx, cy, half):
    """Return the corners (CCW) of an axis-aligned square."""
    return [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
            (cx - half, cy + half)]


def region(points):
    """Return the region of raw vertices, made valid by shapely alone (not make_obstacle)."""
    geom = shapely.make_valid(shapely.Polygon(points))
    parts = [g for g in shapely.get_parts(geom) if g.geom_type == 'Polygon' and g.area > 0]
    return shapely.union_all(parts)


def collision(path, regions, bounds=BOUNDS, radius=0.0):
    """Return why ``path`` is not free of ``regions`` (shapely only), or None."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) < 2:
        return f'not a path: shape {path.shape}'
    if not np.all(np.isfinite(path)):
        return 'non-finite point'
    lo = np.array([bounds.min_x, bounds.min_y]) + radius - 1e-9
    hi = np.array([bounds.max_x, bounds.max_y]) - radius + 1e-9
    if np.any(path < lo) or np.any(path > hi):
        return 'a point leaves the bounds'
    for i in range(len(path) - 1):
        seg = (shapely.Point(path[i]) if np.array_equal(path[i], path[i + 1])
               else shapely.LineString(path[i:i + 2]))
        for k, reg in enumerate(regions):
            if radius > 0:
                if seg.distance(reg) < radius - 1e-9:
                    return f'segment {i} comes within the radius of region {k}'
            elif shapely.relate_pattern(seg, reg, 'T********'):
                return f'segment {i} enters region {k}'
    return None


def assert_ok_and_free(result, scene, regions=None):
    assert result.status is Status.OK, result.reason
    regions = regions if regions is not None else [ob.polygon for ob in scene.obstacles]
    np.testing.assert_allclose(result.path[0], scene.start)
    np.testing.assert_allclose(result.path[-1], scene.goal)
    problem = collision(result.path, regions, scene.bounds, scene.robot_radius)
    assert problem is None, problem


def assert_failed(result, status):
    assert result.status is status, result.reason
    assert not result.ok and result.path.shape == (0, 2)
    assert result.reason


# ---- odd but valid obstacles ---------------------------------------------------------


def test_repeated_and_collinear_vertices_describe_the_same_wall():
    # A wall across the straight line, its ring full of repeated and collinear points.
    ring = [(4, 1), (4, 1), (4.5, 1), (5, 1), (5, 1), (5, 2), (5, 3), (5, 5), (5, 5),
            (4.5, 5), (4, 5), (4, 3), (4, 2), (4, 1)]
    ob = make_obstacle(1, ring)
    assert ob.polygon.area == pytest.approx(4.0)
    for model in ('polygon', 'circle'):
        scene = Scene(BOUNDS, (1, 3), (9, 3), (ob,))
        result = plan(scene, PlannerConfig(obstacle_model=model, num_waypoints=30))
        assert_ok_and_free(result, scene, [shapely.box(4, 1, 5, 5)])


@pytest.mark.parametrize('model', ['polygon', 'circle'])
def test_an_obstacle_with_two_thousand_vertices(model):
    t = np.linspace(0.0, 2.0 * math.pi, 2000, endpoint=False)
    r = 1.5 * (1.0 + 0.3 * np.sin(7 * t))             # a non-convex flower
    ring = np.c_[5.0 + r * np.cos(t), 3.0 + r * np.sin(t)]
    scene = Scene(BOUNDS, (0.2, 3.0), (9.8, 3.0), (make_obstacle(1, ring),))
    result = plan(scene, PlannerConfig(obstacle_model=model))
    assert_ok_and_free(result, scene, [shapely.Polygon(ring)])


def test_an_obstacle_entirely_outside_the_bounds_changes_nothing():
    inside = make_obstacle(1, square(5, 3, 1))
    outside = make_obstacle(2, square(30, -20, 2))
    across = make_obstacle(3, [(8, -5), (9, -5), (9, 0.5), (8, 0.5)])   # partly outside
    scene = Scene(BOUNDS, (1, 1), (9, 5), (inside, outside, across))
    result = plan(scene)
    assert_ok_and_free(result, scene)
    alone = plan(scene.replace(obstacles=(inside, across)))
    assert result.length == pytest.approx(alone.length, rel=1e-6)


@pytest.mark.parametrize('where, status', [
    ('start', Status.START_IN_COLLISION),
    ('goal', Status.GOAL_IN_COLLISION),
    ('everything', Status.START_IN_COLLISION),
])
def test_an_obstacle_covering_the_start_the_goal_or_the_whole_area(where, status):
    cover = {'start': square(1, 1, 0.5), 'goal': square(9, 5, 0.5),
             'everything': [(-1, -1), (11, -1), (11, 7), (-1, 7)]}[where]
    scene = Scene(BOUNDS, (1, 1), (9, 5), (make_obstacle(41, cover),))
    for model in ('polygon', 'circle'):
        for init in ('global', 'straight'):
            result = plan(scene, PlannerConfig(obstacle_model=model, initialization=init))
            assert_failed(result, status)
            assert 'obstacle 41' in result.reason


def test_a_repaired_bow_tie_blocks_with_both_lobes():
    # Two triangles meeting at (5, 3): the straight line y = 3 passes through the crossing.
    bow = [(4, 1), (6, 5), (6, 1), (4, 5)]
    ob = make_obstacle(9, bow, repair=True)
    assert ob.repaired
    scene = Scene(BOUNDS, (1, 3), (9, 3), (ob,))
    expected = region(bow)
    assert expected.area == pytest.approx(ob.polygon.area)
    for model in ('polygon', 'circle'):
        result = plan(scene, PlannerConfig(obstacle_model=model))
        assert_ok_and_free(result, scene, [expected])


def test_touching_the_start_and_goal_is_allowed_for_a_point_robot():
    a = make_obstacle(1, [(1, 1), (2, 1), (2, 2), (1, 2)])   # the start is its corner
    b = make_obstacle(2, [(8, 3), (9, 3), (9, 5), (8, 5)])   # the goal is on its edge
    scene = Scene(BOUNDS, (1, 1), (9, 4), (a, b))
    assert_ok_and_free(plan(scene), scene)
    # with a radius the same scene is refused with the right status
    assert_failed(plan(scene.replace(robot_radius=0.1)), Status.START_IN_COLLISION)


def test_replanning_from_any_point_of_a_plan_finds_a_path():
    # A robot that follows a plan hugs obstacles at about the safety margin; a replan
    # from where it stands (without the warm start, as when a new obstacle blocks the
    # rest of the plan) must still find its way.
    scene = load_scene(SEED_FILE)
    first = plan(scene)
    assert first.ok
    for k in range(1, len(first.path) - 1):
        here = scene.replace(start=tuple(first.path[k]))
        assert_ok_and_free(plan(here), here)
    disc = scene.replace(robot_radius=0.2, start=(0.2, 0.2), goal=(9.8, 0.2))
    first = plan(disc)
    assert first.ok, first.reason
    for k in range(1, len(first.path) - 1, 4):
        here = disc.replace(start=tuple(first.path[k]))
        assert_ok_and_free(plan(here), here)


# ---- poses ----------------------------------------------------------------------------


def test_goal_equal_to_start_is_a_path_that_stays_put():
    scene = Scene(BOUNDS, (2, 2), (2, 2), (make_obstacle(1, square(5, 3, 1)),))
    for init in ('global', 'straight'):
        result = plan(scene, PlannerConfig(initialization=init))
        assert_ok_and_free(result, scene)
        assert np.allclose(result.path, (2, 2)) and result.length == pytest.approx(0.0)
    inside = scene.replace(start=(5, 3), goal=(5, 3))
    assert_failed(plan(inside), Status.START_IN_COLLISION)


@pytest.mark.parametrize('point', [(math.nan, 1.0), (1.0, math.inf), (-math.inf, 0.0),
                                   (1e300, 0.0), (11.0, 3.0), (5.0, -1e-9)])
def test_bad_start_or_goal_is_refused_naming_it(point):
    for what in ('start', 'goal'):
        poses = {'start': (1.0, 1.0), 'goal': (9.0, 5.0), what: point}
        with pytest.raises(SceneError, match=f'^{what}: '):
            Scene(BOUNDS, poses['start'], poses['goal'])


def test_a_robot_larger_than_the_area_is_a_status_not_a_crash():
    scene = Scene(BOUNDS, (5, 3), (6, 3), robot_radius=3.5)
    assert_failed(plan(scene), Status.START_IN_COLLISION)
    assert 'robot radius' in plan(scene).reason


def test_coordinates_near_the_supported_limit_plan_free():
    big = Bounds(-1e6, -1e6, 1e6, 1e6)
    ob = make_obstacle(1, square(0.0, 0.0, 1e5))
    scene = Scene(big, (-9e5, 1.0), (9e5, -1.0), (ob,))
    for init in ('global', 'straight'):
        assert_ok_and_free(plan(scene, PlannerConfig(initialization=init)), scene)


# ---- options ------------------------------------------------------------------------


@pytest.mark.parametrize('field, value', [
    ('num_waypoints', 0), ('num_waypoints', 10001), ('num_waypoints', 2.5),
    ('num_waypoints', True), ('weight_length', 0.0), ('weight_length', -1.0),
    ('weight_reference', math.nan), ('weight_smoothness', -0.5), ('weight_smoothness', math.inf),
    ('obstacle_model', 'squares'), ('initialization', None), ('max_iterations', 0),
    ('max_iterations', 10001), ('tolerance', -1e-3), ('tolerance', math.nan),
    ('time_budget', 0.0), ('time_budget', -1.0), ('time_budget', math.inf),
    ('safety_margin', -1e-3), ('circle_max_edge', 0.0), ('weight_length', '1'),
])
def test_out_of_range_options_are_refused_naming_the_field(field, value):
    config = PlannerConfig(**{field: value})
    with pytest.raises(ValueError, match=f'^{field}: '):
        config.validate()
    scene = Scene(BOUNDS, (1, 1), (9, 5))
    with pytest.raises(ValueError, match=f'^{field}: '):
        plan(scene, config)


@pytest.mark.parametrize('field', ['weight_length', 'weight_reference', 'weight_smoothness'])
def test_absurd_but_accepted_weights_give_a_status_not_a_crash(field):
    """A weight of 1e300 overflows the QP: SOLVER_FAILED at once, never a crash or a path."""
    scene = Scene(BOUNDS, (1, 3), (9, 3), (make_obstacle(1, square(5, 3, 1)),))
    result = plan(scene, PlannerConfig(**{field: 1e300}))
    assert_failed(result, Status.SOLVER_FAILED)
    assert result.iterations == 1
    assert 'QP solver failed at iteration 1' in result.reason and 'OSQP status' in result.reason
    # A large but sane weight plans.
    assert_ok_and_free(plan(scene, PlannerConfig(**{field: 1e6})), scene)


# ---- faults -------------------------------------------------------------------------


@pytest.fixture
def blocked():
    """Return a scene whose straight line crosses a wall (the wall's region too)."""
    ob = make_obstacle(1, [(4, 0.5), (6, 0.5), (6, 5), (4, 5)])
    return Scene(BOUNDS, (1, 3), (9, 3), (ob,)), [shapely.box(4, 0.5, 6, 5)]


@pytest.fixture
def fresh_pool():
    """Keep QP problems touched by an injected fault out of the shared pool."""
    qp.POOL.clear()
    yield
    qp.POOL.clear()


@pytest.mark.parametrize('init', ['global', 'straight'])
def test_the_solver_hitting_its_iteration_limit_never_gives_an_unchecked_path(
        blocked, init, fresh_pool):
    scene, regions = blocked
    result = Planner(PlannerConfig(initialization=init), qp_settings={'max_iter': 1}) \
        .plan(scene)
    if result.ok:   # only a path that passed the exact check: here the global initial one
        assert init == 'global' and not result.converged
        assert_ok_and_free(result, scene, regions)
    else:           # the straight line crosses the wall: nothing safe to return
        assert result.status in (Status.SOLVER_FAILED, Status.NOT_CONVERGED), result.reason
        assert result.path.shape == (0, 2) and result.reason


def test_the_solver_raising_is_solver_failed_not_an_exception(
        blocked, monkeypatch, fresh_pool):
    scene, _ = blocked

    def raising(self, *args, **kwargs):
        raise ValueError('workspace allocation failed')
    monkeypatch.setattr(qp.osqp.OSQP, 'solve', raising)
    result = plan(scene)
    assert_failed(result, Status.SOLVER_FAILED)
    assert 'workspace allocation failed' in result.reason
    monkeypatch.undo()
    qp.POOL.clear()
    assert plan(scene).ok, 'the planner works again once the solver does'


def test_a_solver_claiming_success_with_nan_never_gives_a_nan_path(
        blocked, monkeypatch, fresh_pool):
    scene, regions = blocked

    def nan_but_ok(self, ref, halfplanes, delta, *args, **kwargs):
        return qp.QPSolution(np.full((self.n, 2), np.nan), 'solved', True, 0.0, 1)
    monkeypatch.setattr(qp.PathQP, 'solve', nan_but_ok)
    for init in ('global', 'straight'):
        result = plan(scene, PlannerConfig(initialization=init, max_iterations=4))
        if result.ok:
            assert_ok_and_free(result, scene, regions)
        else:
            assert result.path.shape == (0, 2) and result.reason


class _Clock:
    """A fake perf_counter: time passes only when the (fake) solver works."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


def test_time_budget_out_mid_loop_never_returns_the_unchecked_iterate(blocked, monkeypatch,
                                                                      fresh_pool):
    scene, regions = blocked
    clock = _Clock()
    monkeypatch.setattr(planner.time, 'perf_counter', clock)
    seen = []

    def slow_liar(self, ref, halfplanes, delta, *args, **kwargs):
        # Each solve takes one (fake) second and "solves" with the line through the wall.
        clock.now += 1.0
        t = np.arange(1, self.n + 1)[:, None] / (self.n + 1)
        x = self.start + t * (self.goal - self.start)
        seen.append(x.copy())
        return qp.QPSolution(x, 'solved', True, 0.0, 1)
    monkeypatch.setattr(qp.PathQP, 'solve', slow_liar)
    result = plan(scene, PlannerConfig(time_budget=2.5, max_iterations=50))
    assert 2 <= len(seen) <= 4, 'the budget stopped the loop after about 2.5 s'
    assert 'time budget' in result.reason
    if result.ok:
        assert_ok_and_free(result, scene, regions)
        assert not result.converged
        assert not any(np.allclose(result.path[1:-1], x) for x in seen)
    else:
        assert_failed(result, Status.NOT_CONVERGED)


def test_a_time_budget_spent_before_the_first_iteration(blocked, monkeypatch, fresh_pool):
    scene, regions = blocked
    clock = _Clock()
    monkeypatch.setattr(planner.time, 'perf_counter', clock)
    real_init = planner.Planner._initial_path

    def slow_init(self, *args, **kwargs):
        clock.now += 10.0          # the initial path alone takes longer than the budget
        return real_init(self, *args, **kwargs)
    monkeypatch.setattr(planner.Planner, '_initial_path', slow_init)
    for init in ('global', 'straight'):
        result = plan(scene, PlannerConfig(initialization=init, time_budget=1.0))
        assert 'time budget' in result.reason
        if result.ok:   # the initial path, only because it passes the exact check
            assert_ok_and_free(result, scene, regions)
            assert result.iterations == 0
        else:
            assert_failed(result, Status.NOT_CONVERGED)
    # the straight line crosses the wall: it can never be the answer
    straight = plan(scene, PlannerConfig(initialization='straight', time_budget=1.0))
    assert straight.status is Status.NOT_CONVERGED


# ---- random raw polygons --------------------------------------------------------------

_coordinate = st.one_of(
    st.floats(-1.0, 11.0, allow_nan=False),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e6, 0.0, 5.0]),
)


@st.composite
def raw_rings(draw):
    """
    Return raw vertices: mostly a star-shaped ring, now and then with noise or pure noise.

    The star (4 to 9 vertices at sorted angles around a centre, no angular gap beyond 0.8
    pi, random radii) is a simple polygon between the start and the goal that leaves both
    free; the noise repeats or adds collinear vertices (still valid), reverses the ring,
    swaps two neighbours (often not simple), goes back to the last vertex after closing (a
    spike: not simple, a SceneError unless repaired) or puts a NaN in (always a SceneError).
    One draw
    in twenty is pure noise: up to 8 raw coordinates, with NaN, infinities and huge values.
    """
    # sampled_from, not integers: hypothesis favours constants it finds in the loaded modules'
    # source (0 among them) for integers, which would make pure noise far more frequent.
    if draw(st.sampled_from(['star'] * 19 + ['noise'])) == 'noise':
        return 'noise', draw(st.lists(st.tuples(_coordinate, _coordinate), max_size=8))
    n = draw(st.integers(4, 9))
    gaps = np.array(draw(st.lists(st.floats(0.5, 1.0), min_size=n, max_size=n)))
    angles = np.cumsum(gaps) / gaps.sum() * 2.0 * math.pi + draw(st.floats(0.0, 1.0))
    radii = np.array(draw(st.lists(st.floats(0.1, 1.5), min_size=n, max_size=n)))
    cx, cy = draw(st.floats(3.0, 7.0)), draw(st.floats(1.5, 4.5))
    pts = [(float(x), float(y)) for x, y in
           zip(cx + radii * np.cos(angles), cy + radii * np.sin(angles))]
    if draw(st.booleans()):
        pts.reverse()
    noise = draw(st.sampled_from(['none'] * 6 + ['repeat', 'collinear', 'swap', 'spike',
                                                 'nan']))
    k = draw(st.integers(0, n - 1))
    if noise == 'repeat':
        pts.insert(k, pts[k])
    elif noise == 'collinear':
        a, b = np.array(pts[k]), np.array(pts[(k + 1) % n])
        pts.insert(k + 1, tuple((a + 0.5 * (b - a)).tolist()))
    elif noise == 'swap':
        pts[k], pts[(k + 1) % n] = pts[(k + 1) % n], pts[k]
    elif noise == 'spike':
        pts = pts + [pts[0], pts[-1]]
    elif noise == 'nan':
        pts[k] = (math.nan, pts[k][1])
    return noise, pts


# What the property test below saw, for the test after it: it must have planned mostly.
RAW_RING_OUTCOMES = {'examples': 0, 'planned': 0, 'scene_error': 0, 'not_ok': 0}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(raw_rings(), st.booleans())
def test_raw_vertices_are_an_obstacle_or_a_scene_error_and_ok_paths_avoid_them(ring, repair):
    noise, points = ring
    RAW_RING_OUTCOMES['examples'] += 1
    try:
        ob = make_obstacle(5, points, repair=repair)
    except SceneError as err:
        assert str(err).startswith('obstacle 5'), str(err)
        # Only noise, a NaN or a ring that may not be simple (unrepaired) may be refused.
        assert noise in ('noise', 'nan') or (noise in ('swap', 'spike') and not repair), \
            f'{noise}: {err}'
        RAW_RING_OUTCOMES['scene_error'] += 1
        event('scene error')
        return
    assert noise != 'nan' and (repair or noise != 'spike'), noise
    assert ob.polygon.is_valid and ob.polygon.area > 0
    assert np.all(np.abs(shapely.get_coordinates(ob.polygon)) <= 1e6)
    scene = Scene(BOUNDS, (0.0, 0.0), (10.0, 6.0), (ob,))
    result = plan(scene, PlannerConfig(num_waypoints=15, max_iterations=15))
    if result.ok:
        assert_ok_and_free(result, scene, [region(points)])
        RAW_RING_OUTCOMES['planned'] += 1
        event('planned and checked')
    else:
        assert result.path.shape == (0, 2) and result.reason
        RAW_RING_OUTCOMES['not_ok'] += 1
        event(f'not ok: {result.status.value}')


def test_the_raw_vertex_property_test_really_planned_most_examples():
    """Its examples must mostly reach a plan checked by shapely (not only SceneErrors)."""
    seen = RAW_RING_OUTCOMES
    if seen['examples'] == 0:
        pytest.skip('the property test above did not run in this session')
    assert seen['planned'] >= 0.6 * seen['examples'], seen
