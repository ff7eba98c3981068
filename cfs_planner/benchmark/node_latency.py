"""
Replan latency through the ROS node, in-process: obstacle published -> new Path received.

The planner node and a client node share one private rclpy Context on a random
ROS_DOMAIN_ID (loopback only), spun by one multi-threaded executor. The node plans on the
seed scene (scene_file) with ``plan_quiet_period`` 0, so the latency is the node's wake
timer (half a millisecond), the plan, the node's bookkeeping and the transport both ways.
Each replan publishes one obstacle (alternately placed on and off the current path) and
waits for the next non-empty Path.
"""
import os
import random
import threading
import time
from typing import Dict, Optional

import numpy as np

# A replan that takes longer than this (s) is counted as lost.
WAIT_S = 5.0


def _domain() -> int:
    return random.SystemRandom().randint(120, 200)


def measure(replans: int = 20, scene_path: Optional[str] = None) -> Dict:
    """Median / p95 latency over ``replans`` obstacle updates; {'error': why} if impossible."""
    try:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
        from rclpy.logging import LoggingSeverity
        from rclpy.parameter import Parameter
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped
        from nav_msgs.msg import Path
        from cfs_planner.ros.node import PlannerNode
        from cfs_planner.ros.path_wire import pose_count
    except Exception as exc:  # noqa: BLE001 - no ROS here: say so in the report
        return {'error': f'the node cannot be imported ({type(exc).__name__}: {exc})'}
    from cfs_planner.benchmark.scenes import default_scene_dir
    scene_path = scene_path or os.path.join(default_scene_dir(), 'seed.yaml')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = _domain()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = None
    executors = []
    threads = []
    nodes = []
    try:
        node = PlannerNode(context=context, parameter_overrides=[
            Parameter('scene_file', value=scene_path),
            Parameter('plan_quiet_period', value=0.0),
            Parameter('publish_markers', value=False),
            Parameter('odom_topic', value='')])
        nodes.append(node)
        node.get_logger().set_level(LoggingSeverity.WARN)    # no line per plan on stderr
        client = rclpy.create_node('cfs_bench_client', context=context)
        nodes.append(client)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                              reliability=ReliabilityPolicy.RELIABLE)
        cond = threading.Condition()
        received = []          # (time, number of poses)

        def on_path(data):
            # Serialised: the time a client spends turning hundreds of poses into Python
            # objects is the client's, not the node's (a C++ controller takes microseconds).
            with cond:
                received.append((time.perf_counter(), pose_count(data)))
                cond.notify_all()

        client.create_subscription(Path, 'plan', on_path, latched, raw=True)
        plan_ms = []           # the node's own planning_time_ms of each plan (diagnostics)
        added_ms = []          # change_to_publish_ms - planning_time_ms of each plan

        def on_diagnostics(msg):
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                try:
                    planning = float(values['planning_time_ms'])
                except (KeyError, ValueError):
                    continue
                plan_ms.append(planning)
                if 'change_to_publish_ms' in values:
                    added_ms.append(float(values['change_to_publish_ms']) - planning)

        client.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        pub_ob = client.create_publisher(PolygonInstanceStamped, 'obstacles', reliable)
        pub_start = client.create_publisher(PoseStamped, 'start_pose', 10)
        pub_goal = client.create_publisher(PoseStamped, 'goal_pose', 10)
        # the node as it runs in production (multi-threaded); the client on its own thread
        executor = MultiThreadedExecutor(num_threads=2, context=context)
        executor.add_node(node)
        client_executor = SingleThreadedExecutor(context=context)
        client_executor.add_node(client)
        executors.append(client_executor)
        for ex in (executor, client_executor):
            spinner = threading.Thread(target=ex.spin, daemon=True)
            spinner.start()
            threads.append(spinner)

        def wait_for(pred, since, timeout):
            deadline = time.perf_counter() + timeout
            with cond:
                while True:
                    for item in received:
                        if item[0] >= since and pred(item):
                            return item
                    left = deadline - time.perf_counter()
                    if left <= 0:
                        return None
                    cond.wait(left)

        def pose(x, y):
            msg = PoseStamped()
            msg.header.frame_id = 'map'
            msg.pose.position.x, msg.pose.position.y = float(x), float(y)
            msg.pose.orientation.w = 1.0
            return msg

        # wait until the node sees the client's subscriptions (discovery)
        t_disc = time.perf_counter()
        while (pub_start.get_subscription_count() == 0 or pub_ob.get_subscription_count() == 0
               or pub_goal.get_subscription_count() == 0):
            if time.perf_counter() - t_disc > 10:
                return {'error': 'discovery between the two in-process nodes timed out'}
            time.sleep(0.01)
        t0 = time.perf_counter()
        pub_start.publish(pose(0.0, 0.0))
        pub_goal.publish(pose(10.0, 0.0))
        first = wait_for(lambda it: it[1] > 0, t0, 10.0)
        if first is None:
            return {'error': 'the node published no path for the seed scene within 10 s'}
        latencies, lost = [], 0
        plans_before = None
        spots = [(8.8, 2.6), (9.3, 5.2)]       # one near the seed path, one away from it
        for i in range(replans + 1):            # the first one is a warm-up
            cx, cy = spots[i % 2]
            cx += 0.05 * (i // 2)
            msg = PolygonInstanceStamped()
            msg.header.frame_id = 'map'
            msg.polygon.id = 1000
            msg.polygon.polygon.points = [Point32(x=float(cx + dx), y=float(cy + dy), z=0.0)
                                          for dx, dy in ((-.2, -.2), (.2, -.2), (.2, .2),
                                                         (-.2, .2))]
            t_pub = time.perf_counter()
            pub_ob.publish(msg)
            item = wait_for(lambda it: it[1] > 0, t_pub, WAIT_S)
            if item is None:
                lost += 1
                continue
            if i > 0:
                latencies.append(item[0] - t_pub)
            elif plans_before is None:
                plans_before = (len(plan_ms), len(added_ms))
            time.sleep(0.03)                   # let the node settle before the next change
        if not latencies:
            return {'error': f'no replan answered within {WAIT_S:g} s'}
        arr = np.asarray(latencies)
        out = {'scene': os.path.basename(scene_path), 'replans': int(len(arr)), 'lost': lost,
               'median_s': float(np.median(arr)), 'p95_s': float(np.percentile(arr, 95)),
               'max_s': float(arr.max()), 'domain_id': domain, 'latencies_s': arr.tolist(),
               'note': 'plan_quiet_period 0: the node plans half a millisecond after the '
                       'change (its wake timer).'}
        own = plan_ms[(plans_before or (0, 0))[0]:]
        added = added_ms[(plans_before or (0, 0))[1]:]
        if own:
            out['node_planning_median_ms'] = float(np.median(own))
            out['note'] += (f" The node's own planning_time_ms (diagnostics) over these plans: "
                            f'median {np.median(own):.1f} ms.')
        if added:
            # From the change's arrival in the node to the Path going out, less the plan:
            # the node's own share, without the transport both ways.
            out['node_added_median_ms'] = float(np.median(added))
            out['note'] += (" The node's change_to_publish_ms less planning_time_ms: median "
                            f'{np.median(added):.2f} ms.')
        out['summary'] = (f'median {1e3 * out["median_s"]:.1f} ms, p95 {1e3 * out["p95_s"]:.1f}'
                          f' ms over {out["replans"]} replans'
                          + (f' (planning inside the node: median {np.median(own):.1f} ms'
                             if own else '')
                          + (f'; the node adds {np.median(added):.2f} ms from the change '
                             'reaching it to the Path going out' if added else '')
                          + (')' if own else ''))
        return out
    except Exception as exc:  # noqa: BLE001 - report, do not crash the benchmark
        return {'error': f'{type(exc).__name__}: {exc}'}
    finally:
        for ex in ([executor] if executor is not None else []) + executors:
            ex.shutdown(timeout_sec=2.0)
        for spinner in threads:          # spinning ends before any node is destroyed
            spinner.join(timeout=2.0)
        for n in nodes:
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        try:
            rclpy.shutdown(context=context)
        except Exception:  # noqa: BLE001
            pass
