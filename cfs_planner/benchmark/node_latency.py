"""
Replan latency through the ROS node, in-process: obstacle published -> new Path received.

The planner node and a client node share one private rclpy Context on a random
ROS_DOMAIN_ID (loopback only), spun by one multi-threaded executor for the node (as it runs
in production) and one for the client. :class:`NodeBench` is that pair;
:func:`measure` plans on the seed scene (scene_file) with ``plan_quiet_period`` 0, so the
latency is the node's wake timer (0.1 ms), the plan, the node's bookkeeping and
the transport both ways. Each replan publishes one obstacle (alternately placed on and off
the current path) and waits for the next non-empty Path. The same on a map, and a new map,
is :mod:`cfs_planner.benchmark.node_map_latency`.

What the node adds to the plan is read from the node's own /diagnostics: the age of the
newest change as the Path goes out (``change_to_publish_ms``), less ``planning_time_ms``
and, for a new map, less ``map_conversion_ms`` (the planner cannot plan on a map it has
not converted, so the conversion counts as planning).
"""
import os
import random
import threading
import time
from typing import Dict, List, Optional

import numpy as np

# A replan that takes longer than this (s) is counted as lost.
WAIT_S = 5.0
# The target: the node adds at most this to the planning time (ms, median).
TARGET_ADDED_MS = 2.0
# Let the node settle between two changes (s); markers go out after the Path.
SETTLE_S = 0.03


def _domain() -> int:
    return random.SystemRandom().randint(120, 200)


def added_ms(values: Dict[str, str]) -> Optional[float]:
    """Return what the node added beyond planning (and map conversion), or None."""
    try:
        total = float(values['change_to_publish_ms'])
        planning = float(values['planning_time_ms'])
    except (KeyError, ValueError):
        return None
    return total - planning - float(values.get('map_conversion_ms', 0.0))


class NodeBench:
    """A PlannerNode and a client node in one private Context; :meth:`close` ends both."""

    def __init__(self, overrides):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.logging import LoggingSeverity
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PolygonInstanceStamped, PoseStamped
        from nav_msgs.msg import OccupancyGrid, Path
        from cfs_planner.ros.node import PlannerNode
        from cfs_planner.ros.path_wire import pose_count
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self._rclpy = rclpy
        self.domain = _domain()
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self._executors, self._threads, self._nodes = [], [], []
        self.cond = threading.Condition()
        self.received = []        # (time, number of poses) of each Path
        self.diagnostics: List[Dict[str, str]] = []   # each plan's values, in order
        self.node = PlannerNode(context=self.context, parameter_overrides=overrides)
        self._nodes.append(self.node)
        self.node.get_logger().set_level(LoggingSeverity.WARN)  # no line per plan on stderr
        client = rclpy.create_node('cfs_bench_client', context=self.context)
        self._nodes.append(client)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE)

        def on_path(data):
            # Serialised: the time a client spends turning hundreds of poses into Python
            # objects is the client's, not the node's (a C++ controller takes microseconds).
            with self.cond:
                self.received.append((time.perf_counter(), pose_count(data)))
                self.cond.notify_all()

        def on_diagnostics(msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'planning_time_ms' in values:
                    self.diagnostics.append(values)

        client.create_subscription(Path, 'plan', on_path, latched, raw=True)
        client.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        self.pub_obstacle = client.create_publisher(PolygonInstanceStamped, 'obstacles',
                                                    reliable)
        self.pub_start = client.create_publisher(PoseStamped, 'start_pose', 10)
        self.pub_goal = client.create_publisher(PoseStamped, 'goal_pose', 10)
        self.pub_map = client.create_publisher(OccupancyGrid, 'map', latched)
        executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        executor.add_node(self.node)
        client_executor = SingleThreadedExecutor(context=self.context)
        client_executor.add_node(client)
        self._executors += [executor, client_executor]
        for ex in self._executors:
            spinner = threading.Thread(target=ex.spin, daemon=True)
            spinner.start()
            self._threads.append(spinner)

    def discover(self, timeout: float = 10.0) -> bool:
        """Wait until the node sees the client's publishers (discovery); False on timeout."""
        pubs = (self.pub_start, self.pub_goal, self.pub_obstacle, self.pub_map)
        began = time.perf_counter()
        while any(p.get_subscription_count() == 0 for p in pubs):
            if time.perf_counter() - began > timeout:
                return False
            time.sleep(0.01)
        return True

    def wait_path(self, since: float, timeout: float = WAIT_S):
        """Return (time, poses) of the first non-empty Path received after ``since``."""
        deadline = time.perf_counter() + timeout
        with self.cond:
            while True:
                for item in self.received:
                    if item[0] >= since and item[1] > 0:
                        return item
                left = deadline - time.perf_counter()
                if left <= 0:
                    return None
                self.cond.wait(left)

    def pose(self, x, y):
        """Return a PoseStamped at (x, y) in the map frame."""
        from geometry_msgs.msg import PoseStamped
        msg = PoseStamped()
        msg.header.frame_id = 'map'
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation.w = 1.0
        return msg

    def box(self, oid: int, cx: float, cy: float, half: float = 0.2):
        """Return a PolygonInstanceStamped: a square of side 2 ``half`` centred at (cx, cy)."""
        from geometry_msgs.msg import Point32, PolygonInstanceStamped
        msg = PolygonInstanceStamped()
        msg.header.frame_id = 'map'
        msg.polygon.id = oid
        msg.polygon.polygon.points = [
            Point32(x=float(cx + dx), y=float(cy + dy), z=0.0)
            for dx, dy in ((-half, -half), (half, -half), (half, half), (-half, half))]
        return msg

    def timed(self, publish, count: int, settle: float = SETTLE_S) -> Dict:
        """
        Call ``publish(i)`` for i = 0..count (0 is a warm-up) and time each to its Path.

        Returns the latencies (s), the lost count and the diagnostics of the timed plans.
        """
        latencies, lost, first_diag = [], 0, None
        for i in range(count + 1):
            t_pub = time.perf_counter()
            publish(i)
            item = self.wait_path(t_pub)
            if item is None:
                lost += 1
                continue
            if i > 0:
                latencies.append(item[0] - t_pub)
            elif first_diag is None:
                time.sleep(settle)
                first_diag = len(self.diagnostics)
                continue
            time.sleep(settle)          # let the node settle before the next change
        time.sleep(0.1)                 # the last plan's diagnostics
        return {'latencies': latencies, 'lost': lost,
                'diagnostics': self.diagnostics[first_diag or 0:]}

    def boxes_at(self, spots):
        """
        Return a change for :meth:`timed`: change ``i`` moves obstacle 1000 to a new box.

        The box alternates between the two ``spots`` and steps 5 cm on each time, so every
        message is a new obstacle.
        """
        def change(i):
            cx, cy = spots[i % 2]
            self.pub_obstacle.publish(self.box(1000, cx + 0.05 * (i // 2), cy))
        return change

    def close(self) -> None:
        """Stop spinning, then destroy the nodes and the Context."""
        for ex in self._executors:
            ex.shutdown(timeout_sec=2.0)
        for spinner in self._threads:     # spinning ends before any node is destroyed
            spinner.join(timeout=2.0)
        for n in self._nodes:
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        try:
            self._rclpy.shutdown(context=self.context)
        except Exception:  # noqa: BLE001
            pass


def with_bench(overrides, body) -> Dict:
    """
    Return ``body(bench)`` on a new :class:`NodeBench` with ``overrides``, or {'error': why}.

    Failed discovery or anything raised becomes the error (a benchmark reports, it does not
    crash); the bench is closed in every case.
    """
    bench = None
    try:
        bench = NodeBench(overrides)
        if not bench.discover():
            return {'error': 'discovery between the two in-process nodes timed out'}
        return body(bench)
    except Exception as exc:  # noqa: BLE001 - report, do not crash the benchmark
        return {'error': f'{type(exc).__name__}: {exc}'}
    finally:
        if bench is not None:
            bench.close()


def summarise(run: Dict, what: str) -> Dict:
    """Return median / p95 / max of a :meth:`NodeBench.timed` run and the node's own share."""
    arr = np.asarray(run['latencies'])
    out = {'replans': int(len(arr)), 'lost': run['lost'],
           'median_s': float(np.median(arr)), 'p95_s': float(np.percentile(arr, 95)),
           'max_s': float(arr.max()), 'latencies_s': arr.tolist()}
    diags = [d for d in run['diagnostics'] if d.get('status') == 'ok']
    own = [float(d['planning_time_ms']) for d in diags]
    conversion = [float(d['map_conversion_ms']) for d in diags if 'map_conversion_ms' in d]
    added = [a for a in (added_ms(d) for d in diags) if a is not None]
    if own:
        out['node_planning_median_ms'] = float(np.median(own))
    if conversion:
        out['map_conversion_median_ms'] = float(np.median(conversion))
    if added:
        # From the change's arrival in the node to the Path going out, less the plan (and
        # the map's conversion): the node's own share, without the transport both ways.
        out['node_added_median_ms'] = float(np.median(added))
        out['node_added_p95_ms'] = float(np.percentile(added, 95))
    out['summary'] = (
        f'{what}: median {1e3 * out["median_s"]:.1f} ms, p95 {1e3 * out["p95_s"]:.1f} ms over '
        f'{out["replans"]}' + (f' ({out["lost"]} lost)' if out['lost'] else '')
        + (f'; planning inside the node median {np.median(own):.1f} ms' if own else '')
        + (f', map conversion median {np.median(conversion):.1f} ms' if conversion else '')
        + (f'; the node adds {np.median(added):.2f} ms (median) from the change reaching it '
           'to the Path going out' if added else ''))
    return out


def measure(replans: int = 20, scene_path: Optional[str] = None,
            markers: bool = True) -> Dict:
    """Median / p95 latency over ``replans`` obstacle updates; {'error': why} if impossible."""
    try:
        from rclpy.parameter import Parameter
        import cfs_planner.ros.node  # noqa: F401 - fail here, not inside NodeBench
    except Exception as exc:  # noqa: BLE001 - no ROS here: say so in the report
        return {'error': f'the node cannot be imported ({type(exc).__name__}: {exc})'}
    from cfs_planner.benchmark.scenes import default_scene_dir
    scene_path = scene_path or os.path.join(default_scene_dir(), 'seed.yaml')

    def run_on(bench):
        t0 = time.perf_counter()
        bench.pub_start.publish(bench.pose(0.0, 0.0))
        bench.pub_goal.publish(bench.pose(10.0, 0.0))
        if bench.wait_path(t0, 10.0) is None:
            return {'error': 'the node published no path for the seed scene within 10 s'}
        # One near the seed path, one away from it.
        run = bench.timed(bench.boxes_at([(8.8, 2.6), (9.3, 5.2)]), replans)
        if not run['latencies']:
            return {'error': f'no replan answered within {WAIT_S:g} s'}
        out = summarise(run, f'obstacle message -> new Path on {os.path.basename(scene_path)}')
        out.update({'scene': os.path.basename(scene_path), 'domain_id': bench.domain,
                    'markers': bool(markers),
                    'note': 'plan_quiet_period 0: the node plans 0.1 ms after the '
                            'change (its wake timer).'})
        if 'node_planning_median_ms' in out:
            out['note'] += (f" The node's own planning_time_ms (diagnostics) over these "
                            f'plans: median {out["node_planning_median_ms"]:.1f} ms.')
        if 'node_added_median_ms' in out:
            out['note'] += (" The node's change_to_publish_ms less planning_time_ms: median "
                            f'{out["node_added_median_ms"]:.2f} ms.')
        return out

    return with_bench([Parameter('scene_file', value=scene_path),
                       Parameter('plan_quiet_period', value=0.0),
                       Parameter('publish_markers', value=bool(markers)),
                       Parameter('odom_topic', value='')], run_on)
