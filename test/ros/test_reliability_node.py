"""
Reliability of the planner node in-process: bad messages, faults, storms, rapid goals.

Each test drives the real :class:`PlannerNode` through DDS with the probe of
:mod:`ros_fixtures` and checks every published plan independently (shapely on the
polygons the test sent), so a node that publishes a colliding path, loses an obstacle or
stops answering fails here.
"""
import math
import threading

from cfs_planner.core import qp
from cfs_planner.ros.node import PlannerNode
import cfs_planner.ros.planning as ros_planning
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PolygonInstanceStamped, PoseWithCovarianceStamped, Quaternion
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from ros_fixtures import crossing, GoalLog, obstacle_msg, points_of, pose_msg, square
import shapely

pytestmark = pytest.mark.ros

BOUNDS = [0.0, 0.0, 10.0, 6.0]
NAN = float('nan')
INF = float('inf')


def assert_free(points, polygons, bounds=BOUNDS):
    """Check a plan against many polygons at once (vectorised shapely, no planner code)."""
    assert len(points) >= 2 and np.all(np.isfinite(points))
    lo, hi = np.array(bounds[:2]) - 1e-7, np.array(bounds[2:]) + 1e-7
    assert np.all(points >= lo) and np.all(points <= hi), 'a point leaves the bounds'
    shrunk = shapely.buffer(np.array([shapely.Polygon(p) for p in polygons], dtype=object),
                            -1e-7)
    keep = ~shapely.is_empty(shrunk)
    tree = shapely.STRtree(shrunk[keep])
    moves = np.any(points[1:] != points[:-1], axis=1)
    lines = shapely.linestrings(np.stack([points[:-1], points[1:]], axis=1)[moves])
    seg, _ = tree.query(lines, predicate='intersects')
    assert seg.size == 0, f'{seg.size} segment/obstacle crossings, first segment {seg[0]}'


def start_and_plan(h, start=(1.0, 3.0), goal=(9.0, 3.0), obstacles=()):
    """Connect, send obstacles, start and goal; return the first plan with all of them."""
    h.connect()
    for oid, pts in obstacles:
        h.probe.send_obstacle(oid, pts)
    h.probe.send_start(*start)
    h.probe.send_goal(*goal)
    count = str(len(obstacles))
    return h.next_plan(0, lambda p, d: len(p) > 0 and d['obstacle_count'] == count,
                       'the first plan')


def barrier(h, oid=9999):
    """Send a marker obstacle and wait for it: every earlier obstacle message was handled."""
    h.probe.send_obstacle(oid, square(0.05, 0.05, 0.01))
    h.wait_for(lambda: oid in h.planner.world.obstacles, 'the marker obstacle')
    h.probe.send_obstacle(oid, [])
    h.wait_for(lambda: oid not in h.planner.world.obstacles, 'the marker removal')


# ---- bad and odd obstacles ------------------------------------------------------------


def test_a_bad_replacement_for_a_held_id_keeps_the_old_obstacle(ros_harness):
    h = ros_harness(PlannerNode)
    wall = square(5.0, 3.0, 0.6)
    points, _, _ = start_and_plan(h, obstacles=[(1, wall)])
    held = h.planner.world.obstacles[1].polygon
    plans = h.planner.plan_count
    bad = [
        [(4, 2), (NAN, 2), (5, 4)],
        [(4, 2), (INF, 2), (5, 4)],
        [(4, 2), (-INF, 2), (5, 4)],
        [(4, 2), (6, 2)],
        [(4, 2), (4, 2), (4, 2)],
        [(0, 0), (1e300, 0), (0, 1e300)],
        [(1e7, 0), (1e7 + 1, 0), (1e7, 1)],
        [(1, 1), (2, 2), (3, 3), (1, 1)],
    ]
    for pts in bad:
        h.probe.send_obstacle(1, pts)
    h.probe.send_obstacle(1, square(2, 2, 0.2), frame_id='odom')
    h.wait_for(lambda: h.planner.rejected.get('obstacles', 0) >= len(bad) + 1,
               'every bad replacement to be refused')
    barrier(h)
    assert h.planner.world.obstacles[1].polygon.equals_exact(held, 0.0)
    assert h.planner.plan_count <= plans + 2  # only the marker's add and removal
    assert crossing(points_of(h.probe.paths[-1]), [wall]) is None
    h.wait_for(lambda: h.probe.warnings('obstacles: dropped a message: obstacle 1'),
               'a warning naming the topic and the obstacle')


def test_odd_but_valid_obstacles_are_held_and_avoided(ros_harness):
    h = ros_harness(PlannerNode)
    h.connect()
    t = np.linspace(0.0, 2.0 * math.pi, 3000, endpoint=False)
    r = 1.2 * (1.0 + 0.25 * np.sin(5 * t))
    flower = list(zip(5.0 + r * np.cos(t), 3.0 + r * np.sin(t)))
    obstacles = {
        1: flower,                                                      # 3000 vertices
        2: [(20, 20), (21, 20), (21, 21)],                              # outside the bounds
        3: [(8, 4), (8, 4), (8.5, 4), (9, 4), (9, 5), (9, 5), (8, 5)],  # repeated, collinear
        4: [(1.5, 4), (2.5, 4), (2.5, 5.5), (1.5, 5.5), (1.5, 4)],      # closed ring
        5: [(9.5, 5.5), (12, 5.5), (12, 8), (9.5, 8)],                  # half outside
    }
    for oid, pts in obstacles.items():
        h.probe.send_obstacle(oid, pts)
    h.probe.send_start(0.5, 3.0)
    h.probe.send_goal(9.5, 3.0)
    points, _, diag = h.next_plan(0, lambda p, d: d['obstacle_count'] == '5', 'the plan')
    assert diag['status'] == 'ok', diag['reason']
    assert sorted(h.planner.world.obstacles) == [1, 2, 3, 4, 5]
    assert h.planner.rejected.get('obstacles', 0) == 0
    assert crossing(points, list(obstacles.values()), bounds=BOUNDS) is None


@pytest.mark.parametrize('cover, status', [
    ([(8.5, 2.5), (9.5, 2.5), (9.5, 3.5), (8.5, 3.5)], 'goal_in_collision'),
    ([(-1, -1), (11, -1), (11, 7), (-1, 7)], 'start_in_collision'),
])
def test_an_obstacle_covering_the_goal_or_everything_empties_the_plan(ros_harness, cover,
                                                                      status):
    h = ros_harness(PlannerNode)
    start_and_plan(h)
    n = len(h.probe.paths)
    h.probe.send_obstacle(77, cover)
    points, _, diag = h.next_plan(n, lambda p, d: d['status'] == status, status)
    assert len(points) == 0 and diag['_level'] == DiagnosticStatus.ERROR
    assert 'obstacle 77' in diag['reason']
    assert len(h.probe.paths[-1].poses) == 0, 'no path follows the empty one'
    n = len(h.probe.paths)
    h.probe.send_obstacle(77, [])
    points, _, diag = h.next_plan(n, lambda p, d: len(p) > 0, 'the plan after removal')
    assert diag['status'] == 'ok'


def test_bad_poses_on_every_pose_topic_are_dropped_and_the_start_kept(ros_harness):
    h = ros_harness(PlannerNode)
    start_and_plan(h, start=(1.0, 1.0), goal=(9.0, 5.0))
    bad_q = Quaternion(x=NAN, y=0.0, z=0.0, w=1.0)
    h.probe.start.publish(pose_msg(2.0, 2.0, orientation=bad_q))
    h.probe.send_start(2.0, 2.0, frame_id='odom')
    h.probe.send_start(-0.5, 2.0)
    h.probe.send_start(1e300, 2.0)
    cov = PoseWithCovarianceStamped()
    cov.header.frame_id = 'base_link'
    cov.pose.pose = pose_msg(3.0, 3.0).pose
    h.probe.initialpose.publish(cov)
    cov = PoseWithCovarianceStamped()
    cov.header.frame_id = 'map'
    cov.pose.pose = pose_msg(NAN, 3.0).pose
    h.probe.initialpose.publish(cov)
    h.probe.send_odom(4.0, 4.0, frame_id='odom')
    odom = Odometry()
    odom.header.frame_id = 'map'
    odom.pose.pose = pose_msg(4.0, 4.0, orientation=Quaternion(x=0.0, y=INF, z=0.0,
                                                               w=1.0)).pose
    h.probe.odom.publish(odom)
    h.probe.send_goal(9.0, 5.0, orientation=Quaternion(x=0.0, y=0.0, z=INF, w=1.0))
    h.probe.send_goal(9.0, 6.5)
    h.wait_for(lambda: h.planner.rejected.get('start_pose', 0) >= 4
               and h.planner.rejected.get('initialpose', 0) >= 2
               and h.planner.rejected.get('odom', 0) >= 2
               and h.planner.rejected.get('goal_pose', 0) >= 2, 'every bad pose counted')
    assert h.planner.world.start == (1.0, 1.0) and h.planner.world.goal == (9.0, 5.0)
    response = h.call(h.probe.replan)
    assert response.success, response.message
    points = points_of(h.probe.paths[-1])
    assert np.allclose(points[0], (1.0, 1.0)) and np.allclose(points[-1], (9.0, 5.0))
    text = ' '.join(m.msg for m in h.probe.logs)
    for topic in ('start_pose', 'initialpose', 'odom', 'goal_pose'):
        assert f'{topic}: dropped a message' in text, topic


def test_unknown_removals_change_nothing_and_one_id_replaced_many_times_is_one_obstacle(
        ros_harness):
    h = ros_harness(PlannerNode, obstacles_qos_depth=1000)
    start_and_plan(h)
    version = h.planner.world.version
    for oid in (123, -5, 2 ** 31 - 1, -2 ** 31):
        h.probe.send_obstacle(oid, [])
    barrier(h)
    assert h.planner.world.version == version + 2, 'only the marker add and removal count'
    last = None
    n = len(h.probe.paths)
    for k in range(300):  # one id wandering over the map; the last copy blocks the line
        x = 0.5 + (k * 0.37) % 9.0
        last = square(x, 5.3, 0.2) if k < 299 else square(5.0, 3.0, 0.5)
        h.probe.send_obstacle(8, last)
    points, _, diag = h.next_plan(
        n, lambda p, d: len(p) > 0 and crossing(p, [last]) is None, 'the plan around the last')
    assert diag['obstacle_count'] == '1' and list(h.planner.world.obstacles) == [8]
    assert h.planner.world.obstacles[8].polygon.equals(shapely.Polygon(last))


def test_ten_thousand_obstacles_are_all_held_and_the_plan_avoids_them(ros_harness):
    # Quiet period long enough that the flood gives one or two plans, not dozens.
    h = ros_harness(PlannerNode, obstacles_qos_depth=20000, plan_quiet_period=0.5,
                    plan_max_delay=10.0)
    h.connect()
    result = h.planner.set_parameters([Parameter('bounds', value=[0.0, 0.0, 20.0, 7.5])])[0]
    assert result.successful, result.reason
    h.probe.send_start(0.5, 1.0)
    h.probe.send_goal(19.5, 1.5)
    polygons = []
    for k in range(10000):  # a field of 200 x 50 small boxes above the robot's corridor
        x, y = 0.05 + 0.1 * (k % 200), 3.0 + 0.08 * (k // 200)
        polygons.append([(x, y), (x + 0.04, y), (x + 0.04, y + 0.03), (x, y + 0.03)])
    polygons.append([(9.5, 0.2), (10.5, 0.2), (10.5, 2.5), (9.5, 2.5)])  # across the corridor
    qos = QoSProfile(depth=len(polygons) + 10, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE)
    pub = h.probe_node.create_publisher(PolygonInstanceStamped, 'obstacles', qos)
    h.wait_for(lambda: pub.get_subscription_count() > 0, 'the publisher matched')
    # A well-behaved publisher: at most ~2000 messages in flight (Fast DDS caps a reader's
    # cache at 5000 samples whatever the depth, see the test of the storm).
    for k, pts in enumerate(polygons):
        pub.publish(obstacle_msg(k + 1, pts))
        if k % 500 == 499:
            h.wait_for(lambda k=k: len(h.planner.world.obstacles) >= k - 2000,
                       'the node to keep up')
    count = str(len(polygons))
    points, _, diag = h.next_plan(
        0, lambda p, d: d['obstacle_count'] == count and d['status'] != 'withdrawn',
        f'the plan with all {count} obstacles', timeout=120)
    assert diag['status'] == 'ok', diag['reason']
    assert len(h.planner.world.obstacles) == len(polygons)
    assert_free(points, polygons, bounds=[0.0, 0.0, 20.0, 7.5])
    response = h.call(h.probe.replan, timeout=120)
    assert response.success, response.message


# ---- faults -------------------------------------------------------------------------


def test_a_failing_solver_publishes_an_empty_path_and_reports_it(ros_harness, monkeypatch):
    h = ros_harness(PlannerNode)
    points, _, _ = start_and_plan(h)

    def failing(self, *args, **kwargs):
        return qp.QPSolution(np.full((self.n, 2), np.nan), 'numerical error', False,
                             float('nan'), 1)
    monkeypatch.setattr(qp.PathQP, 'solve', failing)
    blocker = square(5.0, 3.0, 0.5)
    assert crossing(points, [blocker]) is not None
    n = len(h.probe.paths)
    h.probe.send_obstacle(3, blocker)
    points, _, diag = h.next_plan(n, lambda p, d: d['status'] == 'solver_failed',
                                  'the failed replan')
    assert len(points) == 0 and diag['_level'] == DiagnosticStatus.ERROR
    assert 'numerical error' in diag['reason']
    for msg in h.probe.paths[n:]:   # nothing published since crosses the new obstacle
        assert not msg.poses or crossing(points_of(msg), [blocker]) is None
    h.wait_for(lambda: h.probe.warnings('solver_failed'), 'the error in the log')
    monkeypatch.undo()
    qp.POOL.clear()
    n = len(h.probe.paths)
    assert h.call(h.probe.replan).success
    points, _, diag = h.next_plan(n, lambda p, d: len(p) > 0, 'a plan once the solver works')
    assert crossing(points, [blocker]) is None


def test_a_planner_exception_is_reported_and_the_node_keeps_going(ros_harness, monkeypatch):
    h = ros_harness(PlannerNode)
    start_and_plan(h)
    real = ros_planning.plan

    def broken(*args, **kwargs):
        raise RuntimeError('injected planner bug')
    monkeypatch.setattr(ros_planning, 'plan', broken)
    n = len(h.probe.paths)
    response = h.call(h.probe.replan)
    assert not response.success and 'injected planner bug' in response.message
    points, _, diag = h.next_plan(n, what='the failed plan')
    assert len(points) == 0 and diag['_level'] == DiagnosticStatus.ERROR
    monkeypatch.setattr(ros_planning, 'plan', real)
    n = len(h.probe.paths)
    assert h.call(h.probe.replan).success
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'the next plan')


def test_an_obstacle_across_the_robot_from_odometry_stops_every_path(ros_harness):
    h = ros_harness(PlannerNode)
    points, _, _ = start_and_plan(h, obstacles=[(1, square(5.0, 3.0, 0.5))])
    here = points[len(points) // 3]
    h.probe.send_odom(*here)
    h.wait_for(lambda: h.planner.world.start == tuple(here), 'the odometry')
    n = len(h.probe.paths)
    robot = square(here[0], here[1], 0.3)
    h.probe.send_obstacle(2, robot)
    _, _, diag = h.next_plan(n, lambda p, d: d['status'] == 'start_in_collision',
                             'start_in_collision')
    assert 'obstacle 2' in diag['reason']
    response = h.call(h.probe.replan)   # asking again changes nothing
    assert not response.success and 'start_in_collision' in response.message, response.message
    for msg in h.probe.paths[n:]:
        assert not msg.poses, 'no path is published while the robot stands in an obstacle'
    n = len(h.probe.paths)
    h.probe.send_obstacle(2, [])
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'the plan after removal')
    assert np.allclose(points[0], here)


def test_a_tiny_time_budget_publishes_only_checked_paths(ros_harness):
    h = ros_harness(PlannerNode, time_budget=1e-6, initialization='straight')
    wall = square(5.0, 3.0, 1.0)
    h.connect()
    h.probe.send_obstacle(1, wall)
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    _, _, diag = h.next_plan(0, lambda p, d: d['obstacle_count'] == '1', 'the plan')
    assert 'time budget' in diag['reason']
    assert diag['status'] in ('ok', 'not_converged')
    for msg in h.probe.paths:
        if msg.poses:
            assert crossing(points_of(msg), [wall], bounds=BOUNDS) is None
    # the straight line through the wall is never the answer
    assert diag['status'] == 'not_converged' and not h.probe.paths[-1].poses


# ---- parameters ---------------------------------------------------------------------


def test_inconsistent_parameters_are_refused_together_and_plans_keep_the_old_values(
        ros_harness, tmp_path):
    h = ros_harness(PlannerNode)
    start_and_plan(h)
    node = h.planner
    not_yaml = tmp_path / 'broken.yaml'
    not_yaml.write_text('bounds: {min: [0, 0]\n  max: ][\n')
    cases = [
        ([('bounds', [0.0, 0.0, 0.0, 6.0])], 'bounds'),
        ([('bounds', [0.0, 6.0, 10.0, 6.0])], 'bounds'),
        ([('bounds', [0.0, 0.0, NAN, 6.0])], 'bounds'),
        ([('bounds', [0.0, 0.0, 1e300, 6.0])], 'bounds'),
        ([('weight_length', 0.0)], 'weight_length'),
        ([('num_waypoints', 0)], 'num_waypoints'),
        ([('time_budget', -1.0)], 'time_budget'),
        ([('plan_max_delay', 1e9)], 'plan_max_delay'),
        ([('scene_file', str(not_yaml))], 'broken.yaml'),
        ([('num_waypoints', 7), ('obstacle_model', 'hexagons')], 'obstacle_model'),
    ]
    for changes, word in cases:
        old = {name: node.get_parameter(name).value for name, _ in changes}
        results = node.set_parameters_atomically(
            [Parameter(name, value=value) for name, value in changes])
        assert not results.successful, changes
        assert word in results.reason, (word, results.reason)
        for name, value in old.items():
            assert node.get_parameter(name).value == value
    n = len(h.probe.paths)
    assert h.call(h.probe.replan).success
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'a plan with the old values')
    assert len(points) == 52, 'num_waypoints stayed 50'
    assert node.world.settings.bounds.as_list() == BOUNDS


def test_bounds_that_leave_out_the_goal_give_an_error_not_a_path(ros_harness):
    h = ros_harness(PlannerNode)
    start_and_plan(h, obstacles=[(1, square(5.0, 3.0, 0.5))])
    n = len(h.probe.paths)
    # The goal is the node's state, not a parameter: the change is accepted, and the plan
    # that follows says that the goal lies outside the bounds.
    result = h.planner.set_parameters([Parameter('bounds', value=[0.0, 0.0, 8.0, 6.0])])[0]
    assert result.successful, result.reason
    points, _, diag = h.next_plan(n, lambda p, d: d['status'] != 'ok', 'the failed plan')
    assert len(points) == 0 and diag['_level'] == DiagnosticStatus.ERROR
    assert diag['status'] == 'invalid_scene'
    assert 'goal' in diag['reason'] and 'outside the bounds' in diag['reason'], diag['reason']
    assert list(h.planner.world.obstacles) == [1], 'the obstacles are kept'
    result = h.planner.set_parameters([Parameter('bounds', value=BOUNDS)])[0]
    assert result.successful
    n = len(h.probe.paths)
    points, _, _ = h.next_plan(n, lambda p, d: len(p) > 0, 'the plan in the old bounds')


# ---- load ---------------------------------------------------------------------------


def _rss_kib():
    with open('/proc/self/status') as handle:
        for line in handle:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return 0


class Storm:
    """
    A publisher in its own thread: obstacle messages at about ``rate`` per s until stopped.

    After :meth:`stop` it sends one more message for every id, so the final state is the
    storm's whatever was cleared meanwhile, and ends. ``limit`` caps a storm nobody stops.
    """

    def __init__(self, node, rate, ids=400, limit=40000):
        qos = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        self.pub = node.create_publisher(PolygonInstanceStamped, 'obstacles', qos)
        self.rate, self.ids, self.limit = rate, ids, limit
        self.sent = 0
        self.final = {}      # id -> the last polygon sent (absent when last removed)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def stop(self):
        """End the storm after one more message for every id."""
        self._stop.set()

    def message(self, k):
        oid = k % self.ids
        if k % 97 == 13:      # now and then a removal
            return oid, []
        col, row = oid % 50, oid // 50
        y = 0.3 + 0.25 * (row % 4) + (0.0 if row < 4 else 4.4)  # two bands off y = 3
        x = 0.15 + 0.195 * col + 0.002 * ((k // self.ids) % 5)
        return oid, square(x, y, 0.06)

    def _run(self):
        import time
        begin = time.monotonic()
        k, end = 0, self.limit
        while k < end:
            if self._stop.is_set() and end == self.limit:
                end = min(end, k + self.ids)
            oid, pts = self.message(k)
            self.pub.publish(obstacle_msg(oid, pts))
            if pts:
                self.final[oid] = pts
            else:
                self.final.pop(oid, None)
            k += 1
            self.sent = k
            if k % 20 == 0:   # pace: k messages should take k / rate seconds
                ahead = k / self.rate - (time.monotonic() - begin)
                if ahead > 0:
                    time.sleep(ahead)


def test_a_storm_of_obstacles_keeps_the_node_responsive_bounded_and_complete(ros_harness):
    h = ros_harness(PlannerNode, obstacles_qos_depth=10000, plan_quiet_period=0.05,
                    plan_max_delay=0.3)
    start_and_plan(h, start=(0.3, 3.0), goal=(9.7, 3.0))
    # The storm goes on until both services have answered (a starved service fails its
    # call's timeout), so "answered during the storm" holds by construction, not by a
    # wall-clock window; the replies' latency is counted in storm messages.
    storm = Storm(h.probe_node, rate=800)
    h.wait_for(lambda: storm.pub.get_subscription_count() > 0, 'the storm publisher matched')
    rss_before = _rss_kib()
    plans_before = h.planner.plan_count
    storm.thread.start()
    h.wait_for(lambda: storm.sent >= 1000, 'the storm to be under way')
    asked = storm.sent
    response = h.call(h.probe.replan)
    answered = storm.sent
    cleared = h.call(h.probe.clear)   # the input callbacks answer too
    cleared_at = storm.sent
    storm.stop()
    assert storm.thread.is_alive(), 'the storm was still on when both replies came'
    assert response.success and 'plan ok' in response.message, response.message
    assert cleared.success and cleared.message.startswith('cleared '), cleared.message
    print(f'replies after {answered - asked} and {cleared_at - answered} storm messages')
    storm.thread.join(timeout=60.0)
    assert not storm.thread.is_alive() and storm.sent >= cleared_at + storm.ids
    # a marker on the storm's own writer: once it is held, every storm message was handled
    storm.pub.publish(obstacle_msg(5000, square(9.9, 0.1, 0.02)))
    h.wait_for(lambda: 5000 in h.planner.world.obstacles, 'the marker after the storm', timeout=60)
    storm.pub.publish(obstacle_msg(5000, []))
    h.wait_for(lambda: 5000 not in h.planner.world.obstacles, 'the marker removal')
    final = storm.final
    held = h.planner.world.obstacles
    assert set(held) == set(final), 'every id ends as its last message said'
    for oid, pts in final.items():
        assert held[oid].polygon.hausdorff_distance(shapely.Polygon(pts)) < 1e-6, oid
    # the plan once the storm is over accounts for every obstacle
    h.wait_for(lambda: h.planner.world.planned, 'the replan')
    n = len(h.probe.paths)
    assert h.call(h.probe.replan).success
    points, _, diag = h.next_plan(n, lambda p, d: d['trigger'] == '~/replan', 'the last plan')
    assert diag['status'] == 'ok' and diag['obstacle_count'] == str(len(final))
    assert_free(points, list(final.values()))
    h.wait_for(lambda: len(h.probe.diagnostics) and h.planner.world.planned,
               'the node to be idle')
    assert np.array_equal(points_of(h.probe.paths[-1]), points), 'it is the latest plan'
    plans = h.planner.plan_count - plans_before
    assert 1 <= plans <= storm.sent // 30, f'{plans} plans for {storm.sent} messages'
    grown_mib = (_rss_kib() - rss_before) / 1024.0
    assert grown_mib < 300, f'resident memory grew by {grown_mib:.0f} MiB in the storm'
    assert max(h.planner.world.backlog()) <= storm.ids


def test_rapid_goals_from_another_thread_never_publish_a_stale_plan(ros_harness, monkeypatch):
    # Some obstacles so every plan takes a while and goals land while plans run.
    field = [(k + 1, square(1.0 + 0.8 * (k % 10), 0.8 + 1.1 * (k // 10), 0.15))
             for k in range(40)]
    h = ros_harness(PlannerNode, plan_quiet_period=0.0, plan_max_delay=0.0)
    start_and_plan(h, start=(0.2, 0.2), goal=(9.8, 5.8), obstacles=field)
    log = GoalLog(h.planner.world, monkeypatch)
    goals = [(9.8 - 0.07 * k, 5.8 - 0.04 * (k % 30)) for k in range(120)]
    n = len(h.probe.paths)

    def send():
        import time
        for g in goals:
            h.probe.send_goal(*g)
            time.sleep(0.004)
    sender = threading.Thread(target=send, daemon=True)
    sender.start()
    sender.join(timeout=30.0)
    h.next_plan(n, lambda p, d: len(p) > 0 and np.allclose(p[-1], goals[-1]),
                'the plan to the last goal')
    assert h.call(h.probe.replan).success
    # the rule itself: after a newer goal was taken, no plan for an older one went out
    assert log.stale_publications() == [], 'a plan for a superseded goal was published'
    sent = set(goals)
    assert all(goal in sent for goal in log.publications())
    for msg in h.probe.paths[n:]:
        if msg.poses:
            assert crossing(points_of(msg), [p for _, p in field], bounds=BOUNDS) is None
    assert np.allclose(points_of(h.probe.paths[-1])[-1], goals[-1])
