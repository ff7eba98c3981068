"""
The ROS 2 node ``cfs_planner``: obstacles and poses in, a collision-free nav_msgs/Path out.

A thin adapter over the planning core. Messages are checked and turned into core values
(:mod:`cfs_planner.ros.convert`); the world is marked changed, and the planning callback
group plans once the changes have settled (``plan_quiet_period``: a one-shot wake timer,
armed by the first change of a burst, fires that long after the last one) or have waited
``plan_max_delay`` (a 20 ms tick, which also withdraws plans that new obstacles cross), so
a burst of obstacle messages gives a few plans, the last one with every obstacle. The core
(:func:`cfs_planner.core.planner.plan`) does all the planning and guarantees that an ok path is
collision-free; the node only publishes.

Safety rules kept here:

* a failed plan publishes an EMPTY Path (nobody follows a plan that crosses an obstacle);
* a plan is published only for the newest goal (a plan for a superseded goal is dropped);
* an obstacle that arrives while a plan runs, or after the plan was published, is checked
  against that plan; if it crosses it, the plan is not published, or is withdrawn (an
  empty Path and a WARN diagnostic with status ``withdrawn``) until the replan.

Input rules: a message with a non-empty ``header.frame_id`` other than ``frame_id`` is
refused (no TF); NaN, infinite or huge (> 1e6 m) numbers, polygons with fewer than three
distinct points or no area, and poses outside the bounds are dropped with a warning per
topic at most every ``WARN_PERIOD`` seconds (the count of the others is in the next one);
a self-intersecting polygon is repaired with shapely's ``make_valid`` and the log says so.
A goal's zero quaternion is taken as the identity, with a warning; a non-unit one is
normalised. Obstacles already held are never disturbed by a bad message.
"""
from dataclasses import dataclass
import math
import threading
import time
from typing import Dict, Optional, Tuple

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import INITIALIZATIONS, OBSTACLE_MODELS, PlannerConfig
from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.core.planner import plan
from cfs_planner.core.scene import Bounds, make_obstacle, Obstacle, Scene, SceneError
from cfs_planner.core.scene_file import load_scene_file
import cfs_planner.ros.convert as ros_convert
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PolygonInstanceStamped, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'cfs_planner'
# How often the planning timer looks for settled changes (s).
TICK_PERIOD = 0.02
# Shortest period of the wake timer (s): with plan_quiet_period 0 a change wakes the planner
# this soon.
MIN_WAKE_PERIOD = 0.0005
# When the wake timer finds a ~/replan planning, it looks again this much later (s).
BUSY_RETRY = 0.005
# A bad message on one topic is reported at most this often (s); the rest are counted.
WARN_PERIOD = 2.0
# Largest plan_quiet_period / plan_max_delay accepted (s).
MAX_DELAY = 60.0


def _float_range(lo, hi):
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def _int_range(lo, hi):
    return [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]


# The planner's own defaults, so the node and the library cannot drift apart.
_DEFAULT = PlannerConfig()

# name: (default, description, descriptor extras). Ranges are checked by rclpy before our
# validation callback; everything else (bounds shape, enums, files) by the callback.
PARAMETERS = {
    'frame_id': ('map', 'Planning frame. Messages whose non-empty header.frame_id differs are '
                 'refused (no TF lookup); the Path and markers are stamped with it.', {}),
    'bounds': ([0.0, 0.0, 10.0, 6.0], 'The closed rectangle the robot stays in, [min_x, '
               'min_y, max_x, max_y] (m); min below max. Ignored when scene_file is set '
               "(the file's bounds are used).", {}),
    'scene_file': ('', 'Optional scene YAML (cfs_planner.core.scene_file format) giving the '
                   'bounds and static obstacles; they stay through ~/clear_obstacles. Its start, '
                   'goal and robot_radius are ignored. Empty: none.', {}),
    'robot_radius': (0.0, 'Radius of the disc robot (m).',
                     {'floating_point_range': _float_range(0.0, 100.0)}),
    'num_waypoints': (_DEFAULT.num_waypoints, 'Interior waypoints between start and goal.',
                      {'integer_range': _int_range(1, 10000)}),
    'weight_length': (_DEFAULT.weight_length,
                      'Objective weight a of the path length term (> 0).',
                      {'floating_point_range': _float_range(0.0, 1e6)}),
    'weight_reference': (_DEFAULT.weight_reference,
                         'Objective weight b of the distance to the reference path.',
                         {'floating_point_range': _float_range(0.0, 1e6)}),
    'weight_smoothness': (_DEFAULT.weight_smoothness,
                          'Objective weight c of the second differences (smoothness).',
                          {'floating_point_range': _float_range(0.0, 1e6)}),
    'obstacle_model': (_DEFAULT.obstacle_model,
                       'How obstacles enter the CFS loop: polygon (exact convex '
                       "pieces) or circle (the seed paper's circles).",
                       {'additional_constraints': 'one of ' + ', '.join(OBSTACLE_MODELS)}),
    'initialization': (_DEFAULT.initialization,
                       'Initial path: global (visibility graph, finds the way '
                       "around obstacles) or straight (the seed paper's straight line).",
                       {'additional_constraints': 'one of ' + ', '.join(INITIALIZATIONS)}),
    'max_iterations': (_DEFAULT.max_iterations, 'CFS iterations (one QP each) per plan.',
                       {'integer_range': _int_range(1, 10000)}),
    'tolerance': (_DEFAULT.tolerance, 'Stop when the relative cost decrease falls below this.',
                  {'floating_point_range': _float_range(0.0, 1.0)}),
    'time_budget': (0.0, 'Time budget of one plan (s); 0 means none.',
                    {'floating_point_range': _float_range(0.0, 3600.0)}),
    'plan_quiet_period': (0.05, 'Plan once no change has arrived for this long (s), so a '
                          'burst of messages gives one plan.',
                          {'floating_point_range': _float_range(0.0, MAX_DELAY)}),
    'plan_max_delay': (0.5, 'Plan at the latest this long after the first unplanned change '
                       '(s), even while a storm of messages goes on.',
                       {'floating_point_range': _float_range(0.0, MAX_DELAY)}),
    'publish_markers': (True, 'Publish ~/markers (RViz) after every plan.', {}),
    'odom_topic': ('odom', 'nav_msgs/Odometry topic tracking the current pose (must be in '
                   'frame_id); empty disables it. Read at start-up only.', {'read_only': True}),
    'obstacles_qos_depth': (100, 'Keep-last depth of the reliable obstacles subscription: the '
                            'largest burst absorbed while the node is busy. Read at start-up '
                            'only.', {'read_only': True,
                                      'integer_range': _int_range(1, 1000000)}),
}


@dataclass(frozen=True)
class Settings:
    """Everything the parameters decide, validated together."""

    frame_id: str
    bounds: Bounds
    robot_radius: float
    config: PlannerConfig
    quiet_period: float
    max_delay: float
    publish_markers: bool
    static: Tuple[Obstacle, ...] = ()
    scene_file: str = ''

    @property
    def static_ids(self) -> frozenset:
        """Ids of the static obstacles (topic obstacles may not take them)."""
        return frozenset(ob.id for ob in self.static)


def settings_from(values: Dict[str, object]) -> Settings:
    """Build Settings from parameter values; raise ValueError naming the parameter."""
    frame_id = str(values['frame_id'])
    if not frame_id.strip('/'):
        raise ValueError('frame_id: must not be empty')
    frame_id = frame_id.lstrip('/')
    static: Tuple[Obstacle, ...] = ()
    scene_file = str(values['scene_file'])
    if scene_file:
        loaded = load_scene_file(scene_file, repair=True)
        if loaded.frame_id and loaded.frame_id.lstrip('/') != frame_id:
            raise ValueError(f'scene_file: {scene_file} is in frame {loaded.frame_id!r}, '
                             f'but frame_id is {frame_id!r}')
        bounds = loaded.bounds
        static = tuple(loaded.obstacles)
    else:
        raw = list(values['bounds'])
        if len(raw) != 4:
            raise ValueError(f'bounds: expected [min_x, min_y, max_x, max_y], got {raw}')
        try:
            bounds = Bounds(*raw)
        except SceneError as err:
            raise ValueError(str(err)) from None
    budget = float(values['time_budget'])
    try:
        config = PlannerConfig(
            num_waypoints=int(values['num_waypoints']),
            weight_length=float(values['weight_length']),
            weight_reference=float(values['weight_reference']),
            weight_smoothness=float(values['weight_smoothness']),
            obstacle_model=str(values['obstacle_model']),
            initialization=str(values['initialization']),
            max_iterations=int(values['max_iterations']),
            tolerance=float(values['tolerance']),
            time_budget=budget if budget > 0 else None,
        ).validate()
    except TypeError as err:
        raise ValueError(str(err)) from None
    radius = float(values['robot_radius'])
    if not math.isfinite(radius) or radius < 0:
        raise ValueError(f'robot_radius: must be a finite number >= 0, got {radius}')
    quiet = float(values['plan_quiet_period'])
    delay = float(values['plan_max_delay'])
    for name, value in (('plan_quiet_period', quiet), ('plan_max_delay', delay)):
        if not math.isfinite(value) or not 0.0 <= value <= MAX_DELAY:
            raise ValueError(f'{name}: must be in [0, {MAX_DELAY:g}] s, got {value}')
    return Settings(frame_id, bounds, radius, config, quiet, delay,
                    bool(values['publish_markers']), static, scene_file)


def coerce_parameters(params):
    """
    Return ``params`` with integers given to double parameters turned into doubles.

    ``ros2 param set /cfs_planner robot_radius 1`` and ``robot_radius: 1`` in a params file
    give integers; the declared type is double, and rclpy alone would refuse them.
    """
    out = []
    for p in params:
        default = PARAMETERS.get(p.name, (None,))[0]
        if isinstance(default, float) and p.type_ == Parameter.Type.INTEGER:
            p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
        elif isinstance(default, list) and p.type_ == Parameter.Type.INTEGER_ARRAY:
            p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        out.append(p)
    return out


@dataclass(frozen=True)
class _Snapshot:
    """What one plan was made from."""

    goal_seq: int
    start: Tuple[float, float]
    goal: Tuple[float, float]
    goal_orientation: Optional[ros_convert.Quat]
    static: Tuple[Obstacle, ...]
    dynamic: Tuple[Obstacle, ...]
    settings: Settings
    warm_start: Optional[np.ndarray]


class PlannerNode(Node):
    """Subscribes to obstacles, poses and goals; publishes the CFS plan, markers, diagnostics."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # Integers for double parameters (launch files, params files, -p x:=1) are doubles.
        overrides = getattr(self, '_parameter_overrides', None)
        if isinstance(overrides, dict):
            for p in coerce_parameters([overrides[n] for n in PARAMETERS if n in overrides]):
                overrides[p.name] = p
        for name, (default, description, extras) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                name=name, description=description, **extras))
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self._settings = settings_from(values)  # invalid start-up values raise here
        self._static_ids = self._settings.static_ids
        self._log_static(self._settings)

        self._lock = threading.Lock()
        self._dynamic: Dict[int, Obstacle] = {}
        self._start: Optional[Tuple[float, float]] = None
        self._goal: Optional[Tuple[float, float]] = None
        self._goal_orientation: Optional[ros_convert.Quat] = None
        self._goal_seq = 0
        self._version = 0           # bumped by every change that calls for a plan
        self._planned_version = 0   # the version the last plan was made from
        self._first_change: Optional[float] = None
        self._last_change = 0.0
        self._added_during_plan: Dict[int, Obstacle] = {}
        self._added_since_check: Dict[int, Obstacle] = {}
        self._published = np.zeros((0, 2))
        self._warm: Optional[np.ndarray] = None
        self._warned: Dict[str, Tuple[float, int]] = {}
        self.rejected: Dict[str, int] = {}   # dropped messages per topic (introspection)
        self.plan_count = 0

        self._plan_group = MutuallyExclusiveCallbackGroup()
        self._input_group = MutuallyExclusiveCallbackGroup()
        # ~/replan has a group of its own and priority over the planning tick, so a storm of
        # changes (the tick planning back to back) cannot starve it; one mutex keeps plans
        # from overlapping.
        self._replan_group = MutuallyExclusiveCallbackGroup()
        self._plan_mutex = threading.Lock()
        self._replans_waiting = 0
        depth = int(self.get_parameter('obstacles_qos_depth').value)
        obstacles_qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST,
                                   reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        group = {'callback_group': self._input_group}
        self.create_subscription(PolygonInstanceStamped, 'obstacles', self._on_obstacle,
                                 obstacles_qos, **group)
        self.create_subscription(PoseStamped, 'start_pose',
                                 lambda m: self._on_start(m.header, m.pose, 'start_pose'),
                                 10, **group)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose',
                                 lambda m: self._on_start(m.header, m.pose.pose, 'initialpose'),
                                 10, **group)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, 10, **group)
        odom_topic = str(self.get_parameter('odom_topic').value)
        if odom_topic:
            self.create_subscription(Odometry, odom_topic, self._on_odom, 10, **group)
        self._path_pub = self.create_publisher(Path, 'plan', latched)
        self._marker_pub = self.create_publisher(MarkerArray, '~/markers', latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/replan', self._on_replan,
                            callback_group=self._replan_group)
        # Its own group: a storm on obstacles keeps the input group busy (state is locked).
        self.create_service(Trigger, '~/clear_obstacles', self._on_clear,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._timer = self.create_timer(TICK_PERIOD, self._on_tick,
                                        callback_group=self._plan_group)
        # A one-shot timer, armed by the first change of a burst, that fires one quiet period
        # after the last change (it re-arms itself while changes keep coming), so a settled
        # change is planned at once rather than at the next tick (the tick still handles
        # plan_max_delay during a storm of changes).
        period = 1e-9 * self._wake_period_ns(self._settings.quiet_period)
        self._wake = self.create_timer(period, self._on_wake, callback_group=self._plan_group,
                                       autostart=False)
        self.add_pre_set_parameters_callback(coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'ready: frame {self._settings.frame_id}, bounds {self._settings.bounds.as_list()}, '
            f'{len(self._settings.static)} static obstacles; waiting for start_pose/initialpose'
            f'{"/" + odom_topic if odom_topic else ""} and goal_pose')

    # ---- parameters -----------------------------------------------------------------

    def _validate_parameters(self, params) -> SetParametersResult:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        for p in params:
            values[p.name] = p.value
        try:
            settings = settings_from(values)
            with self._lock:
                clash = sorted(settings.static_ids & self._dynamic.keys())
            if clash:
                raise ValueError(f'scene_file: static obstacle ids {clash} are held from the '
                                 f'obstacles topic; remove them or call ~/clear_obstacles '
                                 f'first')
        except ValueError as err:
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        try:
            settings = settings_from(values)
        except ValueError as err:  # the file changed between validation and now
            self.get_logger().error(f'parameter change not applied: {err}')
            return
        if settings.scene_file != self._settings.scene_file:
            self._log_static(settings)
        with self._lock:
            clash = sorted(settings.static_ids & self._dynamic.keys())
            for oid in clash:  # arrived between validation and now: the static map wins
                del self._dynamic[oid]
            self._settings = settings
            self._static_ids = settings.static_ids
            self._warm = None  # a different problem: do not warm-start from the old plan
            self._touch()
        if clash:
            self.get_logger().warning(f'scene_file: its obstacles {clash} replace the topic '
                                      f'obstacles with the same ids')
        names = ', '.join(p.name for p in params)
        self.get_logger().info(f'parameters changed ({names}); they apply from the next plan')

    def _log_static(self, settings: Settings) -> None:
        if not settings.scene_file:
            return
        repaired = [ob.id for ob in settings.static if ob.repaired]
        self.get_logger().info(
            f'scene_file {settings.scene_file}: bounds {settings.bounds.as_list()}, '
            f'{len(settings.static)} static obstacles'
            + (f' (repaired self-intersecting: {repaired})' if repaired else ''))

    # ---- input ----------------------------------------------------------------------

    def _warn(self, topic: str, problem: str) -> None:
        """Log a dropped message, at most once per WARN_PERIOD per topic."""
        now = time.monotonic()
        self.rejected[topic] = self.rejected.get(topic, 0) + 1
        last, suppressed = self._warned.get(topic, (-math.inf, 0))
        if now - last < WARN_PERIOD:
            self._warned[topic] = (last, suppressed + 1)
            return
        more = f' ({suppressed} more dropped since the last warning)' if suppressed else ''
        self.get_logger().warning(f'{topic}: dropped a message: {problem}{more}')
        self._warned[topic] = (now, 0)

    def _frame_ok(self, header, topic: str) -> bool:
        frame = header.frame_id.lstrip('/')
        expected = self._settings.frame_id
        if frame and frame != expected:
            self._warn(topic, f'frame_id {header.frame_id!r} is not the planning frame '
                       f'{expected!r} (no TF lookup is done)')
            return False
        return True

    def _touch(self) -> None:
        """Record a change that calls for a plan (call with the lock held)."""
        now = time.monotonic()
        self._version += 1
        if self._first_change is None:
            self._first_change = now
        self._last_change = now
        # Armed once per burst (not on every message of a storm): when it fires it looks at
        # the last change and waits again if that was too recent.
        self._arm_wake(self._settings.quiet_period, only_if_idle=True)

    def _arm_wake(self, seconds: float, only_if_idle: bool = False) -> None:
        """Make the wake timer fire once, ``seconds`` from now (call with the lock held)."""
        wake = self._wake
        try:
            if only_if_idle and not wake.is_canceled():
                return
            wake.timer_period_ns = self._wake_period_ns(seconds)
            wake.reset()
        except InvalidHandle:  # the node is being destroyed: nothing more to plan
            return
        executor = self.executor
        if executor is not None:
            executor.wake()  # its wait began before the timer was armed: wait again

    @staticmethod
    def _wake_period_ns(seconds: float) -> int:
        return int(round(1e9 * max(seconds, MIN_WAKE_PERIOD)))

    def _on_obstacle(self, msg: PolygonInstanceStamped) -> None:
        topic = 'obstacles'
        if not self._frame_ok(msg.header, topic):
            return
        oid = int(msg.polygon.id)
        if oid in self._static_ids:
            self._warn(topic, f'obstacle {oid}: the id belongs to a static obstacle of '
                       f'scene_file {self._settings.scene_file}')
            return
        points = msg.polygon.polygon.points
        if len(points) == 0:
            with self._lock:
                removed = self._dynamic.pop(oid, None)
                if removed is not None:
                    self._added_during_plan.pop(oid, None)
                    self._added_since_check.pop(oid, None)
                    self._touch()
            if removed is None:
                self.get_logger().debug(f'obstacles: removal of unknown obstacle {oid} ignored')
            return
        try:
            obstacle = make_obstacle(oid, ros_convert.polygon_points(points), repair=True)
        except SceneError as err:
            self._warn(topic, str(err))
            return
        except Exception as err:  # e.g. a GEOS error on a pathological ring
            self._warn(topic, f'obstacle {oid}: {type(err).__name__}: {err}')
            return
        if obstacle.repaired:
            self.get_logger().warning(
                f'obstacles: obstacle {oid} was not a simple polygon; repaired it with '
                f'make_valid (area {obstacle.polygon.area:.6g} m^2)',
                throttle_duration_sec=WARN_PERIOD)
        with self._lock:
            old = self._dynamic.get(oid)
            if old is not None and old.polygon.equals_exact(obstacle.polygon, 0.0):
                return  # the same obstacle again: nothing changed
            self._dynamic[oid] = obstacle
            self._added_during_plan[oid] = obstacle
            self._added_since_check[oid] = obstacle
            self._touch()

    def _pose_xy(self, header, pose, topic: str):
        """Return the checked (x, y) of a pose, or None after a warning."""
        if not self._frame_ok(header, topic):
            return None
        try:
            xy = ros_convert.position_xy(pose.position, f'{topic} position')
            ros_convert.quaternion(pose.orientation, f'{topic} orientation')
        except SceneError as err:
            self._warn(topic, str(err))
            return None
        bounds = self._settings.bounds
        if not bounds.contains(xy):
            self._warn(topic, f'[{xy[0]:g}, {xy[1]:g}] lies outside the bounds '
                       f'{bounds.as_list()}')
            return None
        return xy

    def _on_start(self, header, pose, topic: str) -> None:
        xy = self._pose_xy(header, pose, topic)
        if xy is None:
            return
        with self._lock:
            self._start = xy
            self._touch()

    def _on_odom(self, msg: Odometry) -> None:
        xy = self._pose_xy(msg.header, msg.pose.pose, 'odom')
        if xy is None:
            return
        with self._lock:
            self._start = xy  # the next plan starts here; odometry alone does not plan

    def _on_goal(self, msg: PoseStamped) -> None:
        topic = 'goal_pose'
        xy = self._pose_xy(msg.header, msg.pose, topic)
        if xy is None:
            return
        orientation, normalised = ros_convert.quaternion(msg.pose.orientation)
        if orientation is None:
            self.get_logger().warning(
                'goal_pose: zero quaternion (no orientation); the goal keeps the identity '
                'orientation', throttle_duration_sec=WARN_PERIOD)
            orientation = ros_convert.IDENTITY
        elif normalised:
            self.get_logger().info('goal_pose: orientation quaternion was not unit length; '
                                   'normalised it', throttle_duration_sec=WARN_PERIOD)
        with self._lock:
            self._goal = xy
            self._goal_orientation = orientation
            self._goal_seq += 1
            self._touch()

    def _on_clear(self, request, response):
        with self._lock:
            count = len(self._dynamic)
            self._dynamic.clear()
            self._added_during_plan.clear()
            self._added_since_check.clear()
            if count:
                self._touch()
        kept = len(self._settings.static)
        response.success = True
        response.message = (f'cleared {count} obstacles received on obstacles; kept {kept} '
                            f'static obstacles from scene_file')
        self.get_logger().info(response.message)
        return response

    # ---- planning -------------------------------------------------------------------

    def _on_replan(self, request, response):
        with self._lock:
            self._replans_waiting += 1
        try:
            with self._plan_mutex:
                with self._lock:
                    self._replans_waiting -= 1
                response.success, response.message = self._plan_and_publish('~/replan')
        except Exception as err:
            response.success, response.message = False, f'{type(err).__name__}: {err}'
            self.get_logger().error(f'~/replan failed: {response.message}')
        return response

    def _on_tick(self) -> None:
        self._planning_step(check_published=True)

    def _on_wake(self) -> None:
        with self._lock:
            left = self._settings.quiet_period - (time.monotonic() - self._last_change)
            if left > MIN_WAKE_PERIOD:   # a change came in meanwhile: wake again then
                self._arm_wake(left)
                return
            try:
                self._wake.cancel()
            except InvalidHandle:  # the node is being destroyed
                return
        if not self._planning_step(check_published=False):
            with self._lock:   # a ~/replan is planning: look again soon
                self._arm_wake(BUSY_RETRY)

    def _planning_step(self, check_published: bool) -> bool:
        """Plan if due; return False when a plan of ~/replan held the planner."""
        try:
            if check_published:
                self._check_published_plan()
            with self._lock:
                if self._replans_waiting:
                    return True  # a ~/replan call goes first; it plans with every change
            if not self._plan_mutex.acquire(blocking=False):
                return False
            try:
                self._plan_if_due()
            finally:
                self._plan_mutex.release()
        except InvalidHandle:  # destroyed while planning (shutdown): nothing to report
            pass
        except Exception as err:  # never let one bad plan take the node down
            self.get_logger().error(f'planning step failed: {type(err).__name__}: {err}',
                                    throttle_duration_sec=WARN_PERIOD)
        return True

    def _plan_if_due(self) -> None:
        with self._lock:
            if (self._version == self._planned_version or self._start is None
                    or self._goal is None):
                return
            now = time.monotonic()
            settings = self._settings
            # (less a wake period: the wake timer runs on the node's clock; _on_wake waits
            # again only when more than that is left)
            settled = now - self._last_change >= settings.quiet_period - MIN_WAKE_PERIOD
            overdue = now - (self._first_change or now) >= settings.max_delay
            if not (settled or overdue):
                return
        self._plan_and_publish('change')

    def _check_published_plan(self) -> None:
        """Withdraw the published plan if an obstacle received since crosses it."""
        with self._lock:
            added = tuple(self._added_since_check.values())
            self._added_since_check.clear()
            path = self._published
            start, goal, settings = self._start, self._goal, self._settings
        if not added or len(path) == 0:
            return
        problem = self._collision(path, added, start, goal, settings)
        if problem is None:
            return
        with self._lock:
            if self._published is not path:  # a newer plan was published meanwhile
                return
            self._published = np.zeros((0, 2))
        stamp = self.get_clock().now().to_msg()
        self._path_pub.publish(ros_convert.path_message(np.zeros((0, 2)), settings.frame_id,
                                                        stamp))
        message = f'withdrew the published plan until the replan: {problem}'
        values = {'status': 'withdrawn', 'trigger': 'obstacles', 'num_points': 0,
                  'obstacle_count': len(settings.static) + len(self._dynamic),
                  'reason': problem}
        self._diag_pub.publish(ros_convert.diagnostic_array(
            f'{self.get_name()}: plan', DiagnosticStatus.WARN, message, values, stamp))
        self.get_logger().warning(message)

    @staticmethod
    def _collision(path, obstacles, start, goal, settings) -> Optional[str]:
        """Return why ``path`` meets one of ``obstacles`` (the core's exact check), or None."""
        try:
            scene = Scene(settings.bounds, start, goal, tuple(obstacles),
                          settings.robot_radius, settings.frame_id)
        except SceneError:
            scene = Scene(settings.bounds, path[0], path[-1], tuple(obstacles),
                          settings.robot_radius, settings.frame_id)
        return CollisionChecker(scene).first_collision(path)

    def _snapshot(self) -> Optional[_Snapshot]:
        """Take what the next plan needs and mark it planned (call with the lock held)."""
        self._planned_version = self._version
        self._first_change = None
        self._added_during_plan.clear()
        return _Snapshot(self._goal_seq, self._start, self._goal, self._goal_orientation,
                         self._settings.static, tuple(self._dynamic.values()),
                         self._settings, self._warm)

    def _plan_and_publish(self, trigger: str) -> Tuple[bool, str]:
        """Plan from the current state and publish the outcome; return (ok, message)."""
        with self._lock:
            if self._start is None:
                return False, 'no start yet: publish start_pose, initialpose or odom'
            if self._goal is None:
                return False, 'no goal yet: publish goal_pose'
            snap = self._snapshot()
        settings = snap.settings
        obstacles = snap.static + snap.dynamic
        began = time.monotonic()
        result, scene = None, None
        try:
            scene = Scene(settings.bounds, snap.start, snap.goal, obstacles,
                          settings.robot_radius, settings.frame_id)
            result = plan(scene, settings.config, warm_start=snap.warm_start)
        except SceneError as err:
            status, reason = 'invalid_scene', str(err)
        except Exception as err:  # a core bug must not take the node down
            self.get_logger().error(f'the planner raised {type(err).__name__}: {err}')
            status, reason = 'planner_error', f'{type(err).__name__}: {err}'
        if result is not None:
            status, reason = str(result.status), result.reason
        elapsed = time.monotonic() - began
        path = result.path if result is not None and result.ok else np.zeros((0, 2))

        with self._lock:
            if self._goal_seq != snap.goal_seq:
                self.get_logger().info('dropped a plan for a superseded goal; replanning')
                return False, 'superseded by a newer goal before the plan was published'
            late = tuple(self._added_during_plan.values())
            if len(path) and late:
                problem = self._collision(path, late, snap.start, snap.goal, settings)
                if problem is not None:
                    # The replan for the new obstacle is already due; publish nothing stale.
                    self.get_logger().info(f'dropped a plan that an obstacle received while '
                                           f'planning crosses ({problem}); replanning')
                    self._added_since_check.update(self._added_during_plan)
                    return False, f'superseded by a new obstacle: {problem}'
            self._published = path
            self._added_since_check.clear()  # the late ones, if any, were checked above
            if len(path):
                self._warm = path
            self.plan_count += 1
        return self._publish(snap, scene, result, status, reason, path, elapsed, trigger)

    def _publish(self, snap, scene, result, status, reason, path, elapsed, trigger):
        settings = snap.settings
        stamp = self.get_clock().now().to_msg()
        self._path_pub.publish(ros_convert.path_message(
            path, settings.frame_id, stamp, snap.goal_orientation))
        ok = result is not None and result.ok
        time_ms = 1000.0 * (result.time_s if result is not None and result.time_s else elapsed)
        values = {
            'status': status,
            'trigger': trigger,
            'planning_time_ms': f'{time_ms:.1f}',
            'iterations': result.iterations if result is not None else 0,
            'path_length': f'{result.length:.4f}' if ok else 'nan',
            'num_points': len(path),
            'obstacle_count': len(snap.static) + len(snap.dynamic),
            'start': f'[{snap.start[0]:.4f}, {snap.start[1]:.4f}]',
            'goal': f'[{snap.goal[0]:.4f}, {snap.goal[1]:.4f}]',
            'converged': bool(result is not None and result.converged),
            'reason': reason,
        }
        if ok and result.converged:
            level, message = DiagnosticStatus.OK, (
                f'plan ok: {len(path)} points, length {result.length:.3f} m, '
                f'{result.iterations} iterations, {time_ms:.0f} ms')
        elif ok:
            level, message = DiagnosticStatus.WARN, (
                f'plan ok but not converged ({reason}): {len(path)} points, length '
                f'{result.length:.3f} m, {time_ms:.0f} ms')
        else:
            level, message = DiagnosticStatus.ERROR, (
                f'no plan ({status}): {reason}; published an empty path')
        self._diag_pub.publish(ros_convert.diagnostic_array(
            f'{self.get_name()}: plan', level, message, values, stamp))
        if level == DiagnosticStatus.ERROR:
            self.get_logger().error(message)
        elif level == DiagnosticStatus.WARN:
            self.get_logger().warning(message)
        else:
            self.get_logger().info(f'{message} (trigger: {trigger})')
        if settings.publish_markers:
            try:
                self._publish_markers(snap, scene, path)
            except Exception as err:  # markers are for people; the plan went out
                self.get_logger().warning(f'markers not published: {type(err).__name__}: '
                                          f'{err}', throttle_duration_sec=WARN_PERIOD)
        return ok, message

    def _publish_markers(self, snap, scene, path) -> None:
        model = None
        if scene is not None:
            try:
                model = build_obstacle_model(scene, snap.settings.config)
            except ValueError as err:
                self.get_logger().warning(f'markers: no convex pieces: {err}',
                                          throttle_duration_sec=WARN_PERIOD)
        self._marker_pub.publish(ros_convert.marker_array(
            snap.settings.frame_id, self.get_clock().now().to_msg(), snap.static,
            snap.dynamic, model, path, snap.start, snap.goal, snap.goal_orientation))


def main(args=None):
    """Run the node until Ctrl-C (SIGINT) or an external shutdown; return the exit code."""
    rclpy.init(args=args)
    node = None
    try:
        node = PlannerNode()
    except (ValueError, ParameterException) as err:  # invalid start-up parameters
        rclpy.logging.get_logger(NODE_NAME).fatal(f'cannot start: {err}')
        rclpy.try_shutdown()
        return 2
    try:
        executor = MultiThreadedExecutor(num_threads=4)
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
