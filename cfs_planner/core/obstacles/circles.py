"""
The seed's obstacle model: small pieces, each enclosed in its smallest circle.

Section IV-B of the seed paper cuts long or narrow obstacles into pieces whose longest
edge is below a tolerance (sqrt(2)/2 in its case study) and whose x/y extent is near 1:1,
then encloses each piece in the circle of least radius that contains all its vertices.
Here each convex piece of an obstacle is intersected with a square grid of side
``max_edge / sqrt(2)`` (so no piece is wider than ``max_edge`` in any direction), and the
circles come from Welzl's algorithm, verified to contain every vertex.
"""
import math
import random
from typing import List, Sequence, Tuple

from cfs_planner.core.geometry.decomposition import convex_decomposition
from cfs_planner.core.geometry.polygon import ccw, drop_collinear
import numpy as np
import shapely

# Absolute nudge added to every radius after the containment check (float noise).
RADIUS_NUDGE = 1e-9


def cut_pieces(geometry, max_edge: float) -> List[np.ndarray]:
    """
    Cut an obstacle into convex pieces no wider than ``max_edge`` in any direction.

    Returns (k, 2) CCW arrays (no closing point). The grid of squares of side
    ``max_edge / sqrt(2)`` is centred on the obstacle's bounding box, so pieces are near
    1:1 in x and y and every edge (indeed every chord) is at most ``max_edge`` long.
    """
    if not (max_edge > 0 and math.isfinite(max_edge)):
        raise ValueError(f'circle_max_edge: must be a finite number > 0, got {max_edge!r}')
    side = max_edge / math.sqrt(2.0)
    min_x, min_y, max_x, max_y = geometry.bounds
    nx = max(1, int(math.ceil((max_x - min_x) / side - 1e-9)))
    ny = max(1, int(math.ceil((max_y - min_y) / side - 1e-9)))
    x0 = 0.5 * (min_x + max_x) - 0.5 * nx * side
    y0 = 0.5 * (min_y + max_y) - 0.5 * ny * side
    out: List[np.ndarray] = []
    for piece in convex_decomposition(geometry, max_vertices=None):
        lo = piece.min(axis=0)
        hi = piece.max(axis=0)
        i0 = max(0, int(math.floor((lo[0] - x0) / side)))
        i1 = min(nx - 1, int(math.floor((hi[0] - x0) / side)))
        j0 = max(0, int(math.floor((lo[1] - y0) / side)))
        j1 = min(ny - 1, int(math.floor((hi[1] - y0) / side)))
        ii, jj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing='ij')
        ii, jj = ii.ravel(), jj.ravel()
        cells = shapely.box(x0 + ii * side, y0 + jj * side,
                            x0 + (ii + 1) * side, y0 + (jj + 1) * side)
        poly = shapely.Polygon(piece)
        inside = shapely.covers(cells, poly) if len(cells) == 1 else np.zeros(len(cells), bool)
        if inside.any():
            out.append(piece)
            continue
        for part in shapely.get_parts(shapely.intersection(cells, poly)):
            if not isinstance(part, shapely.Polygon) or part.area <= 0:
                continue
            ring = drop_collinear(np.asarray(part.exterior.coords)[:-1])
            if len(ring) >= 3:
                out.append(ccw(ring))
    return out


def _circle_two(a, b):
    cx, cy = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])
    return cx, cy, math.hypot(a[0] - cx, a[1] - cy)


def _circle_three(a, b, c):
    ax, ay = a
    bx, by = b
    cx, cy = c
    d = 2.0 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if d == 0.0:  # collinear: the circle on the farthest pair
        return max((_circle_two(a, b), _circle_two(a, c), _circle_two(b, c)),
                   key=lambda t: t[2])
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    ux = (a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d
    uy = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d
    return ux, uy, math.hypot(ax - ux, ay - uy)


def _inside(circle, p, tol):
    return math.hypot(p[0] - circle[0], p[1] - circle[1]) <= circle[2] + tol


def smallest_enclosing_circle(points) -> Tuple[np.ndarray, float]:
    """
    Return the centre (2,) and radius of the smallest circle containing ``points``.

    Welzl's algorithm (iterative, randomised order with a fixed seed, so repeatable);
    the radius is then recomputed as the largest distance to the centre and nudged by
    ``RADIUS_NUDGE``, so every point is inside despite float rounding.
    """
    pts = [tuple(map(float, p)) for p in np.asarray(points, dtype=float).reshape(-1, 2)]
    if not pts:
        raise ValueError('smallest_enclosing_circle: needs at least one point')
    if not all(math.isfinite(v) for p in pts for v in p):
        raise ValueError('smallest_enclosing_circle: points must be finite')
    random.Random(len(pts)).shuffle(pts)
    scale = max(1.0, max(abs(v) for p in pts for v in p))
    tol = 1e-12 * scale
    circle = (pts[0][0], pts[0][1], 0.0)
    for i, p in enumerate(pts):
        if _inside(circle, p, tol):
            continue
        circle = (p[0], p[1], 0.0)
        for j in range(i):
            q = pts[j]
            if _inside(circle, q, tol):
                continue
            circle = _circle_two(p, q)
            for k in range(j):
                s = pts[k]
                if not _inside(circle, s, tol):
                    circle = _circle_three(p, q, s)
    centre = np.array(circle[:2])
    arr = np.asarray(pts)
    radius = float(np.max(np.hypot(arr[:, 0] - centre[0], arr[:, 1] - centre[1])))
    return centre, radius + RADIUS_NUDGE


def enclosing_circles(geometry, max_edge: float) -> Tuple[np.ndarray, np.ndarray]:
    """Cut ``geometry`` with :func:`cut_pieces`; return circle centres (K, 2) and radii (K,)."""
    pieces = cut_pieces(geometry, max_edge)
    centres = np.empty((len(pieces), 2))
    radii = np.empty(len(pieces))
    for k, piece in enumerate(pieces):
        centres[k], radii[k] = smallest_enclosing_circle(piece)
    return centres, radii


def circles_contain(pieces: Sequence[np.ndarray], centres, radii) -> bool:
    """Tell whether every circle contains every vertex of its piece (a check for tests)."""
    for piece, c, r in zip(pieces, np.asarray(centres), np.asarray(radii)):
        if np.max(np.hypot(*(np.asarray(piece) - c).T)) > r:
            return False
    return True
