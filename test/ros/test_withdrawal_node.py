"""
The safety rules through the node's wiring: withdrawal while the replan runs, stale goals.

The rules themselves are tested in test_world.py; here a held replan shows that the
withdrawal (an empty Path and a WARN diagnostic) goes out before the replan's path, for an
obstacle across the plan and for one that only comes within the robot's radius.
"""
from cfs_planner.ros.node import PlannerNode
from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest
from ros_fixtures import crossing, points_of, SlowPlanner
import shapely

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('radius, blocker', [
    (0.0, [(4.5, 2.5), (5.5, 2.5), (5.5, 3.5), (4.5, 3.5)]),   # across the plan
    (0.3, [(4.5, 3.2), (5.5, 3.2), (5.5, 3.8), (4.5, 3.8)]),   # 0.2 m from it
])
def test_an_obstacle_near_the_published_plan_withdraws_it_before_the_replan(
        ros_harness, monkeypatch, radius, blocker):
    h = ros_harness(PlannerNode, robot_radius=radius)
    h.connect()
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    first, _, _ = h.next_plan(0, lambda p, d: len(p) > 0, 'the first plan')
    gap = shapely.LineString(first).distance(shapely.Polygon(blocker))
    assert gap < radius or crossing(first, [blocker]) is not None
    if radius:
        assert crossing(first, [blocker]) is None, 'clear for a point robot'
    slow = SlowPlanner.installed(monkeypatch)   # the replan waits for the test
    n = len(h.probe.paths)
    h.probe.send_obstacle(1, blocker)
    assert slow.started.wait(20.0), 'the replan started'
    h.wait_for(lambda: len(h.probe.paths) > n, 'the withdrawal while the replan is held')
    withdrawn = h.probe.paths[n]
    assert withdrawn.poses == [], 'the first Path after the obstacle is empty'
    _, _, diag = h.next_plan(n, what='the withdrawal diagnostic')
    assert diag['status'] == 'withdrawn' and diag['_level'] == DiagnosticStatus.WARN
    assert 'obstacle 1' in diag['reason'] and 'withdrew' in diag['_message']
    assert len(h.probe.paths) == n + 1, 'nothing else while the replan is held'
    slow.release.set()
    points, _, diag = h.next_plan(n + 1, lambda p, d: len(p) > 0, 'the replan')
    assert diag['status'] == 'ok' and diag['obstacle_count'] == '1'
    assert shapely.LineString(points).distance(shapely.Polygon(blocker)) >= radius - 1e-7
    assert crossing(points, [blocker], radius=radius) is None
    h.wait_for(lambda: h.probe.warnings('withdrew the published plan'), 'the log line')


def test_a_plan_for_a_goal_superseded_while_planning_is_never_published(
        ros_harness, monkeypatch):
    slow = SlowPlanner.installed(monkeypatch)
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_start(1.0, 1.0)
    h.probe.send_goal(9.0, 1.0)             # goal A: its plan starts ...
    assert slow.started.wait(20.0)
    h.probe.send_goal(9.0, 5.0)             # ... and goal B arrives before it ends
    h.wait_for(lambda: h.planner.world.goal == (9.0, 5.0), 'goal B to arrive')
    slow.release.set()
    points, _, _ = h.next_plan(0, lambda p, d: len(p) > 0, 'a plan')
    assert np.allclose(points[-1], (9.0, 5.0)), 'the first plan published is for goal B'
    assert [s.goal for s in slow.scenes[:2]] == [(9.0, 1.0), (9.0, 5.0)]
    assert all(np.allclose(points_of(m)[-1], (9.0, 5.0)) for m in h.probe.paths if m.poses)
