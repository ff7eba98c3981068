"""The node publishes paths at Nav2's density by default, and only planned waypoints at 0."""
from cfs_planner.core.path_density import NAV2_PATH_RESOLUTION
from cfs_planner.ros.node import PlannerNode
import numpy as np
import pytest


def test_the_default_path_has_a_pose_every_map_cell_along_the_planned_segments(ros_harness):
    h = ros_harness(PlannerNode, path_resolution=NAV2_PATH_RESOLUTION, num_waypoints=5)
    assert h.planner.get_parameter('path_resolution').value == pytest.approx(0.05)
    h.connect()
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    points, _, diag = h.next_plan(0, lambda p, d: len(p) > 0, 'the dense plan')
    steps = np.hypot(*np.diff(points, axis=0).T)
    assert np.all(steps <= 0.05 + 1e-9)
    assert len(points) >= 8.0 / 0.05        # 8 m at a pose per 5 cm
    assert np.allclose(points[:, 1], 3.0) and points[0, 0] == 1.0 and points[-1, 0] == 9.0
    assert float(diag['path_length']) == pytest.approx(8.0, rel=1e-6)


def test_path_resolution_zero_publishes_the_waypoints_and_bad_values_are_refused(ros_harness):
    from rclpy.parameter import Parameter
    h = ros_harness(PlannerNode, path_resolution=0.0, num_waypoints=5)
    h.connect()
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    points, _, _ = h.next_plan(0, lambda p, d: len(p) > 0, 'the sparse plan')
    assert len(points) == 7
    bad = h.planner.set_parameters([Parameter('path_resolution', value=1e-4)])[0]
    assert not bad.successful and 'path_resolution' in bad.reason
    assert h.planner.get_parameter('path_resolution').value == 0.0
