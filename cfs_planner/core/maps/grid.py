"""
The grid value type (a nav_msgs/OccupancyGrid's content) and the rule for blocked cells.

A :class:`GridMap` holds cell values in OccupancyGrid order: ``data[row, col]`` with row 0
at the LOWEST y (a map_server image's top row is the highest y), values 0..100 and -1 for
unknown. Cell ``(row, col)`` is the square ``[ox + col * res, ox + (col + 1) * res] x
[oy + row * res, oy + (row + 1) * res]``. No ROS here: the node hands the message's fields
to :meth:`GridMap.from_occupancy_grid`.
"""
from dataclasses import dataclass
from functools import cached_property
import hashlib
import math
from typing import Sequence, Tuple

from cfs_planner.core.scene import Bounds, SceneError
import numpy as np

UNKNOWN = -1
FREE = 0
OCCUPIED = 100
DEFAULT_OCCUPIED_THRESHOLD = 65   # as Nav2's costmap and the node's parameter


def _origin_xy(origin, source: str) -> Tuple[float, float]:
    """Return (x, y) from (x, y) or (x, y, yaw); a non-zero yaw is refused."""
    try:
        values = [float(v) for v in origin]
    except (TypeError, ValueError):
        raise SceneError(f'{source}: origin: expected numbers [x, y, yaw], '
                         f'got {origin!r}') from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise SceneError(f'{source}: origin: expected finite numbers [x, y, yaw], '
                         f'got {origin!r}')
    if len(values) == 3 and values[2] != 0.0:
        raise SceneError(f'{source}: origin: a rotated map (yaw {values[2]:g}) is not '
                         f'supported; only yaw 0')
    return (values[0], values[1])


@dataclass(frozen=True, eq=False)
class GridMap:
    """
    An occupancy grid: cell values, cell size and the lower-left corner of cell (0, 0).

    ``data`` is an int8 array of shape (height, width), read-only, row 0 the lowest y.
    Construction validates (raises SceneError naming ``source``). Two maps compare by
    identity; :attr:`fingerprint` tells equal content apart cheaply enough to cache on.
    """

    data: np.ndarray
    resolution: float
    origin: Tuple[float, float] = (0.0, 0.0)
    source: str = '<grid>'

    def __post_init__(self):
        source = str(self.source)
        try:
            res = float(self.resolution)
        except (TypeError, ValueError):
            raise SceneError(f'{source}: resolution: expected a number, '
                             f'got {self.resolution!r}') from None
        if not math.isfinite(res) or res <= 0:
            raise SceneError(f'{source}: resolution: must be a finite number > 0, got {res}')
        origin = _origin_xy(self.origin, source)
        data = np.asarray(self.data)
        if data.ndim != 2 or data.shape[0] < 1 or data.shape[1] < 1:
            raise SceneError(f'{source}: expected a 2-D grid with at least one cell, '
                             f'got shape {data.shape}')
        if not np.issubdtype(data.dtype, np.integer):
            raise SceneError(f'{source}: cell values must be integers, got {data.dtype}')
        bad = (data < UNKNOWN) | (data > OCCUPIED)
        if bad.any():
            row, col = (int(v) for v in np.argwhere(bad)[0])
            raise SceneError(f'{source}: cell values must be 0..100 or -1 (unknown), got '
                             f'{int(data[row, col])} at row {row}, column {col} '
                             f'({int(bad.sum())} such cells)')
        for axis, name in ((1, 'x'), (0, 'y')):
            far = origin[1 - axis] + data.shape[axis] * res
            if abs(origin[1 - axis]) > 1e6 or abs(far) > 1e6:
                raise SceneError(f'{source}: the map reaches beyond ±1e6 m in {name}')
        frozen = np.array(data, dtype=np.int8, copy=True)
        frozen.setflags(write=False)
        object.__setattr__(self, 'data', frozen)
        object.__setattr__(self, 'resolution', res)
        object.__setattr__(self, 'origin', origin)
        object.__setattr__(self, 'source', source)

    @classmethod
    def from_occupancy_grid(cls, width, height, resolution, origin, data,
                            source: str = '<OccupancyGrid>') -> 'GridMap':
        """
        Build from a nav_msgs/OccupancyGrid's fields (row-major data, row 0 the lowest y).

        ``origin`` is (x, y) or (x, y, yaw) of the grid's lower-left corner; a non-zero
        yaw and a data length other than width x height raise SceneError.
        """
        try:
            w, h = int(width), int(height)
        except (TypeError, ValueError):
            raise SceneError(f'{source}: width and height must be integers, '
                             f'got {width!r} x {height!r}') from None
        if w < 1 or h < 1:
            raise SceneError(f'{source}: width and height must be >= 1, got {w} x {h}')
        values = np.asarray(data)
        if values.ndim != 1 or values.size != w * h:
            raise SceneError(f'{source}: data has {values.size} values, expected width x '
                             f'height = {w} x {h} = {w * h}')
        if values.dtype.kind not in 'iu':
            # A ROS message gives array('b') or a list of ints; anything else is suspect.
            raise SceneError(f'{source}: data must be integers, got {values.dtype}')
        return cls(values.reshape(h, w), resolution, _origin_xy(origin, source), source)

    @property
    def width(self) -> int:
        """Cells along x (columns)."""
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        """Cells along y (rows)."""
        return int(self.data.shape[0])

    @property
    def extent(self) -> Bounds:
        """Return the rectangle the grid covers, as the core's :class:`Bounds`."""
        ox, oy = self.origin
        return Bounds(ox, oy, ox + self.width * self.resolution,
                      oy + self.height * self.resolution)

    @cached_property
    def fingerprint(self) -> str:
        """Return a digest of values, size, resolution and origin (equal maps, equal digests)."""
        digest = hashlib.blake2b(digest_size=16)
        digest.update(repr((self.data.shape, self.resolution, self.origin)).encode())
        digest.update(self.data.tobytes())
        return digest.hexdigest()

    def cell_of(self, point: Sequence[float]) -> Tuple[int, int]:
        """Return (row, col) of the cell holding ``point`` (may lie outside the grid)."""
        ox, oy = self.origin
        return (int(math.floor((point[1] - oy) / self.resolution)),
                int(math.floor((point[0] - ox) / self.resolution)))


def check_threshold(occupied_threshold) -> int:
    """Return the threshold as an int in 1..100, or raise SceneError."""
    if isinstance(occupied_threshold, bool) or not isinstance(
            occupied_threshold, (int, float, np.integer, np.floating)):
        raise SceneError(f'occupied_threshold: expected a number in 1..100, '
                         f'got {occupied_threshold!r}')
    value = float(occupied_threshold)
    if not (1 <= value <= OCCUPIED):
        raise SceneError(f'occupied_threshold: must be in 1..100, got {occupied_threshold!r}')
    return int(math.ceil(value))


def blocked_cells(grid: GridMap, occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD,
                  allow_unknown: bool = False) -> np.ndarray:
    """
    Return a bool array (height, width): True where a cell is an obstacle.

    A cell is blocked when its value is at or above ``occupied_threshold`` (1..100), and,
    unless ``allow_unknown``, when it is unknown (-1).
    """
    threshold = check_threshold(occupied_threshold)
    blocked = grid.data >= threshold
    if not allow_unknown:
        blocked |= grid.data == UNKNOWN
    return blocked
