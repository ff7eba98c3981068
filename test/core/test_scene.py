"""Scene and obstacle validation: every bad input is refused with a message that says why."""
import math

from cfs_planner.core.scene import Bounds, make_obstacle, Scene, SceneError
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
