"""
Polygon primitives: the one orientation (turn) test of the core and small ring tools.

Every question "does this vertex turn left, right or go straight" in the core is answered
here, with one tolerance, ``COLLINEAR_TOL``. Obstacle rings are small (a handful of
vertices), so the per-vertex forms run on plain Python floats, faster there than numpy's
per-call overhead; rings of at least ``NUMPY_MIN_VERTICES`` vertices and batches of
vertices use the numpy forms. All forms evaluate the same floating-point operations.
"""
from typing import List

import numpy as np
import shapely

# Relative tolerance of the orientation test: |cross| <= COLLINEAR_TOL * |e1| * |e2| is
# treated as collinear (float noise of exact inputs only; |e| is the L1 edge length).
COLLINEAR_TOL = 1e-12

# Rings with at least this many vertices get their turns from numpy, shorter ones from
# a plain Python loop.
NUMPY_MIN_VERTICES = 48
# Rings of fewer vertices than this in all get their right turns (:func:`right_turns`) in
# Python floats (the seed's free space, 26 vertices: 32 -> 18 us).
SMALL_RINGS_VERTICES = 128


def object_array(items) -> np.ndarray:
    """
    Return a 1-D object array of ``items`` (shapely geometries), made element by element.

    ``np.array(list_of_geometries, dtype=object)`` probes every element for the array
    protocols (about 1 us a geometry, more than many GEOS calls on them); filling an
    empty array does not. An object ndarray is returned as it is.
    """
    if isinstance(items, np.ndarray) and items.dtype == object and items.ndim == 1:
        return items
    items = list(items)
    out = np.empty(len(items), dtype=object)
    for k, item in enumerate(items):
        out[k] = item
    return out


def turn(o, a, b) -> int:
    """+1 for a left turn, -1 for a right turn, 0 for (numerically) collinear points."""
    ox, oy = o[0], o[1]
    ax, ay = a[0], a[1]
    bx, by = b[0], b[1]
    c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
    if abs(c) <= COLLINEAR_TOL * (abs(ax - ox) + abs(ay - oy)) * (abs(bx - ax) + abs(by - ay)):
        return 0
    return 1 if c > 0 else -1


def turns_list(pts) -> List[int]:
    """Turn (+1, -1, 0 as :func:`turn`) at every vertex of a ring of float pairs."""
    tol = COLLINEAR_TOL
    out = []
    for (ox, oy), (ax, ay), (bx, by) in zip(pts[-1:] + pts[:-1], pts, pts[1:] + pts[:1]):
        c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
        if abs(c) <= tol * (abs(ax - ox) + abs(ay - oy)) * (abs(bx - ax) + abs(by - ay)):
            out.append(0)
        else:
            out.append(1 if c > 0 else -1)
    return out


def turns_array(ring: np.ndarray) -> np.ndarray:
    """Turn (+1, -1, 0 as :func:`turn`) at every vertex of an (n, 2) ring, vectorised."""
    if len(ring) == 0:
        return np.zeros(0, dtype=int)
    return turn_signs(np.concatenate((ring[-1:], ring[:-1])), ring,
                      np.concatenate((ring[1:], ring[:1])))


def turn_signs(prev, cur, nxt) -> np.ndarray:
    """Turn (+1, -1, 0 as :func:`turn`) at each vertex ``cur[i]``, ``prev[i]`` to ``nxt[i]``."""
    c, bound = _cross(np.asarray(prev, dtype=float).reshape(-1, 2),
                      np.asarray(cur, dtype=float).reshape(-1, 2),
                      np.asarray(nxt, dtype=float).reshape(-1, 2))
    return np.where(np.abs(c) <= bound, 0, np.where(c > 0, 1, -1))


def _cross(o, a, b):
    """
    Return the turns' cross products at ``a`` and their collinearity bounds ((n, 2) arrays).

    :func:`turn`'s operations element by element, on the differences by rows.
    """
    d1, d2, d3 = a - o, b - o, b - a
    c = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    d1, d3 = np.abs(d1), np.abs(d3)
    return c, COLLINEAR_TOL * (d1[:, 0] + d1[:, 1]) * (d3[:, 0] + d3[:, 1])


def turning_angles(prev, cur, nxt) -> np.ndarray:
    """Signed turning angle (rad, > 0 to the left) at each vertex ``cur[i]``."""
    e1 = np.asarray(cur, dtype=float) - np.asarray(prev, dtype=float)
    e2 = np.asarray(nxt, dtype=float) - np.asarray(cur, dtype=float)
    return np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0],
                      e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1])


def drop_straight(polyline) -> np.ndarray:
    """
    Return the polyline (m, 2) without the interior vertices where it goes straight on.

    Straight: collinear by :func:`turn_signs` and not turning back. The polyline is the
    same set of points; a dense path (points spread along its segments) gets its corners
    back.
    """
    pts = np.asarray(polyline, dtype=float)
    if pts.ndim != 2 or len(pts) < 3:
        return pts
    e = np.diff(pts, axis=0)
    dot = np.sum(e[:-1] * e[1:], axis=1)
    straight = (turn_signs(pts[:-2], pts[1:-1], pts[2:]) == 0) & (dot > 0)
    return pts[np.r_[True, ~straight, True]] if straight.any() else pts


def corner_angles(polyline: np.ndarray) -> np.ndarray:
    """Unsigned turning angle at each interior vertex of an (m, 2) polyline."""
    pts = np.asarray(polyline, dtype=float)
    return np.abs(turning_angles(pts[:-2], pts[1:-1], pts[2:]))


def clean_list(pts: list):
    """Drop repeated, then collinear vertices of a ring of float pairs; return it and its turns."""
    d = [p for i, p in enumerate(pts) if i == 0 or p != pts[i - 1]]
    while len(d) > 1 and d[-1] == d[0]:
        d.pop()
    turns = turns_list(d)
    while len(d) > 3 and 0 in turns:
        d = [p for p, t in zip(d, turns) if t]
        turns = turns_list(d)
    return d, turns


def clean_array(ring: np.ndarray):
    """Do :func:`clean_list` on an (n, 2) array with numpy; return the array and its turns."""
    if len(ring) > 1:
        moved = np.any(ring[1:] != ring[:-1], axis=1)
        ring = ring[np.concatenate(([True], moved))]
        if len(ring) > 1 and (ring[-1] == ring[0]).all():
            ring = ring[:-1]
    turns = turns_array(ring)
    while len(ring) > 3 and not turns.all():
        ring = ring[turns != 0]
        turns = turns_array(ring)
    return ring, turns


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring given without its closing point (> 0 when CCW)."""
    ring = np.asarray(ring, dtype=float)
    x = ring[:, 0]
    y = ring[:, 1]
    x_next = np.concatenate((x[1:], x[:1]))
    y_next = np.concatenate((y[1:], y[:1]))
    return 0.5 * float(np.dot(x, y_next) - np.dot(y, x_next))


def drop_collinear(ring: np.ndarray) -> np.ndarray:
    """Remove repeated and collinear vertices of a ring given without its closing point."""
    ring = np.asarray(ring, dtype=float).reshape(-1, 2)
    if len(ring) >= NUMPY_MIN_VERTICES:
        return clean_array(ring)[0]
    return np.asarray(clean_list(ring.tolist())[0], dtype=float).reshape(-1, 2)


def is_convex_ring(ring: np.ndarray) -> bool:
    """Tell whether the ring (no closing point, CCW or CW) turns only one way."""
    ring = np.asarray(ring, dtype=float).reshape(-1, 2)
    if len(ring) < 3:
        return False
    if len(ring) >= NUMPY_MIN_VERTICES:
        turns = turns_array(ring)
        return not ((turns > 0).any() and (turns < 0).any())
    turns = turns_list(ring.tolist())
    return not (1 in turns and -1 in turns)


def ccw(ring: np.ndarray) -> np.ndarray:
    """Return the ring in counter-clockwise order."""
    ring = np.asarray(ring, dtype=float)
    return ring[::-1].copy() if signed_area(ring) < 0 else ring


def ring_neighbours(rings):
    """
    Return every ring vertex with its ring neighbours, vectorised over many rings.

    ``rings`` are shapely LinearRings. Returns ``(vertices, previous, next, ring index,
    ring size)``, one row per vertex, without the closing points.
    """
    coords, ring_id = shapely.get_coordinates(rings, return_index=True)
    n = len(coords)
    if n == 0:
        empty = np.zeros((0, 2))
        return empty, empty, empty, np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    # Each ring runs from ``start`` to its closing point ``close`` (a copy of the first):
    # a vertex's next is the coordinate after it, the first vertex's previous is the last.
    close = np.append(np.flatnonzero(ring_id[1:] != ring_id[:-1]), n - 1)
    start = np.empty_like(close)
    start[0] = 0
    start[1:] = close[:-1] + 1
    keep = np.ones(n, dtype=bool)
    keep[close] = False
    before = np.arange(-1, n - 1)
    before[start] = close - 1
    idx = np.flatnonzero(keep)
    lengths = close - start
    return (coords[idx], coords[before[idx]], coords[idx + 1], ring_id[idx],
            np.repeat(lengths, lengths))


def right_turns(rings):
    """
    Return the vertices of ``rings`` (shapely LinearRings) that turn right, with neighbours.

    Returns ``(vertices, previous, next)``, (K, 2) each: the vertices :func:`turn_signs`
    finds turning right (< 0) in rings of at least 3 vertices, in ring order, as
    :func:`ring_neighbours` gives them. Few vertices are taken in Python floats
    (:func:`turns_list`), many in numpy (:func:`turn_signs`): the same operations.
    """
    coords, ring_id = shapely.get_coordinates(rings, return_index=True)
    if len(coords) >= SMALL_RINGS_VERTICES:
        return _right_turns_numpy(coords, ring_id)
    pts, ids = coords.tolist(), ring_id.tolist()
    found = []      # (vertex, previous, next) positions in ``coords``
    start, total = 0, len(pts)
    while start < total:
        end = start
        while end + 1 < total and ids[end + 1] == ids[start]:
            end += 1
        last = end - 1      # ``end`` is the closing point
        if end - start >= 3:
            for k, t in enumerate(turns_list(pts[start:end]), start):
                if t < 0:
                    found += (k, k - 1 if k > start else last, k + 1 if k < last else start)
        start = end + 1
    at = np.array(found, dtype=np.int64).reshape(-1, 3)
    return coords[at[:, 0]], coords[at[:, 1]], coords[at[:, 2]]


def _right_turns_numpy(coords, ring_id):
    """
    Do :func:`right_turns` on closed rings' coordinates in numpy.

    ``nonzero`` and ``take`` rather than ``flatnonzero`` and fancy indexing, whose wrappers
    cost several times more on a map's few hundred vertices (a replan on a map makes its new
    free space's nodes each time).
    """
    n = len(coords)
    if n == 0:
        empty = np.zeros((0, 2))
        return empty, empty.copy(), empty.copy()
    last = (ring_id[1:] != ring_id[:-1]).nonzero()[0]   # closing points but the last ring's
    start = np.empty(len(last) + 1, dtype=np.int64)
    start[0] = 0
    start[1:] = last + 1
    close = np.empty_like(start)
    close[:-1] = last
    close[-1] = n - 1
    # Each coordinate's previous vertex: the one before it, a ring's first one's its last.
    prev = np.empty_like(coords)
    prev[1:] = coords[:-1]
    prev[start] = coords.take(close - 1, axis=0)
    # Vertex k's next is k + 1 (the closing point after a ring's last vertex): the turns
    # of every coordinate but the last at once, those of closing points left out after.
    c, bound = _cross(prev[:-1], coords[:-1], coords[1:])
    # turn_signs' -1: not collinear, not left (NaN alike).
    right = np.abs(c) <= bound
    right |= c > 0
    np.logical_not(right, out=right)
    right[last] = False
    sizes = close - start
    if sizes.min() < 3:
        right &= np.repeat(sizes >= 3, sizes + 1)[:-1]
    at = right.nonzero()[0]
    return coords.take(at, axis=0), prev.take(at, axis=0), coords.take(at + 1, axis=0)
