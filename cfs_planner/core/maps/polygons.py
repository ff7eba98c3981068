"""
Blocked cells -> obstacle polygons that cover every blocked cell, with few vertices.

The steps, all vectorised (contourpy in C++, shapely/GEOS and numpy on arrays):

0. Window: only the box that holds both blocked and free cells is traced; outside it
   every cell is free, or every cell is blocked (a frame, joined to the polygons it
   meets at the end: on tb3_sandbox, a room inside a blocked square, 1/13 of the map).
1. Trace: contourpy's filled contour at level 0.5 of the blocked cells (centre values,
   padded by a free ring; on large sparse maps region by region, scipy.ndimage labelling
   them) gives polygons with holes whose edges run along the cell edges but cut each
   corner on a diagonal (by at most ``CHAMFER`` = 0.354 cells).
2. Exact cells: every diagonal cut replaced by the cell corner it cut, less 1e-6 cells so
   that rings stay valid where cells touch at a corner.
3. Simplify outwards (:mod:`outer_simplify`): chords over the exact rings that fill notches
   of free cells up to ``tolerance`` deep and never cut a cell (the corner gap aside;
   a growth of ``_GROWTH``, mitre joins, closes it: the vertices moved in numpy,
   GEOS's buffer where a ring comes back to itself at a corner contact). A straight
   wall stays where it is, a slanted or ragged one becomes chords over its outermost
   cell corners. A polygon that came out invalid (a chord across a corner contact)
   gets the plain cover instead: the trace grown by ``CHAMFER + t`` and simplified by
   ``t`` (Douglas-Peucker both ways, so every wall stands ``CHAMFER + t`` out),
   t = min(tolerance, 0.5).
4. Check: each polygon must cover its exact cells; one that does not gets them added
   back (a union; not seen on the shipped maps).

The cover's walls stay on the cells' outermost corners. Grown by a robot radius of 0.2 m,
the shipped maps' covers exceed their cells grown as much by 0.003 to 0.17 cells (mean
over the outline; the plain cover: 0.67 to 0.84), with 140 to 5000 vertices (the plain
cover: 140 to 5900). No ROS here.
"""
import math
from typing import Optional, Tuple

from cfs_planner.core.geometry.offset import mitre_offset
from cfs_planner.core.maps.grid import blocked_cells, DEFAULT_OCCUPIED_THRESHOLD, GridMap
from cfs_planner.core.maps.outer_simplify import outer_simplify
from cfs_planner.core.scene import Obstacle
import contourpy
import numpy as np
from scipy import ndimage
import shapely

CHAMFER = 0.5 / math.sqrt(2.0)   # cells: how far a diagonal cut enters a cell's square
DEFAULT_TOLERANCE = 1.5          # cells: how deep a notch of free cells may be filled
# Cells: a margin on the growth so that the cover survives rounding to world coordinates.
_EPSILON = 1e-6
# Maps of at least this many cells are traced region by region when the regions' bounding
# boxes cover at most _SPLIT_MAX_AREA of the map (Nav2's 100 m fields: 0.28, 2.6x faster).
_SPLIT_MIN_CELLS = 10 ** 6
_SPLIT_MAX_AREA = 0.5
# Cells: the check's cells stop this short of a cut corner (a sliver of 4e-7 cells).
_CORNER_GAP = 1e-6
# Cells: how far a chord may pass inside a skipped vertex (that gap and a rounding more),
# and the growth that makes up for it and for the gap.
_CUT_GAP = 2e-6
_GROWTH = 2 * _CUT_GAP
# Cells: the plain cover's simplification tolerance (at most), where it stands in.
_PLAIN_TOLERANCE = 0.5


def _contour(blocked: np.ndarray):
    """Return contourpy's (points, ring offsets, polygon offsets) of one padded grid."""
    height, width = blocked.shape
    z = np.zeros((height + 2, width + 2))
    z[1:-1, 1:-1] = blocked
    # The generator class itself: contour_generator() would also scan z for a mask (NaNs
    # and infinities, none here) through numpy.ma, a third of the set-up on a small map.
    y, x = np.indices(z.shape, dtype=float)       # 6x faster than numpy.meshgrid here
    generator = contourpy.SerialContourGenerator(
        x, y, z, None, corner_mask=True, line_type=contourpy.LineType.Separate,
        fill_type=contourpy.FillType.ChunkCombinedOffsetOffset, quad_as_tri=False,
        z_interp=contourpy.ZInterp.Linear, x_chunk_size=0, y_chunk_size=0)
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


def _exact(points: np.ndarray, rings: np.ndarray, polygons: np.ndarray):
    """
    Return the traced rings, each diagonal cut replaced by (almost) the corner it cut.

    As (vertices, ring offsets, polygon offsets), the rings closed and oriented with the
    polygon on their left (exteriors counter-clockwise, holes clockwise).
    """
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
    xy = both[keep]
    rings = (2 * rings.astype(np.int64) - np.arange(len(rings)))
    return _oriented(xy, rings, polygons.astype(np.int64)), rings, polygons


def _oriented(xy: np.ndarray, rings: np.ndarray, polygons: np.ndarray) -> np.ndarray:
    """Return the closed rings with exteriors counter-clockwise and holes clockwise."""
    # contourpy traces them so; reversing a ring that is not is shapely.orient_polygons.
    cross = xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1]
    cross[rings[1:-1] - 1] = 0.0               # the steps from ring to ring
    area = np.add.reduceat(cross, rings[:-1])
    exterior = np.zeros(len(rings) - 1, dtype=bool)
    exterior[polygons[:-1]] = True
    flip = np.flatnonzero(np.where(exterior, area < 0, area > 0))
    if not len(flip):
        return xy
    index = np.arange(len(xy))
    for r in flip.tolist():                     # not seen: contourpy's own orientation
        index[rings[r]:rings[r + 1]] = index[rings[r]:rings[r + 1]][::-1]
    return xy[index]


def _grown_and_simplified(points, rings, polygons, tol: float) -> np.ndarray:
    """Return the plain cover: the trace grown by ``CHAMFER + tol``, simplified by ``tol``."""
    contour = shapely.from_ragged_array(shapely.GeometryType.POLYGON, points,
                                        (rings, polygons))
    grown = shapely.buffer(contour, CHAMFER + tol + _EPSILON, join_style='mitre')
    return shapely.simplify(grown, tol, preserve_topology=True) if tol > 0 else grown


def _pinches(xy: np.ndarray, rings: np.ndarray, polygons: np.ndarray,
             blocked: np.ndarray) -> np.ndarray:
    """Return the vertices where a polygon's boundary meets itself at a cell corner."""
    # Corners where cells touch diagonally appear twice in one polygon, _CORNER_GAP apart:
    # a chord skipping one of them may cross the boundary's other side there. Only those
    # corners (two blocked cells, crosswise) can be visited twice: the others are looked
    # up and left out first.
    padded = np.zeros((blocked.shape[0] + 2, blocked.shape[1] + 2), dtype=bool)
    padded[1:-1, 1:-1] = blocked
    diagonal = padded[:-1, :-1] == padded[1:, 1:]
    saddle = diagonal & (padded[:-1, 1:] == padded[1:, :-1]) \
        & (padded[:-1, :-1] != padded[:-1, 1:])        # corner (y, x): cells y - 1, y
    lattice = np.round(xy)
    corner = lattice.astype(np.int64)
    np.clip(corner[:, 0], 0, saddle.shape[1] - 1, out=corner[:, 0])
    np.clip(corner[:, 1], 0, saddle.shape[0] - 1, out=corner[:, 1])
    at = saddle[corner[:, 1], corner[:, 0]]
    at[rings[1:] - 1] = False               # each ring's repeated first vertex
    pick = np.flatnonzero(at)
    gap = np.abs(xy[pick] - lattice[pick])
    pick = pick[(gap[:, 0] < 1e-3) & (gap[:, 1] < 1e-3)]
    out = np.zeros(len(xy), dtype=bool)
    if not len(pick):
        return out
    ring_of = np.searchsorted(rings, pick, side='right') - 1
    polygon_of = np.searchsorted(polygons, ring_of, side='right') - 1
    corner = lattice[pick].astype(np.int64) + 1
    side = int(corner.max()) + 1
    keys = (polygon_of * side + corner[:, 1]) * side + corner[:, 0]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    out[pick[counts[inverse] > 1]] = True
    return out


def _start_at_a_corner(xy: np.ndarray, rings: np.ndarray) -> np.ndarray:
    """Return the closed rings rotated to start at their lowest x + y: a cell corner."""
    # The simplification keeps each ring's first vertex; the trace starts rings at the
    # middle of a cell edge, which would stay as a needless vertex. The lowest x + y is
    # an extreme point, and no cell edge's middle is one (edges run along the axes).
    rings = rings.astype(np.int64)
    sizes = np.diff(rings) - 1                          # without the repeated vertex
    ring_of = np.repeat(np.arange(len(sizes)), sizes + 1)
    total = xy[:, 0] + xy[:, 1]
    total[rings[1:] - 1] = np.inf
    lowest = total == np.minimum.reduceat(total, rings[:-1])[ring_of]
    first = np.flatnonzero(lowest)
    first = first[np.concatenate(([True], ring_of[first][1:] != ring_of[first][:-1]))]
    shift = first - rings[:-1]
    step = np.arange(len(xy)) - rings[:-1][ring_of]     # 0 .. size within each ring
    index = rings[:-1][ring_of] + (step + shift[ring_of]) % sizes[ring_of]
    return xy[index]


def _outer_cover(xy: np.ndarray, rings: np.ndarray, polygons: np.ndarray, blocked,
                 tol: float) -> Tuple[np.ndarray, np.ndarray]:
    """Return the exact rings simplified outwards (:mod:`outer_simplify`), grown; valid ones."""
    xy = _start_at_a_corner(xy, rings)
    keep = outer_simplify(xy, rings, tol, _CUT_GAP, _pinches(xy, rings, polygons, blocked))
    simple_rings = _counts_to_offsets(np.add.reduceat(keep, rings[:-1].astype(np.int64)))
    moved, bent, sure = mitre_offset(xy[keep], simple_rings, _GROWTH)
    grown_rings = _counts_to_offsets(np.add.reduceat(bent, simple_rings[:-1]))
    cover = shapely.from_ragged_array(shapely.GeometryType.POLYGON, moved[bent],
                                      (grown_rings, polygons))
    valid = shapely.is_valid(cover)
    # Rings that come back near themselves (a corner contact: the offset crosses there)
    # and sharp corners get GEOS's buffer, which joins or bevels them.
    redo = ~(valid & np.logical_and.reduceat(sure, polygons[:-1].astype(np.int64)))
    if redo.any():
        simple = shapely.from_ragged_array(shapely.GeometryType.POLYGON, xy[keep],
                                           (simple_rings, polygons))
        cover[redo] = shapely.buffer(simple[redo], _GROWTH, join_style='mitre')
        valid[redo] = shapely.is_valid(cover[redo])
    return cover, valid


def _counts_to_offsets(counts: np.ndarray) -> np.ndarray:
    """Return the offsets (a leading 0, then the running sum) of consecutive counts."""
    return np.concatenate(([0], np.cumsum(counts))).astype(np.int64)


def _window(blocked: np.ndarray):
    """
    Return the (rows, columns) slices to trace and the blocked cells outside them, or None.

    Outside the blocked cells' bounding box every cell is free; outside the free cells' box
    every cell is blocked: the window is the first box and the second grown by a cell, and
    the rest of the first box (a frame, a box in cell-corner units; None when there is no
    rest) is all blocked. On Nav2's tb3_sandbox, a room in a blocked square, the window is
    a thirteenth of the map. None when no cell is blocked.
    """
    rows, cols = blocked.any(axis=1), blocked.any(axis=0)
    if not rows.any():
        return None
    lo = np.array([np.argmax(rows), np.argmax(cols)])
    hi = np.array([len(rows) - np.argmax(rows[::-1]), len(cols) - np.argmax(cols[::-1])])
    free_rows, free_cols = ~blocked.all(axis=1), ~blocked.all(axis=0)
    if free_rows.any():
        free_lo = np.array([np.argmax(free_rows), np.argmax(free_cols)]) - 1
        free_hi = np.array([len(free_rows) - np.argmax(free_rows[::-1]),
                            len(free_cols) - np.argmax(free_cols[::-1])]) + 1
        in_lo, in_hi = np.maximum(lo, free_lo), np.minimum(hi, free_hi)
    else:
        in_lo, in_hi = lo, hi
    frame = None
    if np.any(in_lo != lo) or np.any(in_hi != hi):
        # A cell's row is its y, its column its x; the frame is relative to the window.
        # _EPSILON out, as the traced walls, so that the cover survives rounding to world
        # units; the window's box as far on the sides where the two boxes meet (no sliver).
        outer_lo, outer_hi = lo - in_lo - _EPSILON, hi - in_lo + _EPSILON
        inner_lo = np.where(lo == in_lo, outer_lo, 0.0)
        inner_hi = np.where(hi == in_hi, outer_hi, in_hi - in_lo)
        frame = shapely.difference(shapely.box(*outer_lo[::-1], *outer_hi[::-1]),
                                   shapely.box(*inner_lo[::-1], *inner_hi[::-1]))
    return (slice(in_lo[0], in_hi[0]), slice(in_lo[1], in_hi[1])), frame


def _with_frame(cover: np.ndarray, frame) -> np.ndarray:
    """Return the cover with the blocked frame around it joined to the polygons it meets."""
    # Those polygons hold the window's outer ring of cells (all blocked): each meets the
    # frame along a side, the others stay a cell or more away. Where the window reaches
    # the grid's edge, the union keeps a step of 3e-6 cells (4 vertices) at the frame's
    # ends: the traced wall stands 4e-6 out, the frame 1e-6.
    hit = shapely.intersects(cover, frame)
    merged = shapely.get_parts(shapely.union_all(np.append(cover[hit], frame)))
    first = int(np.argmax(hit)) if hit.any() else len(cover)
    return np.concatenate((cover[:first], merged, cover[first:][~hit[first:]]))


def _cover(blocked: np.ndarray, tol: float) -> np.ndarray:
    """Return the checked cover of ``blocked`` (steps 1 to 4), in cell-corner units."""
    traced = _trace(blocked)
    if traced is None:
        return np.empty(0, dtype=object)
    points, rings, polygons = traced
    exact_rings = _exact(points, rings, polygons)
    exact = shapely.from_ragged_array(shapely.GeometryType.POLYGON, exact_rings[0],
                                      exact_rings[1:])
    cover, valid = _outer_cover(*exact_rings, blocked, tol)
    # A chord may cross another part of its ring where cells touch at a corner: such a
    # polygon is invalid and gets the plain cover instead.
    invalid = ~valid | shapely.is_empty(cover)
    if invalid.any():
        plain = _grown_and_simplified(points, rings, polygons, min(tol, _PLAIN_TOLERANCE))
        cover[invalid] = plain[invalid]
    shapely.prepare(cover)         # prepared covers: the same answers, a quarter faster
    missed = ~shapely.covers(cover, exact)
    if missed.any():
        # The check's cells stop short of cut corners: grow them past those by _EPSILON.
        cover[missed] = shapely.union(
            cover[missed], shapely.buffer(exact[missed], _EPSILON, join_style='mitre'))
    return cover


def blocked_polygons(blocked: np.ndarray, resolution: float = 1.0,
                     origin: Tuple[float, float] = (0.0, 0.0),
                     tolerance: Optional[float] = None) -> np.ndarray:
    """
    Return polygons (an object array, one per connected blocked region) covering the cells.

    ``blocked`` is a bool array (height, width), row 0 the lowest y; cell (row, col) is the
    square of side ``resolution`` whose lower-left corner is ``origin + resolution *
    (col, row)``. ``tolerance`` (cells, default 1.5) is how deep a notch of free cells may
    be filled: fewer vertices against clearance. The polygons reach at most ``tolerance``
    cells (and 2e-5) beyond the blocked cells, and only where they fill a notch; a
    polygon that needed the plain cover reaches ``CHAMFER + 2 * min(tolerance, 0.5)``.
    """
    blocked = np.asarray(blocked, dtype=bool)
    tol = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f'tolerance: must be a finite number >= 0, got {tolerance!r}')
    if blocked.ndim != 2:
        raise ValueError(f'blocked: must be a 2-D array of cells, got shape {blocked.shape}')
    window = _window(blocked)
    if window is None:
        return np.empty(0, dtype=object)
    (rows, cols), frame = window
    cover = _cover(blocked[rows, cols], tol)
    if frame is not None:
        cover = _with_frame(cover, frame)
    shift = np.array([cols.start, rows.start], dtype=float)
    res = float(resolution)
    ox, oy = (float(v) for v in origin)
    return shapely.transform(cover, lambda xy: (xy + shift) * res + (ox, oy))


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
