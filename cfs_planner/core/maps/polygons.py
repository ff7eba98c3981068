"""
Blocked cells -> obstacle polygons that cover every blocked cell, with few vertices.

The steps, all vectorised (contourpy in C++, shapely/GEOS on arrays of geometries):

1. Trace: contourpy's filled contour at level 0.5 of the blocked cells (centre values,
   padded by a free ring; on large sparse maps region by region, scipy.ndimage labelling
   them) gives polygons with holes whose edges run along the cell edges
   but cut each corner on a diagonal. That cut enters a blocked cell by at most half a
   cell diagonal's half, ``CHAMFER`` = 0.354 cells, and it already straightens the one-cell
   staircases of slanted walls, so the next step has far fewer vertices to keep.
2. Grow by ``CHAMFER + tolerance`` with mitre joins (square corners stay square), then
   simplify by ``tolerance`` (Douglas-Peucker, topology kept). The simplification moves the
   boundary inwards by at most ``tolerance``, so the result still covers every cell square.
3. Check: each polygon must cover its exact cells (the trace with every diagonal cut
   replaced by the cell corner it cut, less 1e-6 cells so that rings stay valid). GEOS can
   drop a ring's start vertex beyond the tolerance; a polygon that fails the check gets
   its exact cells added back (a union; rarely needed).

The result keeps, on real maps, about half a cell to a cell (mean) of extra clearance,
and a few hundred to a few thousand vertices. No ROS here.
"""
import math
from typing import Optional, Tuple

from cfs_planner.core.maps.grid import blocked_cells, DEFAULT_OCCUPIED_THRESHOLD, GridMap
from cfs_planner.core.scene import Obstacle
import contourpy
import numpy as np
from scipy import ndimage
import shapely

CHAMFER = 0.5 / math.sqrt(2.0)   # cells: how far a diagonal cut enters a cell's square
DEFAULT_TOLERANCE = 0.5          # cells: the simplification tolerance
# Cells: a margin on the growth so that the cover survives rounding to world coordinates.
_EPSILON = 1e-6
# Maps of at least this many cells are traced region by region when the regions' bounding
# boxes cover at most _SPLIT_MAX_AREA of the map (Nav2's 100 m fields: 0.28, 2.6x faster).
_SPLIT_MIN_CELLS = 10 ** 6
_SPLIT_MAX_AREA = 0.5
# Cells: the check's cells stop this short of a cut corner (a sliver of 4e-7 cells).
_CORNER_GAP = 1e-6


def _contour(blocked: np.ndarray):
    """Return contourpy's (points, ring offsets, polygon offsets) of one padded grid."""
    height, width = blocked.shape
    z = np.zeros((height + 2, width + 2))
    z[1:-1, 1:-1] = blocked
    generator = contourpy.contour_generator(
        z=z, name='serial', fill_type=contourpy.FillType.ChunkCombinedOffsetOffset)
    points, rings, polygons = generator.filled(0.5, 1.5)
    if not points or points[0] is None:
        return None
    # Node k of the padded grid is the centre of cell k - 1, at k - 0.5 in corner units.
    return points[0] - 0.5, rings[0], polygons[0]


def _trace(blocked: np.ndarray):
    """Return (points, ring offsets, polygon offsets) of the contour, in cell-corner units."""
    if blocked.size < _SPLIT_MIN_CELLS:
        return _contour(blocked)
    # On a large, mostly free map, tracing each connected region in its own bounding box
    # visits a fraction of the cells. 8-connected regions: cells touching at a corner stay
    # together, so each trace decides its saddles as the whole-map trace would.
    labels, count = ndimage.label(blocked, structure=np.ones((3, 3), dtype=bool))
    boxes = ndimage.find_objects(labels)
    area = sum((rows.stop - rows.start + 2) * (cols.stop - cols.start + 2)
               for rows, cols in boxes)
    if area > _SPLIT_MAX_AREA * blocked.size:
        return _contour(blocked)
    points, rings, polygons = [], [0], [0]
    for k, (rows, cols) in enumerate(boxes):
        traced = _contour(labels[rows, cols] == k + 1)
        if traced is None:
            continue
        p, r, q = traced
        points.append(p + (cols.start, rows.start))
        rings.extend((r[1:] + rings[-1]).tolist())
        polygons.extend((q[1:] + polygons[-1]).tolist())
    if not points:
        return None
    return (np.concatenate(points), np.asarray(rings, dtype=np.uint32),
            np.asarray(polygons, dtype=np.uint32))


def _exact(points: np.ndarray, rings: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """Return the traced polygons, each diagonal cut replaced by (almost) the corner it cut."""
    # Every traced segment lies in one quad of cell centres; the quad's middle is the
    # lattice point both cell edges it joins end at. Stopping _CORNER_GAP short of it keeps
    # rings valid where cells touch diagonally (an exact corner would pinch the ring).
    middles = 0.5 * (points[:-1] + points[1:])
    corners = middles + (np.round(middles) - middles) * (1.0 - _CORNER_GAP)
    both = np.empty((2 * len(points) - 1, 2))
    both[0::2] = points
    both[1::2] = corners
    keep = np.ones(len(both), dtype=bool)
    keep[2 * (rings[1:-1] - 1) + 1] = False   # the bridges between consecutive rings
    return shapely.from_ragged_array(shapely.GeometryType.POLYGON, both[keep],
                                     (2 * rings - np.arange(len(rings)), polygons))


def blocked_polygons(blocked: np.ndarray, resolution: float = 1.0,
                     origin: Tuple[float, float] = (0.0, 0.0),
                     tolerance: Optional[float] = None) -> np.ndarray:
    """
    Return polygons (an object array, one per connected blocked region) covering the cells.

    ``blocked`` is a bool array (height, width), row 0 the lowest y; cell (row, col) is the
    square of side ``resolution`` whose lower-left corner is ``origin + resolution *
    (col, row)``. ``tolerance`` (cells, default 0.5) trades vertices against clearance: the
    polygons reach at most ``CHAMFER + 2 * tolerance`` cells beyond the blocked cells.
    """
    blocked = np.asarray(blocked, dtype=bool)
    tol = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f'tolerance: must be a finite number >= 0, got {tolerance!r}')
    traced = _trace(blocked)
    if traced is None:
        return np.empty(0, dtype=object)
    points, rings, polygons = traced
    contour = shapely.from_ragged_array(shapely.GeometryType.POLYGON, points,
                                        (rings, polygons))
    grown = shapely.buffer(contour, CHAMFER + tol + _EPSILON, join_style='mitre')
    cover = shapely.simplify(grown, tol, preserve_topology=True) if tol > 0 else grown
    exact = _exact(points, rings, polygons)
    missed = ~shapely.covers(cover, exact)
    if missed.any():
        # The check's cells stop short of cut corners: grow them past those by _EPSILON.
        cover[missed] = shapely.union(
            cover[missed], shapely.buffer(exact[missed], _EPSILON, join_style='mitre'))
    ox, oy = (float(v) for v in origin)
    res = float(resolution)
    return shapely.transform(cover, lambda xy: xy * res + (ox, oy))


def grid_polygons(grid: GridMap, occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD,
                  allow_unknown: bool = False,
                  tolerance: Optional[float] = None) -> np.ndarray:
    """Return the polygons covering the grid's blocked cells, in world coordinates."""
    return blocked_polygons(blocked_cells(grid, occupied_threshold, allow_unknown),
                            grid.resolution, grid.origin, tolerance)


def grid_obstacles(grid: GridMap, occupied_threshold=DEFAULT_OCCUPIED_THRESHOLD,
                   allow_unknown: bool = False, first_id: int = 1,
                   tolerance: Optional[float] = None) -> Tuple[Obstacle, ...]:
    """
    Return the grid's blocked cells as core Obstacles numbered from ``first_id``.

    Each connected blocked region is one obstacle (a polygon, holes allowed); together
    they cover every blocked cell's square (see the module docstring for the bound).
    """
    geometries = grid_polygons(grid, occupied_threshold, allow_unknown, tolerance)
    return tuple(Obstacle(int(first_id) + k, geometry)
                 for k, geometry in enumerate(geometries))
