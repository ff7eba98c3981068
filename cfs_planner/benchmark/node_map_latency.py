"""
The node's latency on a map, in-process: a new map, or an obstacle, to the new Path.

On :class:`~cfs_planner.benchmark.node_latency.NodeBench` (one private Context, the node
on a multi-threaded executor, ``plan_quiet_period`` 0, markers on as the node ships): Nav2's
depot is published on the ``map`` topic, a start and a goal more than 3 m apart in its
largest free region are set, and then

- **new map:** the same grid with a few cells blocked, alternately on the path (the plan
  must go around them) and away from it, as a SLAM map grows: each message differs, so
  each is converted and planned on; timed from the map message published to the new Path;
- **obstacle on the map:** a 0.4 m box dropped alternately on and off the path, timed from
  the obstacle message to the new Path.

The node's share is its own ``change_to_publish_ms`` less ``planning_time_ms`` and, for a
new map, less ``map_conversion_ms``: converting the grid to polygons is work the planner
needs before it can plan, so it counts as planning, as the issue's "first plan on a new
map (conversion included)" does. Reading the message into a grid, the World's bookkeeping
and publishing stay in the node's share.
"""
import os
import time
from typing import Dict, List, Optional

import numpy as np

DEFAULT_MAP = 'depot'
RADIUS = 0.2
# Cells blocked per changed map (a square of BLOCK x BLOCK cells).
BLOCK = 3


def _pair_and_spots(grid, radius: float):
    """Return (start, goal) on ``grid`` and the clearance of every cell (m)."""
    from cfs_planner.benchmark import map_pairs
    from cfs_planner.core.maps.grid import blocked_cells
    from scipy.ndimage import distance_transform_edt
    blocked = blocked_cells(grid)
    clear = distance_transform_edt(~blocked) * grid.resolution
    region = map_pairs.largest_region(map_pairs.eligible_cells(clear, radius), ~blocked)
    (a, b), = map_pairs.map_pairs(region, grid.resolution, 1)
    return (_centre(grid, a), _centre(grid, b)), clear


def _centre(grid, cell):
    row, col = cell
    return (grid.origin[0] + (col + 0.5) * grid.resolution,
            grid.origin[1] + (row + 0.5) * grid.resolution)


def _roomy_cell(grid, clear, point, room: float):
    """Return the cell nearest ``point`` with at least ``room`` clearance (m)."""
    rows, cols = np.nonzero(clear >= room)
    if not len(rows):
        raise ValueError(f'no cell of the map has {room:g} m of clearance')
    row, col = grid.cell_of(point)
    k = int(np.argmin((rows - row) ** 2 + (cols - col) ** 2))
    return int(rows[k]), int(cols[k])


def measure(changes: int = 10, map_path: Optional[str] = None, markers: bool = True) -> Dict:
    """Time new maps and obstacles on a map through the node; {'error': why} if impossible."""
    try:
        from rclpy.parameter import Parameter
        from cfs_planner.benchmark.node_latency import summarise, with_bench
        from cfs_planner.ros.maps import grid_message
    except Exception as exc:  # noqa: BLE001 - no ROS here: say so in the report
        return {'error': f'the node cannot be imported ({type(exc).__name__}: {exc})'}
    from cfs_planner.core.maps.grid import GridMap
    from cfs_planner.core.maps.map_file import load_map
    if map_path is None:
        from cfs_planner.benchmark.maps_suite import map_dir
        directory = map_dir()
        if directory is None:
            return {'error': 'no maps/ in the repository nor ../shared/maps'}
        map_path = os.path.join(directory, f'{DEFAULT_MAP}.yaml')
    name = os.path.splitext(os.path.basename(map_path))[0]

    def run_on(bench):
        grid = load_map(map_path)
        (start, goal), clear = _pair_and_spots(grid, RADIUS)

        def grid_msg(data):
            g = GridMap(data, grid.resolution, grid.origin, source=name)
            stamp = bench.node.get_clock().now().to_msg()
            return grid_message(g, 'map', stamp)

        t0 = time.perf_counter()
        bench.pub_map.publish(grid_msg(grid.data))
        deadline = time.perf_counter() + 30.0
        while bench.node.world.map_layer is None:   # the poses are checked against its extent
            if time.perf_counter() > deadline:
                return {'error': f'the node did not take {name} within 30 s'}
            time.sleep(0.005)
        bench.pub_start.publish(bench.pose(*start))
        bench.pub_goal.publish(bench.pose(*goal))
        first = bench.wait_path(t0, 30.0)
        if first is None:
            return {'error': f'the node published no path on {name} within 30 s'}
        first_s = first[0] - t0
        time.sleep(0.2)
        path_mid = ((start[0] + goal[0]) / 2, (start[1] + goal[1]) / 2)
        on_cell = _roomy_cell(grid, clear, path_mid, RADIUS + 0.4)
        far_cell = _roomy_cell(grid, clear, (grid.origin[0], grid.origin[1]), RADIUS + 0.4)
        maps = []
        for k in range(changes + 1):
            row, col = on_cell if k % 2 else far_cell
            row += k // 2          # a different change each time: every map is new
            data = np.array(grid.data)
            data[row:row + BLOCK, col:col + BLOCK] = 100
            maps.append(grid_msg(data))
        map_run = bench.timed(lambda i: bench.pub_map.publish(maps[i]), changes, settle=0.05)
        # the original map back, then boxes on it
        bench.pub_map.publish(grid_msg(grid.data))
        time.sleep(0.5)
        box_run = bench.timed(bench.boxes_at([_centre(grid, on_cell), _centre(grid, far_cell)]),
                              changes)
        out = {'map': name, 'domain_id': bench.domain, 'markers': bool(markers),
               'start': list(start), 'goal': list(goal), 'first_plan_s': first_s}
        for key, run, what in (('new_map', map_run, f'new map -> new Path on {name}'),
                               ('obstacle', box_run,
                                f'obstacle message -> new Path on {name}')):
            out[key] = summarise(run, what) if run['latencies'] else {
                'error': f'no plan answered within the wait ({run["lost"]} lost)'}
        out['summary'] = '; '.join(out[k].get('summary', out[k].get('error', ''))
                                   for k in ('new_map', 'obstacle'))
        return out

    return with_bench([Parameter('plan_quiet_period', value=0.0),
                       Parameter('robot_radius', value=RADIUS),
                       Parameter('publish_markers', value=bool(markers)),
                       Parameter('odom_topic', value='')], run_on)


def target_items(seed: Optional[Dict], on_map: Optional[Dict]) -> List[Dict]:
    """
    Return the issue's node target, with both figures: an obstacle message and a new map.

    Met when every median measured is within the target; not measured without the node.
    """
    from cfs_planner.benchmark.node_latency import TARGET_ADDED_MS
    what = ('node: from an obstacle message or a new map to the new Path, the node adds at '
            "most this to the planning time (median, in-process; a new map's conversion "
            'counts as planning)')
    goal = f'<= {TARGET_ADDED_MS:g} ms'
    figures = []
    if seed and 'node_added_median_ms' in seed:
        figures.append(('obstacle message', seed.get('scene', 'seed'), seed))
    if on_map and not on_map.get('error'):
        for key, label in (('obstacle', 'obstacle message'), ('new_map', 'new map')):
            if 'node_added_median_ms' in on_map.get(key, {}):
                figures.append((label, on_map['map'], on_map[key]))
    if not figures:
        why = '; '.join(str(r['error']) for r in (seed, on_map) if r and r.get('error'))
        return [{'target': what, 'goal': goal, 'measured': 'not measured'
                 + (f': {why}' if why else ' (--no-node)'), 'met': None}]
    parts = []
    for label, where, run in figures:
        text = f'{label} {run["node_added_median_ms"]:.2f} ms ({where}'
        if 'map_conversion_median_ms' in run:
            text += f'; conversion {run["map_conversion_median_ms"]:.1f} ms'
        parts.append(text + f', {run["replans"]} changes)')
    has_map = any(label == 'new map' for label, _, _ in figures)
    met = all(run['node_added_median_ms'] <= TARGET_ADDED_MS for _, _, run in figures)
    return [{'target': what, 'goal': goal, 'measured': '; '.join(parts)
             + ('' if has_map else '; new map not measured'),
             'met': met if has_map else None}]


def text(on_map: Optional[Dict]) -> str:
    """Return the sentence on the node on a map, for results.md and the README section."""
    if not on_map:
        return 'The node on a map: not measured (--no-node).'
    if on_map.get('error'):
        return f'The node on a map: not measured: {on_map["error"]}'
    return (f"The node on a map (in-process, Nav2's {on_map['map']}, robot radius {RADIUS:g} "
            f'm, plan_quiet_period 0, markers on; first plan {1e3 * on_map["first_plan_s"]:.0f}'
            f' ms from the map message): {on_map["summary"]}. A new map is the same grid with '
            f'{BLOCK} x {BLOCK} cells blocked, alternately on and off the path, each message '
            'different (as a SLAM map grows); its conversion (message to grid, polygons and '
            "the core's obstacles) counts as planning, the rest (the World's bookkeeping, "
            "the wake timer, the plan's set-up, publishing) is what the node adds.")
