"""
The "other node" of the mission: drive a running planner_node through one replan.

Publishes a scene file's obstacles, its start and its goal, waits for the plan, then lets
the robot "drive" a quarter of it (one nav_msgs/Odometry message at that point) and
publishes ONE new obstacle across the plan ahead of the robot (a small square centred at
60 % of the path's length), waits for the replan, prints each plan (length, points,
planning time from /diagnostics) and writes a picture of each to ``--out``. It exits by
itself: 0 when both plans arrived, the replan starts at the robot's pose and avoids the new
obstacle; 1 with a one-line reason otherwise (no planner, no plan in time, a failed plan);
2 for a bad scene file.

    ros2 run cfs_planner scenario_publisher [--scene FILE] [--out DIR] [--timeout S]
"""
import argparse
import os
import sys
import time

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.result import PlanResult, Status
from cfs_planner.core.scene import make_obstacle, SceneError
from cfs_planner.core.scene_file import load_scene
from cfs_planner.plotting import plot_plan
import cfs_planner.ros.convert as ros_convert
from cfs_planner.ros.diagnostics import diagnostic_values
from cfs_planner.ros.domain_id import domain_id_problem
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args


class ScenarioError(RuntimeError):
    """The scenario cannot go on; the message says why (exit 1)."""


def default_scene() -> str:
    """Return the installed seed scene (share/cfs_planner/config/scenes/seed.yaml)."""
    try:
        share = get_package_share_directory('cfs_planner')
    except PackageNotFoundError:
        share = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(share, 'config', 'scenes', 'seed.yaml')


def parse_args(argv):
    """Parse the command line (ROS arguments already removed)."""
    parser = argparse.ArgumentParser(
        prog='scenario_publisher',
        description='Send a scene to a running planner_node, wait for its plan, add one '
                    'obstacle across the plan, wait for the replan; print both plans and '
                    'write a picture of each.')
    parser.add_argument('--scene', default=None,
                        help='scene YAML with start and goal (default: the installed '
                             'share/cfs_planner/config/scenes/seed.yaml)')
    parser.add_argument('--out', default='out',
                        help='directory for the pictures (default: %(default)s)')
    parser.add_argument('--timeout', type=float, default=20.0,
                        help='seconds to wait for the planner and for each plan '
                             '(default: %(default)s)')
    parser.add_argument('--side', type=float, default=0.4,
                        help='side of the new square obstacle in metres (default: '
                             '%(default)s)')
    args = parser.parse_args(argv)
    if not args.timeout > 0:
        parser.error('--timeout: must be > 0')
    if not args.side > 0:
        parser.error('--side: must be > 0')
    return args


class ScenarioPublisher(Node):
    """Publishers for obstacles, start and goal; subscriptions to plan and /diagnostics."""

    def __init__(self, obstacle_depth=100, **kwargs):
        super().__init__('scenario_publisher', **kwargs)
        self.paths = []
        self.diagnostics = []
        reliable = QoSProfile(depth=obstacle_depth, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.obstacles = self.create_publisher(PolygonInstanceStamped, 'obstacles', reliable)
        self.start = self.create_publisher(PoseStamped, 'start_pose', 10)
        self.goal = self.create_publisher(PoseStamped, 'goal_pose', 10)
        self.odom = self.create_publisher(Odometry, 'odom', 10)
        self.plan_sub = self.create_subscription(Path, 'plan', self.paths.append, latched)
        self.diagnostics_sub = self.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics, 100)

    def _on_diagnostics(self, msg):
        if msg.status and msg.status[0].name.endswith(': plan'):
            self.diagnostics.append(msg)

    def send_obstacle(self, obstacle, frame_id):
        msg = PolygonInstanceStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.polygon.id = int(obstacle.id)
        msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                                      for x, y in obstacle.rings()[0]]
        self.obstacles.publish(msg)

    def send_pose(self, publisher, xy, frame_id, yaw=0.0):
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.orientation = ros_convert.quaternion_from_yaw(yaw)
        publisher.publish(msg)

    def send_odometry(self, xy, frame_id, yaw=0.0):
        msg = Odometry()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.child_frame_id = 'base_link'
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.pose.orientation = ros_convert.quaternion_from_yaw(yaw)
        self.odom.publish(msg)


def point_along(points, fraction):
    """Return the point at ``fraction`` of the polyline's length, and its segment index."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    target = fraction * along[-1]
    k = int(np.clip(np.searchsorted(along, target) - 1, 0, len(seg) - 1))
    t = (target - along[k]) / seg[k] if seg[k] > 0 else 0.0
    return points[k] + t * (points[k + 1] - points[k]), k


class Scenario:
    """The sequence: send the scene, plan, add an obstacle, replan."""

    def __init__(self, node, executor, scene, args):
        self.node = node
        self.executor = executor
        self.scene = scene
        self.args = args

    def spin_until(self, condition, what):
        deadline = time.monotonic() + self.args.timeout
        while time.monotonic() < deadline:
            value = condition()
            if value:
                return value
            self.executor.spin_once(timeout_sec=0.05)
        raise ScenarioError(f'no {what} within {self.args.timeout:g} s')

    def wait_for_planner(self):
        n = self.node
        self.spin_until(lambda: (n.obstacles.get_subscription_count() > 0
                                 and n.start.get_subscription_count() > 0
                                 and n.goal.get_subscription_count() > 0
                                 and n.plan_sub.get_publisher_count() > 0
                                 and n.diagnostics_sub.get_publisher_count() > 0),
                        'planner_node on obstacles/start_pose/goal_pose/plan/diagnostics (is '
                        'it running with the same ROS_DOMAIN_ID?)')
        # let the latched plan of an earlier session, if any, arrive before we send
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_plan(self, what):
        """Return (points, diagnostic values) of the next plan the planner publishes."""
        paths, diags = len(self.node.paths), len(self.node.diagnostics)

        def done():
            for d in self.node.diagnostics[diags:]:
                values = diagnostic_values(d)
                if values.get('status') == 'withdrawn':
                    continue  # an obstacle crossed the old plan; the replan follows
                n = int(values.get('num_points', -1))
                for msg in reversed(self.node.paths[paths:]):
                    if len(msg.poses) == n:
                        return ros_convert.path_points(msg), values, d.status[0].message
            return None

        points, values, message = self.spin_until(done, what)
        if values.get('status') != 'ok':
            raise ScenarioError(f'{what} failed: {message}')
        return points, values

    def report(self, title, scene, points, values, picture, previous=None):
        length = float(values.get('path_length', 'nan'))
        ms = float(values.get('planning_time_ms', 'nan'))
        print(f'{title}: length {length:.3f} m, {len(points)} points, planning time '
              f'{ms:.1f} ms, {values.get("iterations")} iterations, '
              f'{values.get("obstacle_count")} obstacles')
        print('  points: ' + ', '.join(f'({x:.3f}, {y:.3f})' for x, y in points))
        result = PlanResult(Status.OK, path=points, length=length,
                            iterations=int(values.get('iterations', 0)), time_s=ms / 1000.0,
                            reason=values.get('reason', ''), converged=True)
        plot_plan(scene, result, out_path=picture, previous=previous,
                  title=f'{title}: {len(points)} points, length {length:.3f} m, {ms:.0f} ms')
        print(f'  picture: {picture}')

    def run(self):
        scene, n, frame = self.scene, self.node, self.scene.frame_id
        os.makedirs(self.args.out, exist_ok=True)
        print(f'scenario: {scene.name or "scene"}, {len(scene.obstacles)} obstacles, start '
              f'{list(scene.start)}, goal {list(scene.goal)}; waiting for planner_node')
        self.wait_for_planner()
        for ob in scene.obstacles:
            n.send_obstacle(ob, frame)
        n.send_pose(n.start, scene.start, frame)
        n.send_pose(n.goal, scene.goal, frame)
        print(f'sent {len(scene.obstacles)} obstacles, the start and the goal')
        points, values = self.wait_for_plan('plan')
        first = os.path.join(self.args.out, 'scenario_plan.png')
        self.report('plan', scene, points, values, first)

        # The robot follows the plan for a while; odometry tells the planner where it is.
        robot, k = point_along(points, 0.25)
        yaw = float(np.arctan2(*(points[k + 1] - points[k])[::-1]))
        n.send_odometry(robot, frame, yaw)
        print(f'the robot drove a quarter of the plan: odometry at '
              f'({robot[0]:.3f}, {robot[1]:.3f})')
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            self.executor.spin_once(timeout_sec=0.05)

        obstacle = self.blocker(points)
        n.send_obstacle(obstacle, frame)
        c = obstacle.polygon.centroid
        print(f'sent obstacle {obstacle.id}: a {self.args.side:g} m square at '
              f'({c.x:.3f}, {c.y:.3f}), across the plan ahead of the robot')
        points2, values2 = self.wait_for_plan('replan')
        scene2 = scene.replace(obstacles=scene.obstacles + (obstacle,), start=tuple(robot))
        problem = CollisionChecker(scene2).first_collision(points2)
        second = os.path.join(self.args.out, 'scenario_replan.png')
        self.report(f'replan from the robot around obstacle {obstacle.id}', scene2, points2,
                    values2, second, previous=points)
        if problem is not None:
            raise ScenarioError(f'the replan is not collision-free: {problem}')
        gap = float(np.linalg.norm(points2[0] - robot))
        if gap > 1e-6:
            raise ScenarioError(f"the replan starts {gap:.3g} m away from the robot's pose")
        print("replan starts at the robot's pose and avoids the new obstacle: yes")

    def blocker(self, points):
        """Build a square obstacle centred at 60 % of the length of ``points``."""
        (cx, cy), _ = point_along(points, 0.6)
        h = self.args.side / 2.0
        oid = max((ob.id for ob in self.scene.obstacles), default=0) + 1
        return make_obstacle(oid, [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h),
                                   (cx - h, cy + h)])


def main(args=None):
    """Run the scenario once; return the exit code."""
    argv = remove_ros_args(sys.argv if args is None else args)[1:]
    options = parse_args(argv)
    path = options.scene or default_scene()
    try:
        scene = load_scene(path)
    except SceneError as err:
        print(f'scenario_publisher: {err}', file=sys.stderr)
        return 2
    problem = domain_id_problem()
    if problem:
        print(f'scenario_publisher: {problem}', file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node = ScenarioPublisher(obstacle_depth=max(100, len(scene.obstacles) + 10))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        Scenario(node, executor, scene, options).run()
    except ScenarioError as err:
        print(f'scenario_publisher: {err}', file=sys.stderr)
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
