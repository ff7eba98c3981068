"""
The node's map wiring: the map topic, ``~/load_map`` and ``~/get_plan``.

Each callback checks its input, hands the map or the query to the
:class:`~cfs_planner.ros.world.World` and answers; the conversions are
:mod:`cfs_planner.ros.maps`. A GetPlan answer is planned on what the node holds now and
changes neither the node's goal nor its published plan. A new map is handed over with
the time it arrived and the time its conversion took (from the message or file to the
core's obstacles), for ``/diagnostics``.
"""
import time

from cfs_planner.core.scene import SceneError
import cfs_planner.ros.convert as ros_convert
from cfs_planner.ros.diagnostics import diagnostic_array
from cfs_planner.ros.maps import convert_grid, describe, grid_from_message, grid_message, MapFiles
from cfs_planner.ros.planning import run_plan
from cfs_planner.ros.world import map_obstacles, NotReady
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import OccupancyGrid
import numpy as np


class MapServices:
    """The callbacks of the map topic and the two services, for one PlannerNode."""

    def __init__(self, node, plan_mutex):
        self._node = node
        self._plan_mutex = plan_mutex
        self._files = MapFiles()

    def reconvert(self, held) -> None:
        """Convert the map ``held`` again if the new settings changed the cell rule."""
        node = self._node
        settings = node.world.settings
        if held is None or held is not node.world.map_layer or held is settings.scene_map:
            return   # no map, a new one came with the settings, or the file's own rule
        layer, seconds = convert_grid(held.grid, settings, held)
        if layer is not None and node.world.set_map(layer, node.world.bounds):
            node.get_logger().info(describe(layer, seconds))

    def on_map(self, msg: OccupancyGrid) -> None:
        node = self._node
        topic = 'map'
        arrived = node.get_clock().now().nanoseconds   # a plan's age counts from here
        began = time.perf_counter()
        try:
            # The conversion: the message to the core's grid, its polygons, their obstacles.
            grid = grid_from_message(msg, node.world.settings.frame_id, topic)
            layer, _ = convert_grid(grid, node.world.settings, node.world.map_layer)
            obstacles = None if layer is None else map_obstacles(layer)
        except Exception as err:  # SceneError, or a GEOS error on a pathological grid
            why = str(err) if isinstance(err, SceneError) else f'{type(err).__name__}: {err}'
            node.warn_dropped(topic, f'{why}; the map already held stays')
            return
        seconds = time.perf_counter() - began
        if layer is None:
            node.get_logger().debug('map: the same map again; nothing to convert')
        elif node.world.set_map(layer, arrived_ns=arrived, conversion_s=seconds,
                                obstacles=obstacles):
            node.changed()
            node.get_logger().info(describe(layer, seconds))

    def on_load_map(self, request, response):
        node = self._node
        arrived = node.get_clock().now().nanoseconds
        path = request.map_url[len('file://'):] if request.map_url.startswith('file://') \
            else request.map_url
        began = time.perf_counter()
        response.result, layer, message = self._files.load(path, node.world.settings)
        if layer is None:
            node.get_logger().error(message)
            return response
        obstacles = map_obstacles(layer)
        seconds = time.perf_counter() - began   # reading and converting (a cache hit: ~none)
        if node.world.set_map(layer, arrived_ns=arrived, conversion_s=seconds,
                              obstacles=obstacles):
            node.changed()
        response.map = grid_message(layer.grid, node.world.settings.frame_id,
                                    node.get_clock().now().to_msg())
        node.get_logger().info(message)
        return response

    def on_get_plan(self, request, response):
        node = self._node
        settings, bounds, outcome = node.world.settings, node.world.bounds, None
        stamp = node.get_clock().now().to_msg()
        try:
            start = None if not request.start.header.frame_id else ros_convert.pose_xy(
                request.start.header, request.start.pose, settings.frame_id, bounds,
                '~/get_plan start')
            goal = ros_convert.pose_xy(request.goal.header, request.goal.pose,
                                       settings.frame_id, bounds, '~/get_plan goal')
            orientation = ros_convert.quaternion(request.goal.pose.orientation)[0]
            snap = node.world.query(start, goal)
        except (SceneError, NotReady) as err:
            reason, status = str(err), 'invalid_request'
        else:
            with self._plan_mutex:   # one plan at a time, as ~/replan
                outcome = run_plan(snap)
            reason, status = outcome.reason, outcome.status
        if outcome is not None and outcome.ok:
            response.plan = ros_convert.path_message(outcome.path, settings.frame_id, stamp,
                                                     orientation)
            node.get_logger().info(f'~/get_plan: {len(outcome.path)} points, length '
                                   f'{outcome.result.length:.3f} m')
            return response
        response.plan = ros_convert.path_message(np.zeros((0, 2)), settings.frame_id, stamp)
        message = f'~/get_plan: no plan ({status}): {reason}'
        node.diagnostics_publisher.publish(diagnostic_array(
            f'{node.get_name()}: get_plan', DiagnosticStatus.ERROR, message,
            {'status': status, 'reason': reason}, stamp))
        node.get_logger().error(message)
        return response
