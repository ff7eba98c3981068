"""The planner node in-process: topics, services, parameters, failures, bad input, bursts."""
import math
import time

from builtin_interfaces.msg import Time
from cfs_planner.core.scene import SceneError
from cfs_planner.core.scene_file import load_scene
import cfs_planner.ros.convert as rc
import cfs_planner.ros.node as planner_node
from cfs_planner.ros.node import PlannerNode
from cfs_planner.ros.path_wire import path_yaws
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Quaternion
from nav_msgs.msg import Path
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.parameter import Parameter
import ros_fixtures
from ros_fixtures import crossing, GoalLog, LATCHED, points_of, SlowPlanner, square, yaw_of
from visualization_msgs.msg import Marker

pytestmark = pytest.mark.ros

SEED = load_scene(ros_fixtures.SEED_SCENE)
SEED_POLYGONS = [ob.polygon for ob in SEED.obstacles]
SEED_BOUNDS = SEED.bounds.as_list()


def send_seed(h, goal_yaw=0.0):
    """Send the seed's obstacles, start and goal; return the seed plan (points, msg, diag)."""
    h.connect()
    for ob in SEED.obstacles:
        h.probe.send_obstacle(ob.id, ob.rings()[0])
    h.probe.send_start(*SEED.start)
    h.probe.send_goal(*SEED.goal, yaw=goal_yaw)
    return h.next_plan(0, lambda p, d: len(p) > 0 and d['obstacle_count'] == '4',
                       'the seed plan')


def test_seed_plan_arrives_collision_free_with_orientations_markers_and_diagnostics(
        ros_harness):
    h = ros_harness(PlannerNode)
    points, msg, diag = send_seed(h, goal_yaw=0.7)
    assert msg.header.frame_id == 'map'
    assert np.allclose(points[0], SEED.start) and np.allclose(points[-1], SEED.goal)
    assert crossing(points, SEED_POLYGONS, bounds=SEED_BOUNDS) is None
    # orientation: the yaw of the segment ahead; the goal keeps the goal's orientation
    for i in range(len(points) - 1):
        d = points[i + 1] - points[i]
        if np.hypot(*d) > 1e-9:
            assert yaw_of(msg.poses[i].pose.orientation) == pytest.approx(
                math.atan2(d[1], d[0]), abs=1e-9)
    assert yaw_of(msg.poses[-1].pose.orientation) == pytest.approx(0.7, abs=1e-9)
    assert diag['_level'] in (DiagnosticStatus.OK, DiagnosticStatus.WARN)
    assert diag['status'] == 'ok'
    assert int(diag['num_points']) == len(points)
    assert float(diag['path_length']) == pytest.approx(
        np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)), rel=1e-3)
    assert float(diag['planning_time_ms']) > 0 and int(diag['iterations']) >= 0
    # the change (the goal) came before the plan, so its age as the Path goes out is longer
    assert float(diag['change_to_publish_ms']) >= float(diag['planning_time_ms'])
    markers = h.wait_for(lambda: h.probe.markers, 'markers')[-1].markers
    assert markers[0].action == Marker.DELETEALL
    spaces = {m.ns for m in markers[1:]}
    assert {'obstacles', 'pieces', 'path', 'start', 'goal'} <= spaces
    outlines = [m for m in markers if m.ns == 'obstacles']
    assert len(outlines) == 1 and outlines[0].type == Marker.LINE_LIST
    edges = sum(len(ring) for ob in SEED.obstacles for ring in ob.rings())
    assert len(outlines[0].points) == 2 * edges


def test_new_obstacle_across_the_plan_replans_from_the_current_pose(ros_harness):
    h = ros_harness(PlannerNode)
    points, _, _ = send_seed(h)
    before = len(h.probe.paths)
    # the robot has moved a quarter of the way along the plan
    here = points[len(points) // 4]
    h.probe.send_odom(*here)
    h.wait_for(lambda: h.planner.world.start == tuple(here), 'the odometry to arrive')
    # then a small square lands across the middle of the remaining plan
    middle = points[(len(points) * 5) // 8]
    blocker = square(middle[0], middle[1], 0.2)
    assert crossing(points, [blocker]) is not None
    h.probe.send_obstacle(50, blocker)
    new, _, diag = h.next_plan(before, lambda p, d: len(p) > 0 and d['obstacle_count'] == '5',
                               'the replan around obstacle 50')
    assert np.allclose(new[0], here), 'the replan starts at the current pose (odometry)'
    assert np.allclose(new[-1], SEED.goal)
    assert crossing(new, SEED_POLYGONS + [blocker], bounds=SEED_BOUNDS) is None
    assert diag['status'] == 'ok'
    # no path published after the obstacle arrived crosses it
    for msg in h.probe.paths[before:]:
        if msg.poses:
            assert crossing(points_of(msg), [blocker]) is None


def test_obstacles_are_replaced_and_removed_by_id(ros_harness):
    h = ros_harness(PlannerNode)
    h.first_plan((1.0, 3.0), (9.0, 3.0))
    first = square(5.0, 3.0, 0.5)
    n = len(h.probe.paths)   # before the change: its plan may come at once
    h.probe.send_obstacle(7, first)
    p1, _, d1 = h.next_plan(n, lambda p, d: len(p) > 0 and d['obstacle_count'] == '1',
                            'the plan around obstacle 7')
    assert crossing(p1, [first]) is None
    # the same id again, elsewhere: a replacement, not a second obstacle
    second = square(3.0, 3.0, 0.5)
    n = len(h.probe.paths)
    h.probe.send_obstacle(7, second)
    p2, _, d2 = h.next_plan(n, lambda p, d: len(p) > 0 and crossing(p, [second]) is None,
                            'the plan around the replaced obstacle 7')
    assert d2['obstacle_count'] == '1'
    assert [ob.polygon.centroid.x for ob in h.planner.world.obstacles.values()] == \
        pytest.approx([3.0])
    # removal: an empty polygon with the id; a removal of an unknown id changes nothing
    n = len(h.probe.paths)
    h.probe.send_obstacle(12345, [])
    h.probe.send_obstacle(7, [])
    p3, _, d3 = h.next_plan(n, lambda p, d: d['obstacle_count'] == '0', 'the plan after removal')
    assert len(p3) > 0 and d3['status'] == 'ok'
    assert h.planner.world.obstacles == {}


def test_odometry_moves_the_start_of_the_next_replan_without_planning(ros_harness):
    h = ros_harness(PlannerNode)
    h.first_plan((1.0, 1.0), (9.0, 5.0))
    plans = len(h.probe.paths)
    h.probe.send_odom(2.0, 4.0)
    h.wait_for(lambda: h.planner.world.start == (2.0, 4.0), 'the odometry to arrive')
    # give the planning timer many ticks: odometry alone must not plan
    count = h.planner.plan_count
    for _ in range(5):  # round trips to the node while its planning timer ticks
        response = h.call(h.probe.clear)  # nothing to clear: no change
        assert 'cleared 0' in response.message
    assert h.planner.plan_count == count and len(h.probe.paths) == plans
    response = h.call(h.probe.replan)
    assert response.success, response.message
    points, _, diag = h.next_plan(plans, what='the replan from the odometry pose')
    assert np.allclose(points[0], (2.0, 4.0)) and np.allclose(points[-1], (9.0, 5.0))
    assert diag['trigger'] == '~/replan'
    # initialpose (RViz's 2D Pose Estimate) sets the start and plans
    h.probe.send_initialpose(3.0, 1.0)
    points, _, _ = h.next_plan(plans + 1, lambda p, d: len(p) > 0 and np.allclose(p[0], (3, 1)),
                               'the plan from initialpose')


def test_a_late_subscriber_receives_the_current_plan(ros_harness):
    h = ros_harness(PlannerNode)
    points, _, _ = send_seed(h)
    late = []
    node = rclpy.create_node('late_listener', context=h.context)
    h.add(node)
    node.create_subscription(Path, 'plan', late.append, LATCHED)
    h.wait_for(lambda: late, 'the latched plan at a late subscriber')
    assert np.array_equal(points_of(late[-1]), points_of(h.probe.paths[-1]))
    assert len(late[-1].poses) == len(points)


def test_goal_in_collision_gives_an_empty_path_and_error_then_a_valid_goal_plans(
        ros_harness):
    h = ros_harness(PlannerNode)
    send_seed(h)
    n = len(h.probe.paths)
    h.probe.send_goal(5.5, 1.5)  # inside obstacle 3
    points, _, diag = h.next_plan(n, lambda p, d: d['status'] != 'ok', 'the failed plan')
    assert len(points) == 0, 'a failed plan publishes an empty Path'
    assert diag['_level'] == DiagnosticStatus.ERROR
    assert diag['status'] == 'goal_in_collision'
    assert diag['reason'] and 'empty path' in diag['_message']
    logged = h.wait_for(lambda: [m for m in h.probe.logs if 'goal_in_collision' in m.msg],
                        'the error in the log')
    assert logged[0].level == Log.ERROR
    n = len(h.probe.paths)
    h.probe.send_goal(9.0, 3.0)
    points, _, diag = h.next_plan(n, lambda p, d: len(p) > 0, 'the plan to a valid goal')
    assert diag['status'] == 'ok' and np.allclose(points[-1], (9.0, 3.0))
    assert crossing(points, SEED_POLYGONS, bounds=SEED_BOUNDS) is None


def test_start_in_collision_after_a_new_obstacle_publishes_no_path(ros_harness):
    h = ros_harness(PlannerNode)
    points, _, _ = send_seed(h)
    n = len(h.probe.paths)
    h.probe.send_obstacle(60, square(SEED.start[0] + 0.2, SEED.start[1] + 0.2, 0.5))
    pts, _, diag = h.next_plan(n, lambda p, d: d['status'] not in ('ok', 'withdrawn'),
                               'the failed replan')
    assert len(pts) == 0 and diag['status'] == 'start_in_collision'
    assert len(h.probe.paths[-1].poses) == 0


def test_out_of_range_and_inconsistent_parameters_are_refused_and_the_old_value_kept(
        ros_harness):
    h = ros_harness(PlannerNode)
    node = h.planner
    for name, value, words in (
            ('num_waypoints', 0, 'num_waypoints'),
            ('robot_radius', -1.0, 'robot_radius'),
            ('bounds', [5.0, 0.0, 1.0, 6.0], 'min'),
            ('bounds', [0.0, 1.0, 2.0], 'bounds'),
            ('obstacle_model', 'square', 'obstacle_model'),
            ('initialization', 'random', 'initialization'),
            ('scene_file', '/no/such/scene.yaml', 'scene.yaml'),
            ('frame_id', '', 'frame_id')):
        old = node.get_parameter(name).value
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, f'{name}={value!r} was accepted'
        assert words in result.reason, result.reason
        assert node.get_parameter(name).value == old
    # read-only parameters are refused too
    result = node.set_parameters([Parameter('obstacles_qos_depth', value=5)])[0]
    assert not result.successful
    # and through the parameter service, as `ros2 param set` does
    client = h.probe_node.create_client(SetParameters, '/cfs_planner/set_parameters')
    h.wait_for(client.service_is_ready, 'the parameter service')
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter('max_iterations', value=0).to_parameter_msg()]))
    h.wait_for(future.done, 'the parameter service response')
    assert not future.result().results[0].successful
    assert node.get_parameter('max_iterations').value == 50


def test_a_valid_parameter_change_applies_from_the_next_plan(ros_harness):
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    first, _, _ = h.next_plan(0, lambda p, d: len(p) > 0, 'the first plan')
    n = len(h.probe.paths)
    result = h.planner.set_parameters([Parameter('num_waypoints', value=10)])[0]
    assert result.successful, result.reason
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'the replan after the change')
    assert len(points) == 12 and len(first) == 52
    # an integer for a double parameter (as `ros2 param set ... robot_radius 1` sends) is
    # taken as a double; the radius applies to the next plan
    n = len(h.probe.paths)
    result = h.planner.set_parameters([Parameter('robot_radius', value=1)])[0]
    assert result.successful, result.reason
    assert h.planner.get_parameter('robot_radius').value == 1.0
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'the replan with a radius')
    assert np.all(points[:, 1] >= 1.0 - 1e-9) and np.all(points[:, 1] <= 5.0 + 1e-9)


def test_a_goal_equal_to_the_start_is_answered_and_the_node_keeps_going(ros_harness):
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_start(2.0, 2.0)
    h.probe.send_goal(2.0, 2.0)
    points, _, diag = h.next_plan(0, what='the answer to goal == start')
    # planned as any other goal: ok, every pose at the start, length 0
    assert diag['status'] == 'ok' and diag['_level'] == DiagnosticStatus.OK, diag
    assert len(points) == 52 and np.allclose(points, (2.0, 2.0))
    assert float(diag['path_length']) == pytest.approx(0.0, abs=1e-9)
    n = len(h.probe.paths)
    h.probe.send_goal(8.0, 4.0)
    points, _, diag = h.next_plan(n, lambda p, d: len(p) > 0, 'the next plan')
    assert np.allclose(points[-1], (8.0, 4.0))


def test_replan_and_clear_obstacles_services_keep_the_static_map(ros_harness, tmp_path):
    scene = tmp_path / 'static.yaml'
    scene.write_text('bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}\n'
                     'obstacles:\n  - {id: 1, points: [[4, 2], [6, 2], [6, 4], [4, 4]]}\n')
    h = ros_harness(PlannerNode, scene_file=str(scene))
    h.connect()
    response = h.call(h.probe.replan)
    assert not response.success and 'start' in response.message
    h.probe.send_start(1.0, 3.0)
    h.wait_for(lambda: h.planner.world.start is not None, 'the start')
    response = h.call(h.probe.replan)
    assert not response.success and 'goal' in response.message
    h.probe.send_goal(9.0, 3.0)
    h.next_plan(0, lambda p, d: len(p) > 0, 'the first plan')
    wall = square(2.5, 1.0, 0.5)
    n = len(h.probe.paths)
    h.probe.send_obstacle(2, wall)
    h.next_plan(n, lambda p, d: d['obstacle_count'] == '2', 'the plan with obstacle 2')
    n = len(h.probe.paths)
    response = h.call(h.probe.replan)
    assert response.success and 'plan ok' in response.message
    points, _, diag = h.next_plan(n, lambda p, d: d['trigger'] == '~/replan', 'the replan')
    assert crossing(points, [square(5, 3, 1), wall]) is None
    n = len(h.probe.paths)   # the plan after the clear may come before the answer is read
    response = h.call(h.probe.clear)
    assert response.success and 'cleared 1' in response.message
    points, _, diag = h.next_plan(n, lambda p, d: d['obstacle_count'] == '1',
                                  'the plan after clearing')
    assert len(points) > 0 and crossing(points, [square(5, 3, 1)]) is None
    # a topic obstacle may not take a static obstacle's id
    h.probe.send_obstacle(1, square(8, 1, 0.2))
    h.wait_for(lambda: h.planner.rejected.get('obstacles'), 'the refusal of id 1')


def test_a_burst_of_obstacles_coalesces_and_the_last_plan_has_them_all(ros_harness):
    h = ros_harness(PlannerNode, obstacles_qos_depth=1000, plan_quiet_period=0.05,
                    plan_max_delay=0.5)
    h.first_plan((0.5, 3.0), (9.5, 3.0))
    before = h.planner.plan_count
    n = len(h.probe.paths)
    polygons = {}
    for k in range(300):
        # tiny squares in two bands away from the corridor, some ids replaced twice
        oid = k % 280
        x = 0.3 + 0.3 * (oid % 30)
        y = (5.2 if oid // 30 % 2 else 0.6) + 0.05 * (oid // 60)
        polygons[oid] = square(x + 0.01 * (k // 280), y, 0.05)
        h.probe.send_obstacle(oid, polygons[oid])
    polygons[999] = square(5.0, 3.0, 0.4)  # the last one lands across the straight path
    h.probe.send_obstacle(999, polygons[999])
    points, _, diag = h.next_plan(
        n, lambda p, d: d['obstacle_count'] == str(len(polygons)) and d['status'] != 'withdrawn',
        'the plan with all 281 obstacles', timeout=60)
    assert diag['status'] == 'ok'
    assert crossing(points, list(polygons.values()), bounds=[0, 0, 10, 6]) is None
    plans = h.planner.plan_count - before
    assert 1 <= plans <= 30, f'{plans} plans for a burst of 301 messages'
    assert len(h.planner.world.obstacles) == 281


def test_malformed_messages_are_dropped_with_a_warning_and_obstacles_kept(ros_harness):
    h = ros_harness(PlannerNode)
    send_seed(h)
    nan = float('nan')
    bad = [
        (10, [(0, 0), (1, nan), (1, 1)]),
        (11, [(1, 1), (2, 2)]),                   # fewer than 3 points
        (12, [(1, 1), (1, 1), (1, 1), (2, 2)]),   # 2 distinct points
        (13, [(1, 1), (2, 2), (3, 3)]),           # collinear: zero area
        (14, [(0, 0), (1e300, 0), (0, 1e300)]),   # huge coordinates
    ]
    for oid, pts in bad:
        h.probe.send_obstacle(oid, pts)
    h.probe.send_obstacle(15, square(1, 5, 0.2), frame_id='odom')
    h.probe.send_goal(nan, 1.0)
    h.probe.send_goal(20.0, 1.0)
    h.probe.send_goal(9.0, 5.0, frame_id='base_link')
    h.probe.send_start(1.0, float('inf'))
    h.probe.send_odom(float('inf'), 0.0)
    h.probe.send_goal(9.5, 0.5, orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=nan))
    h.wait_for(lambda: h.planner.rejected.get('obstacles', 0) >= 6
               and h.planner.rejected.get('goal_pose', 0) >= 4
               and h.planner.rejected.get('start_pose', 0) >= 1
               and h.planner.rejected.get('odom', 0) >= 1, 'every bad message to be counted')
    # a bow-tie is repaired (and said so); the seed obstacles are all still held
    n = len(h.probe.paths)
    h.probe.send_obstacle(16, [(1, 5), (1.5, 5.5), (1.5, 5), (1, 5.5)])
    points, _, diag = h.next_plan(n, lambda p, d: d['obstacle_count'] == '5',
                                  'the plan with the repaired bow-tie')
    assert sorted(h.planner.world.obstacles) == [1, 2, 3, 4, 16]
    assert h.planner.world.obstacles[16].repaired
    assert np.allclose(points[-1], SEED.goal), 'the bad goals did not replace the goal'
    assert crossing(points, SEED_POLYGONS, bounds=SEED_BOUNDS) is None
    h.wait_for(lambda: h.probe.warnings('obstacles: dropped a message: obstacle 10')
               and h.probe.warnings('repaired'), 'the warnings on /rosout')
    text = ' '.join(m.msg for m in h.probe.logs)
    assert 'goal_pose: dropped a message' in text and 'finite' in text


def test_a_zero_quaternion_goal_is_accepted_with_identity_and_a_warning(ros_harness):
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_start(1.0, 1.0)
    h.probe.send_goal(9.0, 1.0, orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    points, msg, _ = h.next_plan(0, lambda p, d: len(p) > 0, 'the plan')
    q = msg.poses[-1].pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    h.wait_for(lambda: h.probe.warnings('zero quaternion'), 'the warning')
    # a non-normalised one is normalised
    n = len(h.probe.paths)
    h.probe.send_goal(9.0, 2.0, orientation=Quaternion(x=0.0, y=0.0, z=2.0, w=2.0))
    points, msg, _ = h.next_plan(n, lambda p, d: len(p) > 0 and np.allclose(p[-1], (9, 2)),
                                 'the plan to the second goal')
    assert yaw_of(msg.poses[-1].pose.orientation) == pytest.approx(math.pi / 2)
    q = msg.poses[-1].pose.orientation
    assert math.hypot(q.z, q.w) == pytest.approx(1.0)


def test_rapid_goals_the_last_goal_wins(ros_harness, monkeypatch):
    # No coalescing, so goals keep arriving while plans for older ones run.
    h = ros_harness(PlannerNode, plan_quiet_period=0.0, plan_max_delay=0.0)
    send_seed(h)
    log = GoalLog(h.planner.world, monkeypatch)
    n = len(h.probe.paths)
    goals = [(9.0 - 0.2 * k, 0.5 + 0.2 * k) for k in range(20)]
    for g in goals:
        h.probe.send_goal(*g)
        time.sleep(0.003)
    h.next_plan(n, lambda p, d: len(p) > 0 and np.allclose(p[-1], goals[-1]),
                'the plan to the last goal')
    response = h.call(h.probe.replan)   # the node is idle now: it plans the last goal again
    assert response.success and 'plan ok' in response.message, response.message
    assert np.allclose(points_of(h.probe.paths[-1])[-1], goals[-1])
    assert log.stale_publications() == [], 'a plan for a superseded goal was published'
    assert log.publications()[-2:] == [goals[-1]] * 2


def test_conversions_quaternions_headings_and_empty_paths():
    q, normalised = rc.quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0))
    assert q is None and not normalised
    q, normalised = rc.quaternion(Quaternion(x=0.0, y=0.0, z=3.0, w=4.0))
    assert normalised and q == pytest.approx((0.0, 0.0, 0.6, 0.8))
    q, normalised = rc.quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
    assert q == (0.0, 0.0, 0.0, 1.0) and not normalised
    with pytest.raises(SceneError, match='finite'):
        rc.quaternion(Quaternion(x=float('nan'), y=0.0, z=0.0, w=1.0))
    with pytest.raises(SceneError, match='position.x'):
        rc.position_xy(pose_of(1e7, 0.0).position)
    # a repeated point keeps the heading before it; the last point takes the goal's
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    yaws = path_yaws(path, goal_yaw=0.25)
    assert yaws == pytest.approx([0.0, 0.0, math.pi / 2, 0.25])
    msg = rc.path_message(np.zeros((0, 2)), 'map', Time())
    assert msg.header.frame_id == 'map' and msg.poses == []
    msg = rc.path_message(path, 'map', Time(), goal_orientation=(0.0, 0.0, 0.6, 0.8))
    assert np.array_equal(rc.path_points(msg), path)
    last = msg.poses[-1].pose.orientation
    assert (last.z, last.w) == (0.6, 0.8)


def pose_of(x, y):
    """Return a geometry_msgs Pose at (x, y)."""
    return ros_fixtures.pose_msg(x, y).pose


def test_services_answer_during_a_storm_and_the_plan_after_it_has_every_obstacle(
        ros_harness):
    h = ros_harness(PlannerNode, obstacles_qos_depth=5000)
    h.first_plan((0.5, 3.0), (9.5, 3.0))
    polygons = {}
    for k in range(2000):  # 400 ids, each replaced five times, in two bands off the corridor
        oid = k % 400
        x, y = 0.2 + 0.24 * (oid % 40), (0.5 if oid % 80 < 40 else 5.5) + 0.1 * (oid // 80)
        if y > 3.0:
            y -= 0.5
        polygons[oid] = square(x, y + 0.01 * (k // 400), 0.04)
        h.probe.send_obstacle(oid, polygons[oid])
        if k % 500 == 250:
            response = h.call(h.probe.replan)  # answered mid-storm
            assert response.success, response.message
    h.probe.send_obstacle(400, square(5.0, 3.0, 0.3))  # and one across the straight line
    polygons[400] = square(5.0, 3.0, 0.3)
    points, _, diag = h.next_plan(
        0, lambda p, d: d['obstacle_count'] == '401' and d['status'] not in ('withdrawn',),
        'the plan with all 401 obstacles', timeout=60)
    assert diag['status'] == 'ok'
    held = h.planner.world.obstacles
    assert len(held) == 401
    for oid, pts in polygons.items():  # the last version of every id is the one held
        # (Point32 carries float32: equal to about 1e-7)
        assert held[oid].polygon.hausdorff_distance(ros_fixtures.shapely.Polygon(pts)) < 1e-6
    assert crossing(points, list(polygons.values()), bounds=[0, 0, 10, 6]) is None


def test_a_scene_file_set_at_run_time_gives_bounds_and_static_obstacles(ros_harness, tmp_path):
    scene = tmp_path / 'room.yaml'
    scene.write_text('bounds: {min: [-2.0, -2.0], max: [12.0, 8.0]}\n'
                     'obstacles:\n  - {id: 5, points: [[4, 2], [6, 2], [6, 4], [4, 4]]}\n')
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_obstacle(5, square(1.0, 1.0, 0.2))
    h.wait_for(lambda: 5 in h.planner.world.obstacles, 'obstacle 5')
    result = h.planner.set_parameters([Parameter('scene_file', value=str(scene))])[0]
    assert not result.successful and 'clear_obstacles' in result.reason
    assert h.call(h.probe.clear).success
    result = h.planner.set_parameters([Parameter('scene_file', value=str(scene))])[0]
    assert result.successful, result.reason
    h.probe.send_start(-1.5, 3.0)  # outside the default bounds, inside the file's
    h.probe.send_goal(11.0, 3.0)
    points, _, diag = h.next_plan(0, lambda p, d: len(p) > 0, 'the plan in the room')
    assert diag['obstacle_count'] == '1'
    assert crossing(points, [square(5, 3, 1)], bounds=[-2, -2, 12, 8]) is None


def test_a_plan_crossed_by_an_obstacle_received_while_planning_is_not_published(
        ros_harness, monkeypatch):
    slow = SlowPlanner.installed(monkeypatch)
    h = ros_harness(PlannerNode)
    h.connect()
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    assert slow.started.wait(20.0)          # planning the straight line, no obstacles ...
    blocker = square(5.0, 3.0, 0.5)
    h.probe.send_obstacle(1, blocker)       # ... when one lands across it
    h.wait_for(lambda: 1 in h.planner.world.obstacles, 'obstacle 1 to arrive')
    slow.release.set()
    points, _, diag = h.next_plan(0, what='the first published plan')
    assert diag['obstacle_count'] == '1', 'the plan made without obstacle 1 was dropped'
    assert len(points) > 0 and crossing(points, [blocker]) is None
    assert len(slow.scenes) >= 2 and not slow.scenes[0].obstacles


def test_a_settled_change_is_planned_by_the_wake_timer_without_the_tick(ros_harness,
                                                                        monkeypatch):
    # No planning tick within the test: every plan comes from the wake timer, once per
    # burst of changes (the quiet period), and the last plan has every obstacle.
    monkeypatch.setattr(planner_node, 'TICK_PERIOD', 3600.0)
    h = ros_harness(PlannerNode, plan_quiet_period=0.1, plan_max_delay=60.0)
    points, _, diag = send_seed(h)
    assert diag['trigger'] == 'change' and crossing(points, SEED_POLYGONS) is None
    before, plans = len(h.probe.paths), h.planner.plan_count
    blockers = [square(3.0 + 1.5 * k, 5.5, 0.1) for k in range(3)]
    for k, blocker in enumerate(blockers):
        h.probe.send_obstacle(60 + k, blocker)
    new, _, diag = h.next_plan(before, lambda p, d: d['obstacle_count'] == '7',
                               'the plan after the burst')
    assert diag['status'] == 'ok' and crossing(new, SEED_POLYGONS + blockers) is None
    h.wait_for(lambda: h.planner.world.planned, 'the node idle')
    assert h.planner.plan_count - plans <= 3
