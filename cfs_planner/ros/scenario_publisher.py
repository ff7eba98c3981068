"""
The "other node" of the mission: drive a running planner_node through one replan.

Publishes a scene file's obstacles, its start and its goal, waits for the plan, then lets
the robot "drive" a quarter of it (one nav_msgs/Odometry message at that point) and
publishes ONE new obstacle across the plan ahead of the robot (a square centred at 60 % of
the path's length), waits for the replan, prints each plan (length, points, planning time
from /diagnostics) and writes a picture of each to ``--out``. A scene file that names a
``map`` is published first as a nav_msgs/OccupancyGrid on ``--map-topic``, as map_server
would (reliable, transient local, depth 1), and its plans are checked against the map's
blocked cells as exact squares. It exits by itself: 0 when both plans arrived, are
collision-free and the replan starts at the robot's pose; 1 with a one-line reason
otherwise (no planner, no plan in time, a failed or colliding plan); 2 for a bad scene file.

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
from cfs_planner.core.scene_file import load_scene_file
from cfs_planner.plotting import plot_plan
import cfs_planner.ros.convert as ros_convert
from cfs_planner.ros.diagnostics import diagnostic_values
from cfs_planner.ros.domain_id import domain_id_problem
from cfs_planner.ros.maps import grid_message
from cfs_planner.ros.plan_check import CellCheck
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from nav_msgs.srv import GetPlan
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
                    'write a picture of each. With a scene that names a map (map: '
                    'FILE.yaml), the map goes first, as a nav_msgs/OccupancyGrid published '
                    'as map_server would, and both plans are checked against its blocked '
                    'cells as exact squares (a cell at or above 65, or unknown unless the '
                    "scene's allow_unknown): run planner_node with the scene's robot_radius "
                    '(and allow_unknown) and the default occupied_threshold.',
        epilog='example: scenario_publisher --scene share/cfs_planner/config/scenes/maps/'
               'demo_depot.yaml --side 1.0 --prefix scenario_map (the map scenario of '
               '`make demo`)')
    parser.add_argument('--scene', default=None,
                        help='scene YAML with start and goal, and optionally a map '
                             '(default: the installed share/cfs_planner/config/scenes/'
                             'seed.yaml)')
    parser.add_argument('--out', default='out',
                        help="directory for the plans' pictures and points (default: "
                             '%(default)s)')
    parser.add_argument('--prefix', default='scenario',
                        help='the pictures are OUT/PREFIX_plan.png and OUT/PREFIX_replan.png, '
                             'the points OUT/PREFIX_plan.csv and OUT/PREFIX_replan.csv '
                             '(default: %(default)s)')
    parser.add_argument('--map-topic', default='map',
                        help="topic for a map scene's OccupancyGrid, reliable and transient "
                             "local (planner_node's map_topic; default: %(default)s)")
    parser.add_argument('--planner', default='cfs_planner',
                        help="planner_node's node name: on a map scene its ~/get_plan "
                             'tells when it holds the map (default: %(default)s)')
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
    if not args.prefix or os.sep in args.prefix:
        parser.error('--prefix: must be a non-empty file name, without a directory')
    return args


class ScenarioPublisher(Node):
    """Publishers for obstacles, start and goal; subscriptions to plan and /diagnostics."""

    def __init__(self, obstacle_depth=100, map_topic=None, planner='cfs_planner', **kwargs):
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
        self.map = self.get_plan = None
        if map_topic:   # as map_server publishes: reliable, transient local, depth 1
            self.map = self.create_publisher(OccupancyGrid, map_topic, QoSProfile(
                depth=1, history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self.get_plan = self.create_client(GetPlan, f'/{planner}/get_plan')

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

    def pose(self, xy, frame_id, yaw=0.0):
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
        msg.pose.orientation = ros_convert.quaternion_from_yaw(yaw)
        return msg

    def send_pose(self, publisher, xy, frame_id, yaw=0.0):
        publisher.publish(self.pose(xy, frame_id, yaw))

    def send_map(self, grid, frame_id):
        self.map.publish(grid_message(grid, frame_id, self.get_clock().now().to_msg()))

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
    """The sequence: send the scene (a map first), plan, add an obstacle, replan."""

    def __init__(self, node, executor, scene_file, args):
        self.node = node
        self.executor = executor
        self.scene = scene_file.to_scene()
        self.own = scene_file.obstacles     # what goes on `obstacles`; a map goes as a grid
        self.grid = scene_file.map_layer.grid if scene_file.map_layer is not None else None
        self.check = CellCheck(self.grid, self.scene.robot_radius, scene_file.allow_unknown) \
            if self.grid is not None else None
        self.args = args

    def spin_until(self, condition, what):
        deadline = time.monotonic() + self.args.timeout
        while time.monotonic() < deadline:
            value = condition()
            if value:
                return value
            self.executor.spin_once(timeout_sec=0.05)
        raise ScenarioError(f'no {what} within {self.args.timeout:g} s')

    def settle(self, seconds=0.3):
        until = time.monotonic() + seconds
        while time.monotonic() < until:
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for_planner(self):
        n = self.node
        topics = 'obstacles/start_pose/goal_pose/plan/diagnostics'
        if n.map is not None:
            topics += f'/{self.args.map_topic}/{self.args.planner}/get_plan'
        self.spin_until(lambda: (n.obstacles.get_subscription_count() > 0
                                 and n.start.get_subscription_count() > 0
                                 and n.goal.get_subscription_count() > 0
                                 and n.plan_sub.get_publisher_count() > 0
                                 and n.diagnostics_sub.get_publisher_count() > 0
                                 and (n.map is None or (n.map.get_subscription_count() > 0
                                                        and n.get_plan.service_is_ready()))),
                        f'planner_node on {topics} (is it running with the same '
                        f'ROS_DOMAIN_ID?)')
        # let the latched plan of an earlier session, if any, arrive before we send
        self.settle()

    def wait_for_map(self):
        """Ask ~/get_plan until the node plans on the map: a route clear of its cells."""
        n, frame = self.node, self.scene.frame_id
        deadline = time.monotonic() + self.args.timeout
        why = 'nothing'
        self.settle(0.5)   # a map of some 10^5 cells takes the node tens of ms to convert
        while time.monotonic() < deadline:
            request = GetPlan.Request(start=n.pose(self.scene.start, frame),
                                      goal=n.pose(self.scene.goal, frame))
            future = n.get_plan.call_async(request)
            self.executor.spin_until_future_complete(
                future, timeout_sec=max(deadline - time.monotonic(), 0.05))
            if future.done() and future.result() is not None:
                points = ros_convert.path_points(future.result().plan)
                if len(points) >= 2:
                    problem = self.check.problem(points, [ob.polygon for ob in self.own])
                    if problem is None:
                        return
                    why = f'a plan where {problem}'
                else:
                    why = 'an empty plan (see its log)'
            self.settle(0.2)
        raise ScenarioError(f'no plan on the map within {self.args.timeout:g} s: planner_node'
                            f"'s ~/get_plan answered {why} (does it run with "
                            f"map_topic {self.args.map_topic!r} and the scene's robot_radius "
                            f'{self.scene.robot_radius:g}?)')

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
        if len(points) < 2:
            raise ScenarioError(f'{what}: an empty plan ({len(points)} points)')
        return points, values

    def collision(self, points, scene, added=()):
        """Return why ``points`` collides in ``scene`` (exact cells on a map), or None."""
        if self.check is None:
            return CollisionChecker(scene).first_collision(points)
        return self.check.problem(points, [ob.polygon for ob in self.own + tuple(added)])

    def report(self, title, scene, points, values, which, previous=None):
        length = float(values.get('path_length', 'nan'))
        ms = float(values.get('planning_time_ms', 'nan'))
        print(f'{title}: length {length:.3f} m, {len(points)} points, planning time '
              f'{ms:.1f} ms, {values.get("iterations")} iterations, '
              f'{values.get("obstacle_count")} obstacles')
        # Hundreds of points are no reading on a terminal: the ends here, all in a file.
        table = self.output(which, 'csv')
        np.savetxt(table, points, fmt='%.6f', delimiter=',', header='x,y', comments='')
        (x0, y0), (x1, y1) = points[0], points[-1]
        print(f'  points: from ({x0:.3f}, {y0:.3f}) to ({x1:.3f}, {y1:.3f}), all {len(points)} '
              f'in {table}')
        picture = self.output(which, 'png')
        result = PlanResult(Status.OK, path=points, length=length,
                            iterations=int(values.get('iterations', 0)), time_s=ms / 1000.0,
                            reason=values.get('reason', ''), converged=True)
        plot_plan(scene, result, out_path=picture, previous=previous, grid=self.grid,
                  title=f'{scene.name or "scene"}: {title}\n{len(points)} points, length '
                        f'{length:.3f} m, planned in {ms:.0f} ms')
        print(f'  picture: {picture}')

    def output(self, which, extension):
        return os.path.join(self.args.out, f'{self.args.prefix}_{which}.{extension}')

    def run(self):
        scene, n, frame = self.scene, self.node, self.scene.frame_id
        os.makedirs(self.args.out, exist_ok=True)
        where = ''
        if self.grid is not None:
            g = self.grid
            where = (f'map {g.source} ({g.width} x {g.height} cells of {g.resolution:g} m), '
                     f'robot radius {scene.robot_radius:g} m, ')
        print(f'scenario: {scene.name or "scene"}, {where}{len(self.own)} obstacles, start '
              f'{list(scene.start)}, goal {list(scene.goal)}; waiting for planner_node')
        self.wait_for_planner()
        for ob in self.own:
            n.send_obstacle(ob, frame)
        if self.grid is not None:
            n.send_map(self.grid, frame)
            print(f'sent the map on {self.args.map_topic} (nav_msgs/OccupancyGrid, reliable, '
                  f'transient local); waiting until planner_node plans on it')
            self.wait_for_map()
        n.send_pose(n.start, scene.start, frame)
        n.send_pose(n.goal, scene.goal, frame)
        print(f'sent {len(self.own)} obstacles, the start and the goal')
        points, values = self.wait_for_plan('plan')
        problem = self.collision(points, scene)
        self.report('plan', scene, points, values, 'plan')
        if problem is not None:
            raise ScenarioError(f'the plan is not collision-free: {problem}')

        # The robot follows the plan for a while; odometry tells the planner where it is.
        robot, k = point_along(points, 0.25)
        yaw = float(np.arctan2(*(points[k + 1] - points[k])[::-1]))
        n.send_odometry(robot, frame, yaw)
        print(f'the robot drove a quarter of the plan: odometry at '
              f'({robot[0]:.3f}, {robot[1]:.3f})')
        self.settle()

        obstacle = self.blocker(points)
        n.send_obstacle(obstacle, frame)
        c = obstacle.polygon.centroid
        print(f'sent obstacle {obstacle.id}: a {self.args.side:g} m square at '
              f'({c.x:.3f}, {c.y:.3f}), across the plan ahead of the robot')
        points2, values2 = self.wait_for_plan('replan')
        scene2 = scene.replace(obstacles=scene.obstacles + (obstacle,), start=tuple(robot))
        problem = self.collision(points2, scene2, (obstacle,))
        self.report(f'replan from the robot around obstacle {obstacle.id}', scene2, points2,
                    values2, 'replan', previous=points)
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
        # after the map's polygons too, so that the pictures' scene has unique ids
        oid = max((ob.id for ob in self.scene.obstacles), default=0) + 1
        return make_obstacle(oid, [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h),
                                   (cx - h, cy + h)])


def main(args=None):
    """Run the scenario once; return the exit code."""
    argv = remove_ros_args(sys.argv if args is None else args)[1:]
    options = parse_args(argv)
    path = options.scene or default_scene()
    try:
        scene_file = load_scene_file(path)
        scene_file.to_scene()
    except SceneError as err:
        print(f'scenario_publisher: {err}', file=sys.stderr)
        return 2
    problem = domain_id_problem()
    if problem:
        print(f'scenario_publisher: {problem}', file=sys.stderr)
        return 2
    rclpy.init(args=args)
    node = ScenarioPublisher(
        obstacle_depth=max(100, len(scene_file.obstacles) + 10), planner=options.planner,
        map_topic=options.map_topic if scene_file.map_layer is not None else None)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    code = 0
    try:
        Scenario(node, executor, scene_file, options).run()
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
