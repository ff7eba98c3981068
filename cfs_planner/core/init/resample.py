"""
Fitting a polyline to the waypoint count: keep its corners, spread the rest, drop surplus.

The CFS loop works on N interior points; the search returns a polyline with however many
corners the way needs. :func:`resample_keep_corners` spreads points over its legs;
:func:`reduce_corners` drops the flattest corners while the shortcut is collision-free.
"""
import math

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.geometry.polygon import corner_angles, drop_straight, turn
import numpy as np

# Polylines of at most this many points are cleaned in Python (see _clean_small).
PYTHON_MAX_POINTS = 32


def resample_keep_corners(polyline, n: int, exact: bool = False) -> np.ndarray:
    """
    Resample a polyline to ``n`` interior points, keeping every corner as a waypoint.

    Returns an (m + 2, 2) array from the first to the last vertex of ``polyline``. The
    corners (interior vertices) are always kept and the remaining ``n - corners`` points
    are spread over the legs in proportion to their lengths, evenly within each leg, so
    m = n; when the polyline has more corners than ``n``, all of them are kept and the
    result has more than ``n`` interior points (m = corners). Collinear vertices (by
    :func:`cfs_planner.core.geometry.polygon.turn_signs`) are not corners. With ``exact``
    the result always has m = n: surplus corners with the smallest turning angles are dropped first
    (the polyline then changes, so check it again). Repeated vertices are merged; a
    zero-length polyline gives ``n`` copies of its point.
    """
    pts = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError('polyline: needs at least one point')
    if n < 0:
        raise ValueError(f'n: must be >= 0, got {n}')
    if len(pts) <= PYTHON_MAX_POINTS:
        pts = _clean_small(pts)
    else:
        keep = np.ones(len(pts), dtype=bool)
        keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        pts = pts[keep]
        if len(pts) > 1:
            # Collinear vertices (the evenly spread points of a previous path) are no
            # corners.
            pts = drop_straight(pts)
    if len(pts) == 1:
        return np.repeat(pts, n + 2, axis=0)
    if exact and len(pts) - 2 > n:
        turn = corner_angles(pts)
        keep = np.ones(len(pts), dtype=bool)
        keep[1 + np.argsort(turn, kind='stable')[:len(pts) - 2 - n]] = False
        pts = pts[keep]
    step = pts[1:] - pts[:-1]
    legs = np.hypot(step[:, 0], step[:, 1])
    corners = len(pts) - 2
    extra = max(n - corners, 0)
    if len(legs) <= PYTHON_MAX_POINTS:
        leg, t = _spread_small(legs, extra)
    else:
        leg, t = _spread(legs, extra)
    # Each point start + t * step of its leg (t * step first, then the start: the same
    # sums), written into the result (fewer numpy calls: the search's paths are short).
    out = np.empty((len(leg) + 1, 2))
    np.multiply(t, step[leg], out=out[:-1])
    out[:-1] += pts[leg]
    out[-1] = pts[-1]
    return out


def _spread(legs: np.ndarray, extra: int):
    """Return each point's leg and its place ``t`` (a column) along it, in numpy."""
    # Largest-remainder allocation of the extra points over the legs.
    share = legs / legs.sum() * extra
    alloc = np.floor(share).astype(int)
    rest = extra - alloc.sum()
    if rest > 0:
        order = np.argsort(-(share - alloc), kind='stable')
        alloc[order[:rest]] += 1
    # Leg k gives its first vertex and its alloc[k] points at t = j / (alloc[k] + 1).
    per_leg = alloc + 1
    leg = np.repeat(np.arange(len(legs)), per_leg)
    j = np.arange(leg.size) - np.repeat(np.cumsum(per_leg) - per_leg, per_leg)
    return leg, (j / per_leg[leg])[:, None]


def _spread_small(legs: np.ndarray, extra: int):
    """
    Do :func:`_spread` for a few legs in Python floats (numpy's per-call cost dominates).

    The same floating-point operations: the total is numpy's sum, each share, floor and
    remainder the same division, product and difference, the order the same stable sort.
    """
    total = float(legs.sum())
    if not 0.0 < total < math.inf:
        return _spread(legs, extra)
    share = [length / total * extra for length in legs.tolist()]
    alloc = [math.floor(s) for s in share]
    rest = extra - sum(alloc)
    if rest > 0:
        # By -(share - alloc), written alloc - share (the same float, exactly).
        behind = [a - s for s, a in zip(share, alloc)]
        order = sorted(range(len(share)), key=behind.__getitem__)
        for k in order[:rest]:
            alloc[k] += 1
    leg, t = [], []
    for k, a in enumerate(alloc):
        leg += [k] * (a + 1)
        t += [j / (a + 1) for j in range(a + 1)]
    return np.array(leg, dtype=np.intp), np.array(t, dtype=float)[:, None]


def _clean_small(pts: np.ndarray) -> np.ndarray:
    """
    Return ``pts`` without repeated and straight vertices, in Python floats.

    The steps of the numpy form (repeated vertices merged, then :func:`drop_straight`)
    with the same floating-point operations, for a polyline of a few points (the search's
    have a handful: numpy's per-call overhead was most of the resampling).
    """
    rows = pts.tolist()
    kept = rows[:1] + [p for q, p in zip(rows, rows[1:]) if p != q]
    if len(kept) < 3:
        return np.asarray(kept, dtype=float).reshape(-1, 2)
    out = kept[:1]
    for o, a, b in zip(kept, kept[1:], kept[2:]):
        # Straight: collinear (turn) and not turning back (the edges' dot product > 0).
        if turn(o, a, b) != 0 or (a[0] - o[0]) * (b[0] - a[0]) + (a[1] - o[1]) * (
                b[1] - a[1]) <= 0:
            out.append(a)
    out.append(kept[-1])
    return np.asarray(out, dtype=float)


def reduce_corners(polyline, n: int, checker: CollisionChecker) -> np.ndarray:
    """
    Drop corners of ``polyline``, flattest first, while it has more than ``n`` of them.

    A corner is dropped only when the segment that replaces it is collision-free
    (``checker``), so the result stays free if the input is; it has more than ``n``
    corners only when no remaining corner can go.
    """
    pts = np.asarray(polyline, dtype=float).reshape(-1, 2)
    while len(pts) - 2 > n:
        turn = corner_angles(pts)
        order = np.argsort(turn, kind='stable') + 1
        # The new segment joins two points inside the (convex) bounds: only the
        # obstacles can block it.
        ok = np.flatnonzero(checker.segments_clear(pts[order - 1], pts[order + 1]))
        if ok.size == 0:
            break
        pts = np.delete(pts, int(order[ok[0]]), axis=0)
    return pts
