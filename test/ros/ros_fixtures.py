"""
A fresh rclpy context per test: the planner node, a probe node, one executor, clean teardown.

The probe node plays the other side of every topic and service (:class:`Probe`); tests
wait on conditions with :meth:`Harness.wait_for` (a timeout, never a sleep-and-hope).
Messages and checks shared by the node tests live here too.
"""
import math
import pathlib
import threading
import time

import cfs_planner.ros.planning as ros_planning
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import (Point32, PolygonInstanceStamped, PoseStamped,
                               PoseWithCovarianceStamped, Quaternion)
from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import Log
import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
import shapely
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

REPO = pathlib.Path(__file__).resolve().parents[2]
SEED_SCENE = REPO / 'config' / 'scenes' / 'seed.yaml'

# Small delays keep the tests quick; the defaults (0.05 s / 0.5 s) behave the same, slower.
# The Path carries the planned waypoints only (the node's default adds a pose every 0.05 m;
# test_path_resolution_node checks that), so the tests can count and compare waypoints.
FAST = {'plan_quiet_period': 0.02, 'plan_max_delay': 0.3, 'path_resolution': 0.0}
TIMEOUT = 30.0

# Transient local like the planner's latched topics; deep, so the probe misses no plan.
LATCHED = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
BURST = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                   reliability=ReliabilityPolicy.RELIABLE)


def other_domain_id(domain_id):
    """Return a valid ROS domain id (0..232) other than ``domain_id``, far from it."""
    return (int(domain_id) + 117) % 233


def square(cx, cy, half):
    """Return the corners (CCW) of the axis-aligned square of centre (cx, cy)."""
    return [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half),
            (cx - half, cy + half)]


def obstacle_msg(oid, points, frame_id='map'):
    """Build a PolygonInstanceStamped; no points means "remove this id"."""
    msg = PolygonInstanceStamped()
    msg.header.frame_id = frame_id
    msg.polygon.id = int(oid)
    msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in points]
    return msg


def quaternion_yaw(yaw):
    """Return a Quaternion rotating by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_msg(x, y, yaw=0.0, frame_id='map', orientation=None):
    """Build a PoseStamped at (x, y) facing ``yaw`` (or with ``orientation``)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.pose.position.x = float(x)
    msg.pose.position.y = float(y)
    msg.pose.orientation = orientation if orientation is not None else quaternion_yaw(yaw)
    return msg


def points_of(path_msg):
    """Return the (M, 2) waypoints of a Path."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in path_msg.poses],
                    dtype=float).reshape(-1, 2)


def yaw_of(q):
    """Return the yaw of a geometry_msgs Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def diag_values(msg):
    """Return the key values of the first status of a DiagnosticArray."""
    return {kv.key: kv.value for kv in msg.status[0].values}


def crossing(path, polygons, radius=0.0, bounds=None):
    """
    Return a description of the first collision of ``path`` with ``polygons``, or None.

    Independent of the planner's checker: a segment may touch an obstacle's boundary
    (radius 0) but not meet its interior shrunk by 1e-7 m; with a radius it must keep that
    distance (less 1e-7). Every point must lie in ``bounds`` ([min_x, min_y, max_x, max_y]).
    """
    path = np.asarray(path, dtype=float)
    assert len(path) >= 2, 'a plan has at least a start and a goal'
    assert np.all(np.isfinite(path)), 'a plan has finite points'
    if bounds is not None:
        lo, hi = np.array(bounds[:2]) - 1e-7, np.array(bounds[2:]) + 1e-7
        if np.any(path < lo) or np.any(path > hi):
            return 'a point lies outside the bounds'
    for i in range(len(path) - 1):
        seg = shapely.LineString(path[i:i + 2]) if np.any(path[i] != path[i + 1]) \
            else shapely.Point(path[i])
        for k, poly in enumerate(polygons):
            poly = shapely.Polygon(poly) if not hasattr(poly, 'geom_type') else poly
            if radius > 0:
                if seg.distance(poly) < radius - 1e-7:
                    return f'segment {i} passes within the radius of polygon {k}'
            elif seg.intersects(poly.buffer(-1e-7)):
                return f'segment {i} {path[i].tolist()}->{path[i + 1].tolist()} enters ' \
                       f'polygon {k}'
    return None


class SlowPlanner:
    """The real planner, called after the test has had its say (to land messages mid-plan)."""

    def __init__(self, real):
        self.real = real
        self.started = threading.Event()
        self.release = threading.Event()
        self.scenes = []

    @classmethod
    def installed(cls, monkeypatch) -> 'SlowPlanner':
        """Put one in place of the node's planner (``cfs_planner.ros.planning.plan``)."""
        slow = cls(ros_planning.plan)
        monkeypatch.setattr(ros_planning, 'plan', slow)
        return slow

    def __call__(self, scene, config=None, warm_start=None):
        self.scenes.append(scene)
        self.started.set()
        assert self.release.wait(20.0), 'the test never released the plan'
        return self.real(scene, config, warm_start=warm_start)


class GoalLog:
    """
    Record, in the World's own order, each goal the node takes and each plan it publishes.

    Wraps the World's public ``set_goal`` and ``finish`` with one lock, so the log's order is
    the order in which the node made the changes and the decisions.
    """

    def __init__(self, world, monkeypatch):
        self.events = []   # ('goal', (x, y)) or ('publish', snapshot goal, points)
        lock = threading.Lock()
        set_goal, finish = world.set_goal, world.finish

        def logged_set_goal(xy, orientation=None):
            with lock:
                result = set_goal(xy, orientation)
                self.events.append(('goal', (float(xy[0]), float(xy[1]))))
            return result

        def logged_finish(snap, path):
            with lock:
                verdict = finish(snap, path)
                if verdict.publish:
                    self.events.append(('publish', snap.goal, len(path)))
            return verdict
        monkeypatch.setattr(world, 'set_goal', logged_set_goal)
        monkeypatch.setattr(world, 'finish', logged_finish)

    def stale_publications(self):
        """Return the publications made for a goal older than the newest one received."""
        stale, newest = [], None
        for event in list(self.events):
            if event[0] == 'goal':
                newest = event[1]
            elif event[1] != newest:
                stale.append((event[1], newest))
        return stale

    def publications(self):
        """Return the goals of the plans published, in order."""
        return [event[1] for event in list(self.events) if event[0] == 'publish']


class Probe:
    """The test's side of every topic and service of the planner node."""

    def __init__(self, node, planner_name='cfs_planner'):
        self.node = node
        self.paths = []
        self.diagnostics = []
        self.markers = []
        self.static_markers = []
        self.logs = []
        self.obstacles = node.create_publisher(PolygonInstanceStamped, 'obstacles', BURST)
        self.start = node.create_publisher(PoseStamped, 'start_pose', 10)
        self.initialpose = node.create_publisher(PoseWithCovarianceStamped, 'initialpose', 10)
        self.goal = node.create_publisher(PoseStamped, 'goal_pose', 10)
        self.odom = node.create_publisher(Odometry, 'odom', 10)
        node.create_subscription(Path, 'plan', self.paths.append, LATCHED)
        node.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 100)
        node.create_subscription(MarkerArray, f'/{planner_name}/markers', self.markers.append,
                                 LATCHED)
        node.create_subscription(MarkerArray, f'/{planner_name}/static_markers',
                                 self.static_markers.append, LATCHED)
        node.create_subscription(Log, '/rosout', self.logs.append, 1000)
        self.replan = node.create_client(Trigger, f'/{planner_name}/replan')
        self.clear = node.create_client(Trigger, f'/{planner_name}/clear_obstacles')

    def send_obstacle(self, oid, points, frame_id='map'):
        self.obstacles.publish(obstacle_msg(oid, points, frame_id))

    def send_start(self, x, y, frame_id='map'):
        self.start.publish(pose_msg(x, y, frame_id=frame_id))

    def send_initialpose(self, x, y):
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = 'map'
        msg.pose.pose = pose_msg(x, y).pose
        self.initialpose.publish(msg)

    def send_goal(self, x, y, yaw=0.0, frame_id='map', orientation=None):
        self.goal.publish(pose_msg(x, y, yaw, frame_id, orientation))

    def send_odom(self, x, y, frame_id='map'):
        msg = Odometry()
        msg.header.frame_id = frame_id
        msg.pose.pose = pose_msg(x, y).pose
        self.odom.publish(msg)

    def warnings(self, text):
        """Return the /rosout lines of the planner containing ``text``."""
        return [m.msg for m in self.logs if m.name.endswith('cfs_planner') and text in m.msg]


class Harness:
    """One rclpy context with a node under test and a probe node in one executor."""

    def __init__(self, node_factory=None, parameters=None):
        self.context = Context()
        rclpy.init(context=self.context)
        self.nodes = []
        self.executor = MultiThreadedExecutor(num_threads=4, context=self.context)
        self.planner = None
        if node_factory is not None:
            overrides = [Parameter(k, value=v) for k, v in {**FAST, **(parameters or {})}
                         .items()]
            self.planner = node_factory(context=self.context, parameter_overrides=overrides)
            self.add(self.planner)
        self.probe_node = rclpy.create_node('probe', context=self.context)
        self.add(self.probe_node)
        self.probe = Probe(self.probe_node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # the context was shut down under the executor at teardown
            if self.context.ok():
                raise

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)

    def wait_for(self, condition, what, timeout=TIMEOUT):
        """Poll ``condition`` until true; fail naming ``what`` after ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            value = condition()
            if value:
                return value
            time.sleep(0.01)
        raise AssertionError(f'timed out after {timeout:g} s waiting for {what}')

    def connect(self):
        """Wait until every probe publisher and subscription is matched with the planner."""
        p = self.probe
        for pub in (p.obstacles, p.start, p.initialpose, p.goal, p.odom):
            self.wait_for(lambda pub=pub: pub.get_subscription_count() > 0,
                          f'a subscriber on {pub.topic_name}')
        for topic in ('/plan', '/diagnostics'):
            self.wait_for(lambda t=topic: self.probe_node.count_publishers(t) > 0,
                          f'a publisher on {topic}')
        self.wait_for(lambda: p.replan.service_is_ready() and p.clear.service_is_ready(),
                      'the planner services')

    def call(self, client, timeout=TIMEOUT):
        """Call a Trigger service and return its response."""
        future = client.call_async(Trigger.Request())
        self.wait_for(future.done, f'a response from {client.srv_name}', timeout)
        return future.result()

    def first_plan(self, start, goal):
        """Connect, send a start and a goal, and wait for the first non-empty plan."""
        self.connect()
        self.probe.send_start(*start)
        self.probe.send_goal(*goal)
        return self.next_plan(0, lambda path, diag: len(path) > 0, 'the first plan')

    def next_plan(self, after, condition=lambda path, diag: True, what='a plan',
                  timeout=TIMEOUT):
        """
        Wait for a plan published after the first ``after`` plans that meets ``condition``.

        Returns (points, Path, diagnostic values) of the first such plan, and checks the
        diagnostic that followed it.
        """
        def found():
            for i in range(after, len(self.probe.paths)):
                diag = self._diagnostic_for(i)
                if diag is not None and condition(points_of(self.probe.paths[i]), diag):
                    return i, diag
            return None
        i, diag = self.wait_for(found, what, timeout)
        msg = self.probe.paths[i]
        return points_of(msg), msg, diag

    def _diagnostic_for(self, index):
        # Every published Path is followed by one diagnostic (plans and withdrawals).
        plans = [d for d in self.probe.diagnostics
                 if d.status and d.status[0].name.endswith(': plan')]
        if len(plans) <= index:
            return None
        status = plans[index].status[0]
        values = diag_values(plans[index])
        assert int(values['num_points']) == len(self.probe.paths[index].poses), \
            'plans and diagnostics out of step'
        values['_level'] = status.level
        values['_message'] = status.message
        return values

    def close(self):
        self.executor.shutdown(timeout_sec=5.0)
        self._thread.join(timeout=5.0)
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)
