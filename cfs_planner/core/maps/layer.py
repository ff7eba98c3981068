"""
A map file read and converted once: the grid and its polygons, cached by file and rule.

Several scenes on one map (the command line, a benchmark) pay for the reading and the
conversion once: :class:`MapCache` keys a conversion by the map YAML's real path, size and
modification time, its image's too, and the blocked-cell rule (threshold, unknown). No ROS.
"""
from collections import OrderedDict
from dataclasses import dataclass
import os
import threading
import time
from typing import Tuple

from cfs_planner.core.maps.grid import check_threshold, DEFAULT_OCCUPIED_THRESHOLD, GridMap
from cfs_planner.core.maps.map_file import load_map_and_image
from cfs_planner.core.maps.polygons import grid_polygons
from cfs_planner.core.scene import Obstacle
import numpy as np


@dataclass(frozen=True, eq=False)
class MapLayer:
    """A grid and the polygons covering its blocked cells (world coordinates)."""

    grid: GridMap
    polygons: np.ndarray          # object array of shapely Polygon
    allow_unknown: bool = False
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD

    def obstacles(self, first_id: int = 1) -> Tuple[Obstacle, ...]:
        """Return the polygons as core Obstacles numbered from ``first_id``."""
        return tuple(Obstacle(int(first_id) + k, p) for k, p in enumerate(self.polygons))


def convert(grid: GridMap, allow_unknown: bool = False,
            occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD) -> MapLayer:
    """Convert a grid into a MapLayer (no cache)."""
    threshold = check_threshold(occupied_threshold)
    return MapLayer(grid, grid_polygons(grid, threshold, allow_unknown), bool(allow_unknown),
                    threshold)


def _stamp(path: str):
    try:
        info = os.stat(path)
    except OSError:
        return None
    return (info.st_size, info.st_mtime_ns, info.st_ino)


class MapCache:
    """Remembers the last ``size`` conversions; thread-safe."""

    def __init__(self, size: int = 8):
        self.size = int(size)
        self._entries = OrderedDict()   # key -> (image path, image stamp, layer)
        self._lock = threading.Lock()

    def load(self, path, allow_unknown: bool = False,
             occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD) -> Tuple[MapLayer, float]:
        """
        Return (layer, seconds spent reading and converting; 0.0 when reused).

        Raises SceneError, naming the map file, as :func:`~.map_file.load_map` does.
        """
        threshold = check_threshold(occupied_threshold)
        real = os.path.realpath(str(path))
        key = (real, _stamp(real), bool(allow_unknown), threshold)
        with self._lock:
            entry = self._entries.get(key)
            if entry is not None and _stamp(entry[0]) == entry[1]:
                self._entries.move_to_end(key)
                return entry[2], 0.0
        t0 = time.perf_counter()
        grid, image = load_map_and_image(str(path))
        layer = convert(grid, allow_unknown, threshold)
        seconds = time.perf_counter() - t0
        image = os.path.realpath(image)
        with self._lock:
            self._entries[key] = (image, _stamp(image), layer)
            self._entries.move_to_end(key)
            while len(self._entries) > self.size:
                self._entries.popitem(last=False)
        return layer, seconds

    def clear(self):
        """Forget every conversion."""
        with self._lock:
            self._entries.clear()
