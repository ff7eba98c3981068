"""plan(): statuses, the seed scene in both models, traps, warm starts, limits, failures."""
import math
import pathlib

from cfs_planner.core import planner, qp
from cfs_planner.core.cfs_loop import CfsLoop
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.core.planner import plan
from cfs_planner.core.result import Status
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.scene_file import load_scene
from cfs_planner.core.warm_start import trim_warm_start
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
import shapely

SCENES = pathlib.Path(__file__).resolve().parents[2] / 'config' / 'scenes'
# The seed scene's shortest path: over obstacle 1's top edge, then down past obstacle 4.
SEED_OPTIMUM = 5.0 + 1.0 + math.sqrt(20.0) + math.sqrt(8.0)


def assert_collision_free(scene, path):
    """Check a path independently: bounds shrunk by the radius, every segment vs polygons."""
    path = np.asarray(path)
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2
    assert np.all(np.isfinite(path))
    np.testing.assert_allclose(path[0], scene.start, atol=1e-12)
    np.testing.assert_allclose(path[-1], scene.goal, atol=1e-12)
    r, b, tol = scene.robot_radius, scene.bounds, 1e-9
    assert np.all(path[:, 0] >= b.min_x + r - tol) and np.all(path[:, 0] <= b.max_x - r + tol)
    assert np.all(path[:, 1] >= b.min_y + r - tol) and np.all(path[:, 1] <= b.max_y - r + tol)
    for i in range(len(path) - 1):
        if np.allclose(path[i], path[i + 1]):
            seg = shapely.Point(path[i])
        else:
            seg = shapely.LineString(path[i:i + 2])
        for ob in scene.obstacles:
            d = seg.distance(ob.polygon)
            if r > 0:
                assert d >= r - tol, f'segment {i} within {d} of obstacle {ob.id}'
            else:
                # A point robot may touch, never enter: no interior-interior intersection.
                assert not shapely.relate_pattern(seg, ob.polygon, 'T********'), \
                    f'segment {i} enters obstacle {ob.id}'


def box(i, x0, y0, x1, y1):
    return make_obstacle(i, [[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


@pytest.fixture(scope='module')
def seed():
    return load_scene(SCENES / 'seed.yaml')


def test_seed_scene_polygon_model(seed):
    result = plan(seed)
    assert result.status is Status.OK, result.reason
    assert result.path.shape == (52, 2)
    assert_collision_free(seed, result.path)
    assert result.length == pytest.approx(
        np.sum(np.linalg.norm(np.diff(result.path, axis=0), axis=1)))
    assert SEED_OPTIMUM - 1e-6 <= result.length <= 1.01 * SEED_OPTIMUM
    assert result.converged and result.iterations == len(result.costs) >= 1
    assert result.time_s > 0 and result.initial_path is not None
    assert result.reason.startswith('Planned from the global search in ')
    assert result.reason.endswith(' iterations: the cost stopped decreasing.')


def test_seed_scene_circle_model(seed):
    result = plan(seed, PlannerConfig(obstacle_model='circle'))
    assert result.status is Status.OK, result.reason
    assert_collision_free(seed, result.path)     # against the original polygons
    # Circles cover more than the polygons: never shorter than the true optimum.
    assert result.length >= SEED_OPTIMUM - 1e-6
    assert result.length <= 1.2 * SEED_OPTIMUM


def test_seed_scene_straight_initialisation(seed):
    result = plan(seed, PlannerConfig(initialization='straight'))
    assert result.status is Status.OK, result.reason
    assert_collision_free(seed, result.path)
    assert 'straight' in result.reason


@pytest.mark.parametrize('n', [10, 50])
def test_seed_faithful_configuration_converges_like_the_seed(seed, n):
    """Circles and the straight line (the seed's own method), at its 10 waypoints and 50."""
    qp.POOL.clear()
    result = plan(seed, PlannerConfig(obstacle_model='circle', initialization='straight',
                                      objective='squared', num_waypoints=n))
    assert result.status is Status.OK, result.reason
    assert_collision_free(seed, result.path)
    assert result.path.shape == (n + 2, 2)
    assert result.length < 1.15 * SEED_OPTIMUM
    if n == 50:  # the seed's point-wise sets already give a free path
        assert result.iterations <= 15 and result.converged
        assert result.reason.endswith(
            'the cost stopped decreasing (point-wise sets, as in the seed).')


@pytest.mark.parametrize('name, model, status, converged', [
    ('dense_field', 'circle', Status.NOT_CONVERGED, False),
    ('nonconvex', 'circle', Status.NOT_CONVERGED, False),
    ('maze', 'polygon', Status.OK, True)])
def test_a_trapped_straight_line_is_not_converged_never_solver_failed(
        name, model, status, converged):
    """Slacks on every violated point: the QP stays feasible, whatever the half-planes."""
    qp.POOL.clear()
    scene = load_scene(SCENES / f'{name}.yaml')
    result = plan(scene, PlannerConfig(obstacle_model=model, initialization='straight',
                                       max_iterations=15))
    assert result.status is status, result.reason
    assert result.converged is converged, result.reason
    if result.ok:
        assert_collision_free(scene, result.path)
        assert (result.iterations < 15) is converged
    else:   # the circle model's 15 iterations end inside an obstacle: refused, no path
        assert result.path.shape == (0, 2) and result.iterations == 15
        assert 'the last iterate fails the exact check: segment ' in result.reason
        assert 'iteration limit (15)' in result.reason and 'exact check' in result.reason


def test_primal_infeasible_inaccurate_is_retried_with_every_point_soft(seed, monkeypatch):
    calls = []
    real = qp.PathQP.solve

    def solve(self, ref, hp, delta, soft_above=0.0):
        calls.append(soft_above)
        if len(calls) == 1:
            return qp.QPSolution(np.full((self.n, 2), np.nan), 'primal infeasible inaccurate',
                                 False, float('nan'), 100)
        return real(self, ref, hp, delta, soft_above)

    monkeypatch.setattr(qp.PathQP, 'solve', solve)
    result = plan(seed, PlannerConfig(initialization='straight'))
    assert result.status is Status.OK, result.reason
    assert calls[1] == -np.inf and all(c == 0.0 for c in calls[2:])


@pytest.mark.parametrize('name', ['dense_field', 'thin_walls'])
def test_few_waypoints_from_the_global_search_converge_quickly(name):
    """A path resting on its half-planes (QP tolerance) must not be re-aimed as violating."""
    scene = load_scene(SCENES / f'{name}.yaml')
    result = plan(scene, PlannerConfig(num_waypoints=10))
    assert result.status is Status.OK, result.reason
    assert result.converged and result.iterations <= 15, result.reason
    assert_collision_free(scene, result.path)


def test_the_length_objective_finds_the_shortest_way_around_a_box():
    # Around the box [4, 6] x [-1, 1] from (0, 0) to (10, 0), a point robot's shortest
    # path touches the corners (4, 1) and (6, 1): 2 * sqrt(17) + 2. The seed's squared
    # lengths even out the spacing of 50 points and so cut those corners wide.
    scene = Scene(Bounds(-1, -3, 11, 3), (0, 0), (10, 0), (box(1, 4, -1, 6, 1),))
    optimum = 2.0 * math.sqrt(17.0) + 2.0
    shortest = plan(scene, PlannerConfig(objective='length'))
    seeds = plan(scene, PlannerConfig(objective='squared'))
    for result in (shortest, seeds):
        assert result.status is Status.OK, result.reason
        assert_collision_free(scene, result.path)
    assert shortest.length <= optimum * (1 + 1e-4)
    assert seeds.length > shortest.length


def test_disc_robot_keeps_its_radius():
    scene = load_scene(SCENES / 'disc_robot.yaml')
    assert scene.robot_radius > 0
    result = plan(scene)
    assert result.status is Status.OK, result.reason
    assert_collision_free(scene, result.path)


def test_u_trap_global_succeeds_where_straight_fails():
    # Deep in the U (from the shipped start, 4.5 m, the seed's point-wise phase now
    # finds the opening: 11.25 m against 11.08 m from the global search).
    scene = load_scene(SCENES / 'u_trap.yaml').replace(start=(5.5, 4.0))
    good = plan(scene)
    assert good.status is Status.OK, good.reason
    assert_collision_free(scene, good.path)
    # The straight line stays caught in the U: not converged at the iteration limit, no path.
    bad = plan(scene, PlannerConfig(initialization='straight'))
    assert bad.status is Status.NOT_CONVERGED, bad.reason
    assert bad.path.shape == (0, 2) and not bad.ok
    assert 'iteration limit' in bad.reason and 'exact check' in bad.reason


def test_start_inside_an_obstacle(seed):
    scene = seed.replace(start=(3.5, 2.0))
    result = plan(scene)
    assert result.status is Status.START_IN_COLLISION
    assert 'obstacle 1' in result.reason and 'start' in result.reason.lower()
    assert result.path.shape == (0, 2) and not result.ok


def test_goal_inside_an_obstacle(seed):
    result = plan(seed.replace(goal=(7.5, 1.5)))
    assert result.status is Status.GOAL_IN_COLLISION
    assert 'obstacle 4' in result.reason and result.path.shape == (0, 2)


def test_start_within_the_radius_of_an_obstacle(seed):
    result = plan(seed.replace(start=(1.9, 0.5), robot_radius=0.3))
    assert result.status is Status.START_IN_COLLISION
    assert 'obstacle 1' in result.reason


def test_start_wedged_in_a_corner_still_plans(seed):
    # Free for a point robot but within the search margin of obstacle 1 and the ground.
    scene = seed.replace(start=(1.9995, 0.0))
    result = plan(scene)
    assert result.status is Status.OK, result.reason
    assert_collision_free(scene, result.path)


@pytest.mark.parametrize('radius, gap', [(0.0, 0.0), (0.0, 1e-5), (0.0, 5e-4), (0.0, 2e-3),
                                         (0.3, 1e-4)])
def test_replan_from_a_pose_hugging_a_wall_uses_the_global_search(radius, gap):
    wall = box(1, 4.5, 1, 5.5, 5)
    scene = Scene(Bounds(0, 0, 10, 6), (4.5 - radius - gap, 3), (9, 1), (wall,),
                  robot_radius=radius)
    result = plan(scene)
    assert result.status is Status.OK, result.reason
    assert result.reason.startswith('Planned from the global search'), result.reason
    assert result.iterations <= 12
    assert_collision_free(scene, result.path)


@pytest.mark.parametrize('radius, gap', [(0.0, 0.0), (0.0, 5e-4), (0.2, 1e-5), (0.2, 2e-3)])
def test_start_or_goal_hugging_a_box_inside_a_u_trap(radius, gap):
    """The straight line is trapped here, so only the global search can find the way."""
    trap = load_scene(SCENES / 'u_trap.yaml')
    trap = trap.replace(obstacles=trap.obstacles + (box(3, 4, 3.5, 5, 4.5),),
                        robot_radius=radius)
    near = (5 + radius + gap, 4.0)
    for scene in (trap.replace(start=near), trap.replace(start=(11, 4), goal=near)):
        result = plan(scene)
        assert result.status is Status.OK, result.reason
        assert result.reason.startswith('Planned from the global search'), result.reason
        assert_collision_free(scene, result.path)
        assert result.path[:, 0].min() < 3.0  # out through the opening of the U


def test_first_segment_half_planes_are_relaxed_to_what_the_start_allows():
    wall = box(1, 4.5, 1, 5.5, 5)
    scene = Scene(Bounds(0, 0, 10, 6), (4.5 - 2e-4, 3), (9, 1), (wall,))
    config = PlannerConfig(num_waypoints=10)
    p = planner.Planner(config)
    checker = planner.CollisionChecker(scene)
    model = planner.build_obstacle_model(scene, config)
    init, _ = p._initial_path(scene, model, checker, None)
    loop = CfsLoop(scene, config, model, checker, init, 'global search', None, None)
    qp_ = qp.PathQP(init[0], init[-1], 10, 1.0, 0.01, 0.0, loop.lower, loop.upper)
    hp, _ = loop._halfplanes(qp_, init, np.full(10, loop.delta))
    first = hp.segment == 0
    assert first.any()
    along = np.einsum('kd,kd->k', hp.normal[first], np.broadcast_to(init[0], (first.sum(), 2)))
    # The start is 2e-4 from the wall: its neighbour need not be farther than that ...
    assert np.all(hp.offset[first] <= along + 1e-12)
    # ... but never closer than the start, and other segments keep the full margin.
    assert np.all(hp.offset[first] >= along - 1e-12)
    assert np.all(hp.violation(init)[~first] == 0.0)


def test_enclosed_goal_has_no_path():
    walls = [box(1, 6, 1, 9, 1.5), box(2, 6, 4.5, 9, 5), box(3, 6, 1, 6.5, 5),
             box(4, 8.5, 1, 9, 5)]
    scene = Scene(Bounds(0, 0, 10, 6), (1, 3), (7.5, 3), tuple(walls))
    result = plan(scene)
    assert result.status is Status.NO_PATH
    assert result.path.shape == (0, 2)
    # Provably so: no straight-line attempt after the search.
    assert result.reason.endswith('(obstacles grown by the robot radius cut them apart).')


def _wall_with_a_gap(gap, goal_y=3.0):
    lo = box(1, 4, 0, 5, 3 - gap / 2)
    hi = box(2, 4, 3 + gap / 2, 5, 6)
    return Scene(Bounds(0, 0, 10, 6), (1.0, 3.0), (9.0, goal_y), (lo, hi), robot_radius=0.2)


def test_a_gap_just_wider_than_the_robot_is_found_by_the_straight_fallback():
    # 0.404 for a robot of width 0.4: the search (radius + 0.003 each side) finds no way,
    # the straight initialisation's loop through the gap does. The goal is off the gap's
    # axis, so the straight line itself is not free (2.3 cm too close to a wall).
    scene = _wall_with_a_gap(0.404, goal_y=3.05)
    assert not CollisionChecker(scene).path_is_free([scene.start, scene.goal])
    result = plan(scene)
    assert result.status is Status.OK, result.reason
    assert_collision_free(scene, result.path)
    assert result.reason.startswith('Planned from the straight line')
    assert result.reason.endswith('The global search found no path with its extra '
                                  'clearance; the straight initialisation did.')
    # 0.399: the grown walls meet, provably no path.
    result = plan(_wall_with_a_gap(0.399))
    assert result.status is Status.NO_PATH and result.path.shape == (0, 2)
    assert result.reason.endswith('(obstacles grown by the robot radius cut them apart).')


def test_injected_solver_failure_gives_solver_failed(seed, monkeypatch):
    def failing(self, ref, halfplanes, delta, soft_above=0.0):
        return qp.QPSolution(np.full((self.n, 2), np.nan), 'numerical error', False,
                             float('nan'), 7)
    monkeypatch.setattr(qp.PathQP, 'solve', failing)
    result = plan(seed)
    assert result.status is Status.SOLVER_FAILED
    assert result.path.shape == (0, 2) and not result.ok
    assert 'numerical error' in result.reason


def test_non_finite_osqp_solution_is_a_solver_failure(seed, monkeypatch):
    real_solve = qp.osqp.OSQP.solve

    def poisoned(self, *args, **kwargs):
        res = real_solve(self, *args, **kwargs)
        res.x[:] = np.nan          # OSQP says solved, the numbers say otherwise
        return res
    monkeypatch.setattr(qp.osqp.OSQP, 'solve', poisoned)
    result = plan(seed)
    assert result.status is Status.SOLVER_FAILED and result.path.shape == (0, 2)


def test_a_colliding_qp_solution_is_never_returned_as_ok(seed, monkeypatch):
    # A QP that "solves" with the straight line through obstacle 1.
    def liar(self, ref, halfplanes, delta, soft_above=0.0):
        t = np.arange(1, self.n + 1)[:, None] / (self.n + 1)
        x = self.start + t * (self.goal - self.start) + np.array([0.0, 1.0])
        return qp.QPSolution(x, 'solved', True, 0.0, 1)
    monkeypatch.setattr(qp.PathQP, 'solve', liar)
    result = plan(seed, PlannerConfig(max_iterations=3))
    # The lies collide and stop moving: the loop runs to its limit and falls back on the
    # (collision-free) initial path, iteration 0.
    assert result.status is Status.OK and not result.converged, result.reason
    assert_collision_free(seed, result.path)
    assert 'iteration limit (3)' in result.reason and 'Returned iteration 0' in result.reason
    np.testing.assert_array_equal(result.path, result.initial_path)


def _scripted(monkeypatch, seed, interiors, **config):
    """
    Plan the seed scene with a QP that returns the given interior points, in turn.

    The seed's squared-length cost: the scripted iterates lie on one line, where every
    monotone one has the same length, so only the squared lengths tell them apart.
    """
    config.setdefault('objective', 'squared')
    calls = []

    def solve(self, ref, halfplanes, delta, soft_above=0.0):
        calls.append(1)
        return qp.QPSolution(np.array(interiors[len(calls) - 1]), 'solved', True, 0.0, 1)
    monkeypatch.setattr(qp.PathQP, 'solve', solve)
    return plan(seed, PlannerConfig(num_waypoints=len(interiors[0]), **config))


def _along_the_floor(n, wobble):
    """Interior points on y = 0 (free: it only touches obstacle 1's bottom edge)."""
    t = np.linspace(0.0, 1.0, n + 2)[1:-1]
    x = 10.0 * t + wobble * np.sin(3.0 * np.pi * t)
    return np.c_[x, np.zeros(n)]


def test_after_the_limit_the_cheapest_free_iterate_is_returned(seed, monkeypatch):
    """The last iterate collides: of the others, the lowest cost wins (not the first)."""
    n = 20
    wide, narrow = _along_the_floor(n, 0.3), _along_the_floor(n, 0.1)
    through = np.c_[np.linspace(0.5, 9.5, n), np.full(n, 1.5)]   # across obstacles 1, 3, 4
    result = _scripted(monkeypatch, seed, [wide, narrow, through], max_iterations=3,
                       tolerance=0.0)
    assert result.status is Status.OK and not result.converged, result.reason
    assert result.iterations == 3
    assert 'Returned iteration 2, the best collision-free one' in result.reason
    np.testing.assert_allclose(result.path[1:-1], narrow)
    assert_collision_free(seed, result.path)
    # The same with the cheaper iterate first: still the cheapest, now iteration 1.
    result = _scripted(monkeypatch, seed, [narrow, wide, through], max_iterations=3,
                       tolerance=0.0)
    assert 'Returned iteration 1, the best collision-free one' in result.reason
    np.testing.assert_allclose(result.path[1:-1], narrow)


def test_after_the_limit_a_free_last_iterate_is_returned_as_it_is(seed, monkeypatch):
    n = 20
    result = _scripted(monkeypatch, seed, [_along_the_floor(n, 0.1), _along_the_floor(n, 0.3)],
                       max_iterations=2, tolerance=0.0)
    assert result.status is Status.OK and not result.converged, result.reason
    assert 'Returned iteration' not in result.reason     # the last one, though dearer
    np.testing.assert_allclose(result.path[1:-1], _along_the_floor(n, 0.3))


def test_a_run_that_ends_in_collision_is_not_converged_and_names_the_collision(
        seed, monkeypatch):
    n = 20
    through = np.c_[np.linspace(0.5, 9.5, n), np.full(n, 1.5)]
    # An initial path through the obstacles too, so no iterate is free.
    monkeypatch.setattr(planner.Planner, '_initial_path',
                        lambda self, scene, model, checker, warm: (
                            np.vstack([scene.start, through, scene.goal]), 'global search'))
    result = _scripted(monkeypatch, seed, [through + [0.0, 0.01], through],
                       max_iterations=2, tolerance=0.0)
    assert result.status is Status.NOT_CONVERGED and not result.converged
    assert result.path.shape == (0, 2)
    assert result.reason.endswith('the last iterate fails the exact check: segment 4 '
                                  '([1.92105, 1.5] -> [2.39474, 1.5]) enters obstacle 1.')


def test_iteration_limit_and_tolerance(seed):
    loose = plan(seed, PlannerConfig(tolerance=0.5))
    assert loose.ok and loose.converged and loose.iterations == 1
    capped = plan(seed, PlannerConfig(tolerance=0.0, max_iterations=2))
    assert capped.iterations == 2 and len(capped.costs) == 2
    assert capped.ok and not capped.converged
    assert 'iteration limit' in capped.reason
    assert_collision_free(seed, capped.path)


def test_costs_do_not_increase_from_a_feasible_start(seed):
    result = plan(seed, PlannerConfig(tolerance=1e-9, max_iterations=8))
    costs = np.array(result.costs)
    assert np.all(np.diff(costs) <= 1e-6 * costs[0])


def test_time_budget_returns_the_best_collision_free_iterate(seed):
    result = plan(seed, PlannerConfig(time_budget=1e-9))
    assert 'time budget' in result.reason
    assert result.ok and not result.converged       # the global initial path is free
    assert result.iterations == 0
    assert_collision_free(seed, result.path)


def test_warm_start_reuses_a_valid_previous_plan(seed):
    first = plan(seed)
    assert first.ok
    new_start = tuple(first.path[15])
    moved = seed.replace(start=new_start)
    again = plan(moved, warm_start=first.path)
    assert again.status is Status.OK, again.reason
    assert 'warm start' in again.reason
    np.testing.assert_allclose(again.initial_path[0], new_start)
    assert again.path.shape == (52, 2)
    assert_collision_free(moved, again.path)
    # The part behind the new start is gone: the path is shorter than the first one.
    assert again.length < first.length - 1.0


def test_warm_start_for_another_goal_or_through_a_new_obstacle_is_ignored(seed):
    first = plan(seed)
    other_goal = seed.replace(goal=(10.0, 6.0))
    result = plan(other_goal, warm_start=first.path)
    assert result.ok and 'global' in result.reason
    assert_collision_free(other_goal, result.path)
    blocker = box(9, 3.4, 4.0, 3.6, 4.5)         # sits on the previous path
    blocked = seed.replace(obstacles=seed.obstacles + (blocker,))
    result = plan(blocked, warm_start=first.path)
    assert result.ok and 'global' in result.reason
    assert_collision_free(blocked, result.path)


def test_warm_start_gives_way_when_a_removed_obstacle_opens_a_shorter_route():
    # A wall with gaps above and below; a gate closes the lower (shorter) gap.
    wall = box(1, 4.5, 1.0, 5.5, 5.0)
    gate = box(2, 4.5, 0.0, 5.5, 1.0)
    closed = Scene(Bounds(0, 0, 10, 6), (1.0, 1.0), (9.0, 1.0), (wall, gate))
    first = plan(closed)
    assert first.ok and first.length > 11.0      # over the top of the wall
    opened = closed.replace(obstacles=(wall,))
    again = plan(opened, warm_start=first.path)
    assert again.ok and 'global' in again.reason
    assert again.length == pytest.approx(8.0, rel=1e-3)   # straight along y = 1
    assert_collision_free(opened, again.path)


def test_trim_warm_start():
    prev = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    out = trim_warm_start(prev, (1.4, 0.2), (3.0, 0.0))
    np.testing.assert_allclose(out, [[1.4, 0.2], [2.0, 0.0], [3.0, 0.0]])
    assert trim_warm_start(prev, (1.4, 0.2), (3.0, 1.0)) is None     # another goal
    assert trim_warm_start(np.zeros((1, 2)), (0, 0), (0, 0)) is None
    assert trim_warm_start([[0, 0], [np.nan, 1]], (0, 0), (np.nan, 1)) is None


def test_bad_configuration_names_the_field(seed):
    with pytest.raises(ValueError, match='num_waypoints'):
        plan(seed, PlannerConfig(num_waypoints=0))
    with pytest.raises(ValueError, match='obstacle_model'):
        plan(seed, PlannerConfig(obstacle_model='squares'))


def test_no_obstacles_gives_the_straight_line():
    scene = Scene(Bounds(0, 0, 10, 10), (1, 1), (9, 8))
    result = plan(scene, PlannerConfig(num_waypoints=10))
    assert result.ok and result.path.shape == (12, 2)
    assert result.length == pytest.approx(math.hypot(8, 7), rel=1e-6)


def test_planner_object_plans_many_scenes(seed):
    p = planner.Planner(PlannerConfig(num_waypoints=20))
    for goal in ((10.0, 0.0), (9.0, 3.0), (4.0, 5.0)):
        scene = seed.replace(goal=goal)
        result = p.plan(scene)
        assert result.ok, result.reason
        assert result.path.shape == (22, 2)
        assert_collision_free(scene, result.path)


@st.composite
def random_scene(draw):
    k = draw(st.integers(0, 6))
    obstacles = []
    for i in range(k):
        x = draw(st.floats(0.5, 8.5))
        y = draw(st.floats(0.5, 4.5))
        w = draw(st.floats(0.2, 2.5))
        h = draw(st.floats(0.2, 2.5))
        if draw(st.booleans()):
            obstacles.append(box(i + 1, x, y, x + w, y + h))
        else:
            obstacles.append(make_obstacle(i + 1, [[x, y], [x + w, y], [x + w / 2, y + h]]))
    start = (draw(st.floats(0.0, 10.0)), draw(st.floats(0.0, 6.0)))
    goal = (draw(st.floats(0.0, 10.0)), draw(st.floats(0.0, 6.0)))
    radius = draw(st.sampled_from([0.0, 0.0, 0.15]))
    return Scene(Bounds(0, 0, 10, 6), start, goal, tuple(obstacles), robot_radius=radius)


def point_blocked(scene, p):
    r, b = scene.robot_radius, scene.bounds
    if not (b.min_x + r <= p[0] <= b.max_x - r and b.min_y + r <= p[1] <= b.max_y - r):
        return True
    pt = shapely.Point(p)
    for ob in scene.obstacles:
        if r > 0 and pt.distance(ob.polygon) < r:
            return True
        if r == 0 and ob.polygon.contains(pt):
            return True
    return False


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_scene(), st.sampled_from(['polygon', 'circle']),
       st.sampled_from(['global', 'straight']))
def test_random_scenes_ok_paths_are_free_and_statuses_right(scene, model, init):
    config = PlannerConfig(num_waypoints=15, obstacle_model=model, initialization=init,
                           max_iterations=15)
    result = plan(scene, config)
    if point_blocked(scene, scene.start):
        assert result.status is Status.START_IN_COLLISION
    elif point_blocked(scene, scene.goal):
        assert result.status is Status.GOAL_IN_COLLISION
    if result.ok:
        assert_collision_free(scene, result.path)
        assert result.path.shape[0] >= 17
    else:
        assert result.path.shape == (0, 2)
        assert result.reason
    if init == 'global' and result.status is not Status.NO_PATH and not point_blocked(
            scene, scene.start) and not point_blocked(scene, scene.goal):
        # With a free global initial path the loop always has a collision-free iterate.
        assert result.ok, result.reason


def test_clear_caches_forgets_every_obstacle_cache_and_plans_the_same_again(seed):
    from cfs_planner.core import cache
    first = plan(seed)
    held = cache.registered()
    filled = {c.name for c in held if len(c)}
    assert {'wkb keys', 'obstacle pieces', 'obstacle models', 'search roadmaps',
            'piece arrays'} <= filled
    planner.clear_caches()
    assert all(len(c) == 0 for c in held)
    again = plan(seed)
    assert again.ok and np.array_equal(again.path, first.path)


def test_points_that_stop_moving_end_the_loop_even_when_the_cost_still_changes(
        seed, monkeypatch):
    """With tolerance 0 only the move rule can stop: 5e-7 m is below 1e-7 of the 10 m scene."""
    first = _along_the_floor(20, 0.1)
    result = _scripted(monkeypatch, seed, [first, first + [5e-7, 0.0]], max_iterations=5,
                       tolerance=0.0)
    assert result.status is Status.OK and result.converged, result.reason
    assert result.iterations == 2
    assert result.reason.endswith('in 2 iterations: the points stopped moving.')


def test_the_first_step_from_the_search_is_judged_at_ten_times_the_tolerance():
    # Round corners of a 0.5 m robot: the first step shortens the search's path by more
    # than the tolerance (it takes back the search's extra clearance and polygonal arcs),
    # but less than ten times it. The default then stops after that step; a ten times
    # stricter tolerance goes on, and gains less than 0.1 % more.
    box = make_obstacle(1, [(4, 2), (6, 2), (6, 4.5), (4, 4.5)])
    scene = Scene(Bounds(0, 0, 10, 6), (0.5, 3.0), (9.5, 3.2), (box,), robot_radius=0.5)
    config = PlannerConfig()
    one = plan(scene, PlannerConfig(max_iterations=1))
    first_length = float(np.sum(np.hypot(*np.diff(one.initial_path, axis=0).T)))
    decrease = 1.0 - one.length / first_length
    assert config.tolerance < decrease <= 10 * config.tolerance
    default = plan(scene, config)
    assert default.ok and default.converged and default.iterations == 1
    np.testing.assert_allclose(default.path, one.path)
    assert_collision_free(scene, default.path)
    strict = plan(scene, PlannerConfig(tolerance=config.tolerance / 10))
    assert strict.ok and strict.iterations >= 2
    assert strict.length <= default.length <= strict.length * (1 + 1e-3)


def _beside_the_line(gap):
    """Return a scene with a box whose top edge is ``gap`` beyond the radius below y = 3."""
    top = 3.0 - 0.2 - gap
    return Scene(Bounds(0, 0, 10, 6), (1.0, 3.0), (9.0, 3.0),
                 (box(1, 4, top - 1.0, 6, top),), robot_radius=0.2)


def test_a_free_straight_line_is_planned_without_iterating():
    scene = _beside_the_line(0.05)
    result = plan(scene)
    assert result.ok and result.converged and result.iterations == 0, result.reason
    n = PlannerConfig().num_waypoints
    expected = np.column_stack([np.linspace(1.0, 9.0, n + 2), np.full(n + 2, 3.0)])
    np.testing.assert_allclose(result.path, expected, rtol=0, atol=1e-12)
    assert result.length == pytest.approx(8.0, abs=1e-12)
    assert_collision_free(scene, result.path)
    # The claim behind the shortcut: the CFS loop started from that line returns it.
    p = planner.Planner()
    looped = p._run(scene, build_obstacle_model(scene, p.config), CollisionChecker(scene),
                    None, 0.0, 'global search', expected)
    assert looped.ok and looped.iterations >= 1
    assert np.max(np.abs(looped.path - expected)) < 1e-4


def test_a_line_inside_the_safety_margin_is_planned_by_the_loop():
    # Free by the radius but closer than radius + safety margin: the CFS moves it away.
    scene = _beside_the_line(0.5 * PlannerConfig().safety_margin)
    assert CollisionChecker(scene).path_is_free([scene.start, scene.goal])
    result = plan(scene)
    assert result.ok and result.iterations >= 1, result.reason
    assert_collision_free(scene, result.path)
    assert result.reason.startswith('Planned from the global search')


def test_the_seed_configuration_keeps_its_loop_on_a_free_line():
    seed_like = PlannerConfig(obstacle_model='circle', initialization='straight',
                              objective='squared')
    result = plan(_beside_the_line(0.05), seed_like)
    assert result.ok and result.iterations >= 1, result.reason


def test_the_reach_bounds_every_move_the_trust_region_allows():
    # Every point of a next segment whose ends stay in their boxes lies within the reach
    # of the reference segment (the pieces beyond it are left out of the QP).
    scene = load_scene(SCENES / 'seed.yaml')
    config = PlannerConfig(num_waypoints=12)
    checker = CollisionChecker(scene)
    model = planner.build_obstacle_model(scene, config)
    rng = np.random.default_rng(5)
    for _ in range(20):
        ref = np.vstack([scene.start, rng.uniform(0.0, 10.0, (12, 2)), scene.goal])
        loop = CfsLoop(scene, config, model, checker, ref, 'global search', None, None)
        qp_ = qp.PathQP(ref[0], ref[-1], 12, 1.0, 0.01, 0.0, loop.lower, loop.upper)
        delta = rng.uniform(0.0, 2.0, 12)
        lo, hi = qp_.move_limits(ref[1:-1], delta)
        reach = loop._reach(lo, hi, ref)
        assert reach.shape == (13,)
        for _ in range(30):
            new = ref.copy()
            new[1:-1] = lo + rng.uniform(0.0, 1.0, (12, 2)) * (hi - lo)
            t = rng.uniform(0.0, 1.0, (13, 1))
            moved = (1 - t) * new[:-1] + t * new[1:] - ((1 - t) * ref[:-1] + t * ref[1:])
            assert np.all(np.hypot(moved[:, 0], moved[:, 1]) <= reach)
        # Where the box is all the room there is, a corner of it is as far as it goes.
        corner = np.hypot(np.maximum(abs(lo - ref[1:-1]), abs(hi - ref[1:-1]))[:, 0],
                          np.maximum(abs(lo - ref[1:-1]), abs(hi - ref[1:-1]))[:, 1])
        radius = np.concatenate([[0.0], corner, [0.0]])
        np.testing.assert_allclose(reach, np.maximum(radius[:-1], radius[1:]), rtol=1e-5,
                                   atol=1e-5 * loop.scale)
