"""
The ROS 2 node ``cfs_planner``: obstacles and poses in, a collision-free nav_msgs/Path out.

Wiring only: topics, services, timers, callback groups and the log. The parameters and the
settings they make are :mod:`cfs_planner.ros.parameters`; what the node holds and the
rules of when to plan and what may be published are :mod:`cfs_planner.ros.world` (one
plan: :mod:`cfs_planner.ros.planning`); messages are checked and converted by
:mod:`cfs_planner.ros.convert` and :mod:`cfs_planner.ros.maps`, the map topic and services
are :mod:`cfs_planner.ros.map_services`, and the outputs are built by
:mod:`cfs_planner.ros.diagnostics` and :mod:`cfs_planner.ros.markers` (the static layers'
markers only when those change).

Two timers plan, both in one MutuallyExclusive group: the wake timer
(:mod:`cfs_planner.ros.wake`) fires once a burst of changes has been quiet for
``plan_quiet_period``, and a 20 ms tick plans what has waited ``plan_max_delay`` (a storm
never settles). A third timer, in a group of its own so that a long plan cannot hold it
up, withdraws a published plan that a new obstacle crosses.
"""
import math
import sys
import threading
import time
from typing import Dict, Tuple

from cfs_planner.core.scene import make_obstacle, SceneError
import cfs_planner.ros.convert as ros_convert
from cfs_planner.ros.diagnostics import diagnostic_array, plan_status, withdrawal_status
from cfs_planner.ros.domain_id import domain_id_problem
from cfs_planner.ros.map_services import MapServices
from cfs_planner.ros.markers import MarkerOutput
import cfs_planner.ros.parameters as parameters
from cfs_planner.ros.path_wire import path_bytes
from cfs_planner.ros.planning import run_plan
from cfs_planner.ros.wake import WakeTimer
from cfs_planner.ros.world import IdTaken, NotReady, World
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PolygonInstanceStamped, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan, LoadMap
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

NODE_NAME = 'cfs_planner'
# How often the planning tick looks for overdue changes and crossed plans (s).
TICK_PERIOD = 0.02
# A bad message on one topic is reported at most this often (s); the rest are counted.
WARN_PERIOD = 2.0


class PlannerNode(Node):
    """Subscribes to obstacles, poses and goals; publishes the CFS plan, markers, diagnostics."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        settings = parameters.build_settings(parameters.declare(self))  # bad values raise
        self.world = World(settings, clock=lambda: self.get_clock().now().nanoseconds)
        self._validated = parameters.Validated()
        if settings.scene_file:
            self.get_logger().info(parameters.scene_file_summary(settings))
        self._warned: Dict[str, Tuple[float, int]] = {}
        self.rejected: Dict[str, int] = {}   # dropped messages per topic (introspection)
        self.plan_count = 0

        # The executor keeps the inputs apart from each other and the two planning timers
        # apart from each other; the World's lock guards what they share.
        self._input_group = MutuallyExclusiveCallbackGroup()
        self._plan_group = MutuallyExclusiveCallbackGroup()
        # ~/replan must answer while a storm keeps the planning group busy, so it has a
        # group of its own, priority over the tick (_replans_waiting) and a mutex with it.
        self._replan_group = MutuallyExclusiveCallbackGroup()
        self._plan_mutex = threading.Lock()
        self._replans_waiting = 0
        self._count_lock = threading.Lock()
        # A plan's publication and a withdrawal are decided and sent in one order, so a
        # withdrawal cannot overtake the newer plan that made it stale.
        self._publish_lock = threading.Lock()
        # A map's conversion may take a while: not in the input group.
        self._map_group = MutuallyExclusiveCallbackGroup()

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
        self._maps = MapServices(self, self._plan_mutex)
        map_topic = str(self.get_parameter('map_topic').value)
        if map_topic:   # as map_server and slam_toolbox publish: reliable, transient local
            self.create_subscription(OccupancyGrid, map_topic, self._maps.on_map, latched,
                                     callback_group=self._map_group)
        self._path_pub = self.create_publisher(Path, 'plan', latched)
        # Latched both: a late RViz gets the static layers, sent only when they change.
        self._markers = MarkerOutput(
            self.create_publisher(MarkerArray, '~/markers', latched),
            self.create_publisher(MarkerArray, '~/static_markers', latched))
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/replan', self._on_replan,
                            callback_group=self._replan_group)
        # Its own group: a storm on obstacles keeps the input group busy.
        self.create_service(Trigger, '~/clear_obstacles', self._on_clear,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self.create_service(LoadMap, '~/load_map', self._maps.on_load_map,
                            callback_group=self._map_group)
        # Its own group, to answer while the planning group is busy; plans take turns.
        self.create_service(GetPlan, '~/get_plan', self._maps.on_get_plan,
                            callback_group=MutuallyExclusiveCallbackGroup())
        self._timer = self.create_timer(TICK_PERIOD, self._on_tick,
                                        callback_group=self._plan_group)
        # Not in the planning group: the plan running for the new obstacle may take seconds,
        # and the plan it crosses must not stay out that long.
        self._withdraw_timer = self.create_timer(TICK_PERIOD, self._on_withdraw_tick,
                                                 callback_group=MutuallyExclusiveCallbackGroup())
        self._wake = WakeTimer(self, lambda: 1e-9 * self.world.quiet_left_ns(),
                               self._planning_step, self._plan_group)
        self.add_pre_set_parameters_callback(parameters.coerce_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(
            f'ready: frame {settings.frame_id}, bounds {settings.bounds.as_list()}, '
            f'{len(settings.scene_obstacles)} static obstacles; waiting for start_pose/'
            f'initialpose{"/" + odom_topic if odom_topic else ""} and goal_pose')

    # ---- parameters -----------------------------------------------------------------

    def _validate_parameters(self, params) -> SetParametersResult:
        current = {name: self.get_parameter(name).value for name in parameters.PARAMETERS}
        try:
            settings = parameters.settings_for_change(current, params, self.world.settings)
            clash = self.world.clashes(settings)
            if clash:
                raise ValueError(f'scene_file: static obstacle ids {clash} are held from the '
                                 f'obstacles topic; remove them or call ~/clear_obstacles '
                                 f'first')
        except ValueError as err:
            self.get_logger().warning(f'parameter change refused: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self._validated.hold(params, settings)
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params) -> None:
        try:
            settings = self._validated.take(params)
        except LookupError as err:
            self.get_logger().error(f'parameter change not applied: {err}')
            return
        if any(p.name == 'scene_file' for p in params) and settings.scene_file:
            self.get_logger().info(parameters.scene_file_summary(settings))
        held = self.world.map_layer
        taken = self.world.apply_settings(settings)
        self._maps.reconvert(held)   # when the cell rule changed
        self.changed()
        if taken:
            self.get_logger().warning(f'scene_file: its obstacles {taken} replace the topic '
                                      f'obstacles with the same ids')
        names = ', '.join(p.name for p in params)
        self.get_logger().info(f'parameters changed ({names}); they apply from the next plan')

    # ---- input ----------------------------------------------------------------------

    def warn_dropped(self, topic: str, problem: str) -> None:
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

    def _on_obstacle(self, msg: PolygonInstanceStamped) -> None:
        topic = 'obstacles'
        try:
            ros_convert.check_frame(msg.header, self.world.settings.frame_id)
        except SceneError as err:
            self.warn_dropped(topic, str(err))
            return
        oid = int(msg.polygon.id)
        if self.world.is_static_id(oid):
            self.warn_dropped(topic, f'obstacle {oid}: the id belongs to a static obstacle of '
                              f'scene_file {self.world.settings.scene_file}')
            return
        points = msg.polygon.polygon.points
        if len(points) == 0:
            if self.world.remove_obstacle(oid):
                self.changed()
            else:
                self.get_logger().debug(f'obstacles: removal of unknown obstacle {oid} ignored')
            return
        try:
            obstacle = make_obstacle(oid, ros_convert.polygon_points(points), repair=True)
        except SceneError as err:
            self.warn_dropped(topic, str(err))
            return
        except Exception as err:  # e.g. a GEOS error on a pathological ring
            self.warn_dropped(topic, f'obstacle {oid}: {type(err).__name__}: {err}')
            return
        if obstacle.repaired:
            self.get_logger().warning(
                f'obstacles: obstacle {oid} was not a simple polygon; repaired it with '
                f'make_valid (area {obstacle.polygon.area:.6g} m^2)',
                throttle_duration_sec=WARN_PERIOD)
        try:
            if self.world.put_obstacle(obstacle):
                self.changed()
        except IdTaken as err:   # a scene_file with this id was applied meanwhile
            self.warn_dropped(topic, str(err))

    def _pose_xy(self, header, pose, topic: str):
        """Return the checked (x, y) of a pose, or None after a warning."""
        try:
            return ros_convert.pose_xy(header, pose, self.world.settings.frame_id,
                                       self.world.bounds, topic)
        except SceneError as err:
            self.warn_dropped(topic, str(err))
            return None

    def _on_start(self, header, pose, topic: str) -> None:
        xy = self._pose_xy(header, pose, topic)
        if xy is not None and self.world.set_start(xy):
            self.changed()

    def _on_odom(self, msg: Odometry) -> None:
        xy = self._pose_xy(msg.header, msg.pose.pose, 'odom')
        if xy is not None:
            self.world.set_start(xy, plan=False)  # the next plan starts here

    def _on_goal(self, msg: PoseStamped) -> None:
        topic = 'goal_pose'
        xy = self._pose_xy(msg.header, msg.pose, topic)
        if xy is None:
            return
        orientation, note, level = ros_convert.goal_orientation(msg.pose.orientation)
        if level == 'warning':   # (two call sites: rclpy throttles per site and severity)
            self.get_logger().warning(f'{topic}: {note}', throttle_duration_sec=WARN_PERIOD)
        elif note:
            self.get_logger().info(f'{topic}: {note}', throttle_duration_sec=WARN_PERIOD)
        if self.world.set_goal(xy, orientation):
            self.changed()

    def _on_clear(self, request, response):
        count = self.world.clear_obstacles()
        if count:
            self.changed()
        kept = len(self.world.static_obstacles)
        response.success = True
        response.message = (f'cleared {count} obstacles received on obstacles; kept {kept} '
                            f'static obstacles from scene_file')
        self.get_logger().info(response.message)
        return response

    # ---- timers -----------------------------------------------------------------------

    def changed(self) -> None:
        """Arm the wake timer for a change, once per burst (it waits again when it fires)."""
        self._wake.arm_for_burst(self.world.settings.quiet_period)

    def _on_tick(self) -> None:
        self._planning_step()

    def _on_withdraw_tick(self) -> None:
        try:
            self._withdraw_if_crossed()
        except InvalidHandle:  # destroyed meanwhile (shutdown)
            pass
        except Exception as err:  # never let one bad check take the node down
            self.get_logger().error(f'withdrawal check failed: {type(err).__name__}: {err}',
                                    throttle_duration_sec=WARN_PERIOD)

    def _on_replan(self, request, response):
        with self._count_lock:
            self._replans_waiting += 1
        try:
            with self._plan_mutex:
                with self._count_lock:
                    self._replans_waiting -= 1
                response.success, response.message = self._plan_and_publish('~/replan')
        except Exception as err:
            response.success, response.message = False, f'{type(err).__name__}: {err}'
            self.get_logger().error(f'~/replan failed: {response.message}')
        return response

    # ---- planning and publishing --------------------------------------------------------

    def _planning_step(self) -> bool:
        """Plan if due; return False when a plan of ~/replan held the planner."""
        try:
            if self._replans_waiting:
                return True  # a ~/replan call goes first; it plans with every change
            if not self._plan_mutex.acquire(blocking=False):
                return False
            try:
                if self.world.due():
                    self._plan_and_publish('change')
            finally:
                self._plan_mutex.release()
        except InvalidHandle:  # destroyed while planning (shutdown): nothing to report
            pass
        except Exception as err:  # never let one bad plan take the node down
            self.get_logger().error(f'planning step failed: {type(err).__name__}: {err}',
                                    throttle_duration_sec=WARN_PERIOD)
        return True

    def _withdraw_if_crossed(self) -> None:
        with self._publish_lock:
            problem = self.world.withdrawal()
            if problem is None:
                return
            frame_id = self.world.settings.frame_id
            stamp = self.get_clock().now().to_msg()
            self._path_pub.publish(path_bytes(np.zeros((0, 2)), frame_id, stamp.sec,
                                              stamp.nanosec))
            level, message, values = withdrawal_status(problem, self.world.obstacle_count())
            self.diagnostics_publisher.publish(diagnostic_array(
                f'{self.get_name()}: plan', level, message, values, stamp))
        self.get_logger().warning(message)

    def _plan_and_publish(self, trigger: str) -> Tuple[bool, str]:
        """Plan from the current state and publish the outcome; return (ok, message)."""
        try:
            snap = self.world.snapshot()
        except NotReady as err:
            return False, str(err)
        outcome = run_plan(snap)
        if outcome.error:
            self.get_logger().error(f'the planner raised {outcome.reason}')
        level, message, values = plan_status(outcome, snap, trigger)
        with self._publish_lock:
            verdict = self.world.finish(snap, outcome.path)
            if not verdict.publish:   # its replan is already due
                self.get_logger().info(f'dropped a plan: {verdict.reason}; replanning')
                return False, verdict.reason
            self.plan_count += 1
            stamp = self.get_clock().now().to_msg()
            # Serialised with numpy: a dense path has a pose per map cell (see path_wire).
            self._path_pub.publish(path_bytes(outcome.path, snap.settings.frame_id, stamp.sec,
                                              stamp.nanosec, snap.goal_orientation))
            if snap.changed_ns is not None:
                # How old the newest change this plan accounts for is, once it went out.
                age = 1e-6 * (self.get_clock().now().nanoseconds - snap.changed_ns)
                values['change_to_publish_ms'] = f'{age:.2f}'
            self.diagnostics_publisher.publish(diagnostic_array(
                f'{self.get_name()}: plan', level, message, values, stamp))
        if level == DiagnosticStatus.ERROR:
            self.get_logger().error(message)
        elif level == DiagnosticStatus.WARN:
            self.get_logger().warning(message)
        else:
            self.get_logger().info(f'{message} (trigger: {trigger})')
        if snap.settings.publish_markers:
            try:
                stamp = self.get_clock().now().to_msg()
                warning = self._markers.publish(snap, outcome, stamp.sec, stamp.nanosec)
                if warning:
                    self.get_logger().warning(warning, throttle_duration_sec=WARN_PERIOD)
            except Exception as err:  # markers are for people; the plan went out
                self.get_logger().warning(f'markers not published: {type(err).__name__}: '
                                          f'{err}', throttle_duration_sec=WARN_PERIOD)
        else:
            self._markers.forget()   # the static layers go out again when turned back on
        return outcome.ok, message


def main(args=None):
    """Run the node until Ctrl-C (SIGINT) or an external shutdown; return the exit code."""
    problem = domain_id_problem()
    if problem:
        print(f'planner_node: {problem}', file=sys.stderr)
        return 2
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
