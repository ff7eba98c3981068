"""
The grid peers of the maps suite: clearance by a distance transform, and a grid Dijkstra.

:class:`Grid` is a boolean blocked-cell array (row 0 = lowest y, as in an OccupancyGrid)
with its resolution and origin. :func:`clearance` gives every cell centre a lower bound on
its distance to the blocked cells (taken as exact squares) and to the map's edges, from
scipy's Euclidean distance transform: this is the inflation a costmap does. The
:class:`GridDijkstra` is scikit-image's ``MCP_Geometric``, 8-connected, in C: NavFn's
algorithm on the cells whose clearance keeps every straight move between neighbouring
centres the robot radius away from every blocked square.
"""
from dataclasses import dataclass
import math
import time
from typing import Optional, Tuple

import numpy as np

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class Grid:
    """Blocked cells (bool, (height, width), row 0 = lowest y), cell size and lower-left corner."""

    blocked: np.ndarray
    resolution: float
    origin: Tuple[float, float]

    @property
    def shape(self) -> Tuple[int, int]:
        """(height, width) in cells."""
        return self.blocked.shape

    @property
    def extent(self) -> Tuple[float, float, float, float]:
        """(min_x, min_y, max_x, max_y) of the map in metres."""
        h, w = self.blocked.shape
        x0, y0 = self.origin
        return (x0, y0, x0 + w * self.resolution, y0 + h * self.resolution)

    def center(self, row: int, col: int) -> Tuple[float, float]:
        """Return the centre of cell (row, col) in metres."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution)

    def cell_of(self, point) -> Tuple[int, int]:
        """Return the (row, col) of the cell holding ``point`` (clipped into the grid)."""
        h, w = self.blocked.shape
        col = int(math.floor((point[0] - self.origin[0]) / self.resolution))
        row = int(math.floor((point[1] - self.origin[1]) / self.resolution))
        return (min(max(row, 0), h - 1), min(max(col, 0), w - 1))


def clearance(grid: Grid) -> np.ndarray:
    """
    Return a lower bound (metres) on each cell centre's distance to blocked squares and edges.

    The transform measures centre to nearest blocked centre (D cells); every blocked square
    is then at least ``(D - sqrt(2)/2) * resolution`` away, and at most half a cell nearer
    than that bound says (the bound is conservative by at most 0.21 cells). Blocked cells
    get negative values.
    """
    from scipy.ndimage import distance_transform_edt
    res = grid.resolution
    blocked = grid.blocked
    if blocked.any():
        d = distance_transform_edt(~blocked) * res - res * SQRT2 / 2.0
    else:
        d = np.full(blocked.shape, np.inf)
    d[blocked] = -res
    h, w = blocked.shape
    rows = (np.arange(h) + 0.5) * res
    cols = (np.arange(w) + 0.5) * res
    edge_r = np.minimum(rows, rows[::-1])[:, None]
    edge_c = np.minimum(cols, cols[::-1])[None, :]
    return np.minimum(d, np.minimum(edge_r, edge_c))


def move_threshold(radius: float, step: float) -> float:
    """
    Clearance two points ``step`` apart need so the segment between them keeps ``radius``.

    Along the segment every point is within step/2 of an end; the union of the two discs of
    this radius around the ends holds a disc of ``radius`` around every such point.
    """
    return math.sqrt(radius * radius + step * step / 4.0)


class GridDijkstra:
    """
    An 8-connected Dijkstra over cell centres (scikit-image ``MCP_Geometric``, C).

    Built once per map: :attr:`inflation_s` is the time of the distance transform and the
    free-cell mask (a costmap's inflation), :attr:`setup_s` that of scikit-image's graph
    set-up over the grid, kept for every query on the map (generous to the peer: NavFn
    copies its costmap per plan); each :meth:`plan` times only the search and the
    traceback. :meth:`replan` plans with an added box and times what that needs. Start and
    goal must be cell centres of free cells (as the suite's pairs are).
    """

    def __init__(self, grid: Grid, radius: float, clear: Optional[np.ndarray] = None):
        self.grid = grid
        self.radius = float(radius)
        t0 = time.perf_counter()
        if clear is None:
            clear = clearance(grid)
        # A diagonal move is the longest; its midpoint is the worst point of the segment.
        self.free = clear >= move_threshold(self.radius, grid.resolution * SQRT2)
        self.costs = np.where(self.free, 1.0, np.inf)
        self.inflation_s = time.perf_counter() - t0
        self.clear = clear
        from skimage.graph import MCP_Geometric
        t0 = time.perf_counter()
        self.mcp = MCP_Geometric(self.costs, fully_connected=True)
        self.setup_s = time.perf_counter() - t0

    def plan(self, start, goal) -> Tuple[Optional[np.ndarray], float]:
        """Return (path (M, 2) from start to goal or None, search seconds)."""
        t0 = time.perf_counter()
        cells = self._search(self.mcp, self.free, start, goal)
        elapsed = time.perf_counter() - t0
        return self._path(cells, start, goal), elapsed

    def replan(self, start, goal, box) -> Tuple[Optional[np.ndarray], float]:
        """
        Return (path or None, seconds) after ``box`` (min_x, min_y, max_x, max_y) is added.

        The seconds count what a grid planner has to redo for the new obstacle, and no
        more: the clearance of the cells near the box (the box taken as an exact
        rectangle; no other cell's can change) and their free flags, updated in place,
        scikit-image's graph over the new costs (it cannot take new costs in place; NavFn
        copies its costmap for every plan anyway), and the search. The map's own inflation
        is kept, and the window the box changed is restored after the timing.
        """
        t0 = time.perf_counter()
        grid, res = self.grid, self.grid.resolution
        h, w = grid.shape
        reach = move_threshold(self.radius, res * SQRT2)
        x0, y0 = grid.origin
        bx0, by0, bx1, by1 = (float(v) for v in box)
        # Every cell whose centre is nearer than ``reach`` to the box (one cell to spare).
        c0 = max(int(math.floor((bx0 - reach - x0) / res)) - 1, 0)
        c1 = min(int(math.ceil((bx1 + reach - x0) / res)) + 1, w)
        r0 = max(int(math.floor((by0 - reach - y0) / res)) - 1, 0)
        r1 = min(int(math.ceil((by1 + reach - y0) / res)) + 1, h)
        free, costs = self.free, self.costs
        # (r0, c0 are >= 0 already; a negative stop would count from the end.)
        window = (slice(r0, max(r1, 0)), slice(c0, max(c1, 0)))
        # The box goes into the map's own grids, as a costmap takes a new obstacle; only
        # its window is saved, and put back after the timing (the next query sees the map).
        saved = free[window].copy(), costs[window].copy()
        try:
            if c0 < c1 and r0 < r1:
                cx = x0 + (np.arange(c0, c1) + 0.5) * res
                cy = y0 + (np.arange(r0, r1) + 0.5) * res
                dx = np.maximum(np.maximum(bx0 - cx, cx - bx1), 0.0)
                dy = np.maximum(np.maximum(by0 - cy, cy - by1), 0.0)
                near = np.hypot(dx[None, :], dy[:, None]) < reach
                free[window] &= ~near
                costs[window][near] = np.inf
            from skimage.graph import MCP_Geometric
            mcp = MCP_Geometric(costs, fully_connected=True)   # copies the costs
            cells = self._search(mcp, free, start, goal)
            elapsed = time.perf_counter() - t0
        finally:
            free[window], costs[window] = saved
        return self._path(cells, start, goal), elapsed

    def _search(self, mcp, free, start, goal) -> Optional[np.ndarray]:
        """Return the cells (K, 2) of the shortest 8-connected way, or None."""
        a = self.grid.cell_of(start)
        b = self.grid.cell_of(goal)
        if not (free[a] and free[b]):
            return None
        cumulative, _ = mcp.find_costs([a], [b], find_all_ends=True)
        if not np.isfinite(cumulative[b]):
            return None
        return np.asarray(mcp.traceback(b), dtype=float)

    def _path(self, cells, start, goal) -> Optional[np.ndarray]:
        """Return the cells' centres as a path from ``start`` to ``goal`` (None stays None)."""
        if cells is None:
            return None
        res = self.grid.resolution
        path = np.column_stack((self.grid.origin[0] + (cells[:, 1] + 0.5) * res,
                                self.grid.origin[1] + (cells[:, 0] + 0.5) * res))
        path[0] = start
        path[-1] = goal
        return _drop_collinear(path)


def _drop_collinear(path: np.ndarray) -> np.ndarray:
    """Drop the interior points of straight runs (the length is unchanged)."""
    if len(path) < 3:
        return path
    d = np.diff(path, axis=0)
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    dot = np.einsum('ij,ij->i', d[:-1], d[1:])
    keep = np.ones(len(path), dtype=bool)
    keep[1:-1] = ~((np.abs(cross) < 1e-12) & (dot > 0))
    return path[keep]
