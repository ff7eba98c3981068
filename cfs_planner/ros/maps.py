"""
The node's maps: nav_msgs/OccupancyGrid to and from the core's grid, and map files loaded.

A grid from the ``map`` topic is checked here (frame, size, resolution; the core's
:class:`~cfs_planner.core.maps.grid.GridMap` checks the rest) and converted to polygons
with the node's ``occupied_threshold`` and ``allow_unknown``; the same grid again costs a
digest, not a conversion. ``~/load_map`` reads a map_server YAML through a
:class:`~cfs_planner.core.maps.layer.MapCache` and answers with LoadMap's result codes.
"""
import array
import os
import time
from typing import Optional, Tuple

from cfs_planner.core.maps.grid import GridMap
from cfs_planner.core.maps.layer import convert, MapCache, MapLayer
from cfs_planner.core.scene import SceneError
from cfs_planner.ros.convert import check_frame, quaternion, yaw_of
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import LoadMap
import numpy as np

# Map files converted at most once while the node runs (by path, stamps and rule).
CACHE_SIZE = 4


def grid_from_message(msg: OccupancyGrid, frame_id: str, topic: str) -> GridMap:
    """Return the grid of an OccupancyGrid in ``frame_id``; raise SceneError naming why."""
    check_frame(msg.header, frame_id)
    info = msg.info
    q, _ = quaternion(info.origin.orientation, f'{topic} info.origin.orientation')
    yaw = 0.0 if q is None else yaw_of(q)
    origin = (float(info.origin.position.x), float(info.origin.position.y), yaw)
    data = np.frombuffer(msg.data, dtype=np.int8) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data)
    return GridMap.from_occupancy_grid(info.width, info.height, info.resolution, origin, data,
                                       source=topic)


def grid_message(grid: GridMap, frame_id: str, stamp) -> OccupancyGrid:
    """Return ``grid`` as an OccupancyGrid (row 0 the lowest y, as the message has it)."""
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.info.map_load_time = stamp
    msg.info.resolution = float(grid.resolution)
    msg.info.width, msg.info.height = grid.width, grid.height
    msg.info.origin.position.x, msg.info.origin.position.y = map(float, grid.origin)
    msg.info.origin.orientation.w = 1.0
    msg.data = array.array('b', grid.data.tobytes())
    return msg


def describe(layer: MapLayer, seconds: float) -> str:
    """Return the log line about a map taken as the map layer."""
    grid = layer.grid
    return (f'{grid.source}: {grid.width} x {grid.height} cells of {grid.resolution:g} m, '
            f'{len(layer.polygons)} obstacle polygons (converted in {1000 * seconds:.0f} ms)')


def convert_grid(grid: GridMap, settings, held: Optional[MapLayer]
                 ) -> Tuple[Optional[MapLayer], float]:
    """Convert ``grid`` by the settings' rule; (None, 0) when ``held`` is that already."""
    if held is not None and held.grid.fingerprint == grid.fingerprint \
            and held.allow_unknown == settings.allow_unknown \
            and held.occupied_threshold == settings.occupied_threshold:
        return None, 0.0
    began = time.perf_counter()
    layer = convert(grid, settings.allow_unknown, settings.occupied_threshold)
    return layer, time.perf_counter() - began


class MapFiles:
    """Map files loaded at run time (``~/load_map``), each converted once per rule."""

    def __init__(self):
        self._cache = MapCache(CACHE_SIZE)

    def load(self, path: str, settings) -> Tuple[int, Optional[MapLayer], str]:
        """Return (LoadMap result code, the layer or None, a message for the log)."""
        if not path or not os.path.isfile(path):
            return LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST, None, \
                f'~/load_map: {path!r}: no such map file'
        try:
            layer, seconds = self._cache.load(path, settings.allow_unknown,
                                              settings.occupied_threshold)
        except SceneError as err:
            # map_file names the image in its errors: anything else is the YAML's fields
            image = ': image ' in str(err) and 'missing field' not in str(err)
            code = LoadMap.Response.RESULT_INVALID_MAP_DATA if image \
                else LoadMap.Response.RESULT_INVALID_MAP_METADATA
            return code, None, f'~/load_map: {err}'
        except Exception as err:  # e.g. a GEOS error on a pathological map
            return LoadMap.Response.RESULT_UNDEFINED_FAILURE, None, \
                f'~/load_map: {path}: {type(err).__name__}: {err}'
        return LoadMap.Response.RESULT_SUCCESS, layer, describe(layer, seconds)
