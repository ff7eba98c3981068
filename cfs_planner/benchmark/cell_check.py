"""
The maps suite's judge: every returned path against the exact blocked cells, with shapely.

Independent of the planner's own checker and of any polygon simplification: the blocked
cells become axis-aligned rectangles (runs of a row, merged with identical runs of the rows
above), exactly their squares' union, in one STRtree. A path is valid when every segment
keeps at least ``radius - tolerance`` from every rectangle and every vertex lies in the map
extent shrunk by the same amount (the extent is convex, so the segments do too).
"""
from typing import Dict, List, Tuple

from cfs_planner.benchmark.grid_peers import Grid
import numpy as np
import shapely
from shapely import STRtree

TOLERANCE = 1e-3      # metres: the clearance a path may lack, as issue 11 states it


def cell_rectangles(grid: Grid) -> np.ndarray:
    """Return (K, 4) [col0, row0, col1, row1) cell rectangles whose union is the blocked cells."""
    blocked = grid.blocked
    h, w = blocked.shape
    pad = np.zeros((h, w + 2), dtype=np.int8)
    pad[:, 1:-1] = blocked
    edges = np.diff(pad, axis=1)
    open_runs: Dict[Tuple[int, int], int] = {}
    out: List[Tuple[int, int, int, int]] = []
    for row in range(h):
        starts = np.flatnonzero(edges[row] == 1)
        ends = np.flatnonzero(edges[row] == -1)
        runs = set(zip(starts.tolist(), ends.tolist()))
        for key in [k for k in open_runs if k not in runs]:
            out.append((key[0], open_runs.pop(key), key[1], row))
        for key in runs:
            open_runs.setdefault(key, row)
    out.extend((k[0], r0, k[1], h) for k, r0 in open_runs.items())
    return np.array(out, dtype=np.int64).reshape(-1, 4)


def rectangles_in_metres(grid: Grid, rects: np.ndarray) -> np.ndarray:
    """Return the rectangles as (K, 4) [min_x, min_y, max_x, max_y] in metres."""
    res = grid.resolution
    x0, y0 = grid.origin
    return np.column_stack((x0 + rects[:, 0] * res, y0 + rects[:, 1] * res,
                            x0 + rects[:, 2] * res, y0 + rects[:, 3] * res))


class CellJudge:
    """Judge paths against one map's exact blocked squares for a disc robot."""

    def __init__(self, grid: Grid, radius: float, tolerance: float = TOLERANCE):
        self.grid = grid
        self.radius = float(radius)
        self.tolerance = float(tolerance)
        box = rectangles_in_metres(grid, cell_rectangles(grid))
        self.boxes = shapely.box(box[:, 0], box[:, 1], box[:, 2], box[:, 3])
        self.tree = STRtree(self.boxes)

    def judge(self, path) -> Dict:
        """
        Return ``{'valid', 'clearance', 'why'}`` for a (M, 2) path.

        ``clearance`` is the smallest distance of the path to a blocked square or to the
        extent's edge (metres); ``why`` names the first problem, or is None.
        """
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 1 or not np.isfinite(path).all():
            return {'valid': False, 'clearance': None, 'why': 'not a finite (M, 2) path'}
        min_x, min_y, max_x, max_y = self.grid.extent
        edge = float(np.min(np.concatenate((path[:, 0] - min_x, max_x - path[:, 0],
                                            path[:, 1] - min_y, max_y - path[:, 1]))))
        geom = shapely.LineString(path) if len(path) > 1 else shapely.Point(path[0])
        near, dist = self.tree.query_nearest(geom, return_distance=True)
        cell = float(dist[0]) if len(dist) else float('inf')
        limit = self.radius - self.tolerance
        why = None
        if cell < limit:
            seg = self._worst_segment(path, near[0])
            why = (f'segment {seg} is {cell:.4f} m from a blocked cell (radius '
                   f'{self.radius:g} m)')
        elif edge < limit:
            why = f'a point is {edge:.4f} m from the map edge (radius {self.radius:g} m)'
        return {'valid': why is None, 'clearance': min(cell, edge), 'why': why}

    def _worst_segment(self, path, box_index) -> int:
        if len(path) < 2:
            return 0
        segs = shapely.linestrings(np.stack((path[:-1], path[1:]), axis=1))
        return int(np.argmin(shapely.distance(segs, self.boxes[box_index])))

    def exact_polygons(self):
        """Return the blocked cells' union as polygons (holes kept), for the exact optimum."""
        union = shapely.union_all(self.boxes)
        union = shapely.simplify(union, 0.0)     # drop the collinear cell corners only
        return [g for g in shapely.get_parts(union) if g.area > 0]
