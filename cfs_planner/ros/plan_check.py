"""
The scenario publisher's judge of a plan on a map: the blocked cells as exact squares.

The planner avoids polygons that cover a map's blocked cells; this check does not use them.
It takes each blocked cell (occupied, and unknown unless allowed) as its exact square, so
it catches a plan made without the map, with another robot radius, or across a cell that
the polygons missed. Shapely only; no ROS.
"""
from cfs_planner.core.maps.grid import blocked_cells
import numpy as np
import shapely

# A plan keeps the robot radius less this from every blocked cell (as the planner promises).
CELL_TOLERANCE = 1e-3


class CellCheck:
    """
    A plan judged against a map's blocked cells as exact squares and against polygons.

    The planner avoids polygons that cover the cells; this check does not use them, so it
    catches a plan that the node made without the map, or with another robot radius.
    """

    def __init__(self, grid, radius, allow_unknown=False):
        rows, cols = np.nonzero(blocked_cells(grid, allow_unknown=allow_unknown))
        (ox, oy), res = grid.origin, grid.resolution
        self.cells = shapely.box(ox + cols * res, oy + rows * res, ox + (cols + 1) * res,
                                 oy + (rows + 1) * res)
        self.tree = shapely.STRtree(self.cells)
        self.extent = grid.extent
        self.radius = float(radius)

    def problem(self, points, polygons=()):
        """Return why ``points`` comes too close to a cell, a polygon or the edge; or None."""
        limit = self.radius - CELL_TOLERANCE
        line = shapely.LineString(points)
        hits = self.tree.query(line, predicate='dwithin', distance=limit) if limit > 0 \
            else self.tree.query(line, predicate='intersects')
        if len(hits):
            gap = float(shapely.distance(self.cells[hits], line).min())
            return (f'it comes {gap:.4f} m from a blocked cell of the map ({len(hits)} cells '
                    f'nearer than the robot radius {self.radius:g} m)')
        for polygon in polygons:
            gap = float(polygon.distance(line))
            if gap < limit or (limit <= 0 and polygon.intersects(line)):
                return f'it comes {gap:.4f} m from an obstacle polygon'
        e = self.extent
        inner = shapely.box(e.min_x + limit, e.min_y + limit, e.max_x - limit, e.max_y - limit)
        if not inner.covers(line):
            return "it comes nearer than the robot radius to the map's edge"
        return None
