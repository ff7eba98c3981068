"""
A one-sided Douglas-Peucker: fewer ring vertices, the polygon never shrinks by more than a slack.

Plain Douglas-Peucker moves a boundary both ways, so a cover built with it must first grow
by the whole tolerance (every wall then stands that far out). Here a chord may skip
vertices that lie on the polygon's side of it (it fills notches, at most ``tolerance``
deep) but passes at most ``slack`` inside any skipped vertex; growing the result by
``slack`` then covers the input again. Straight walls keep their place, and a ragged wall
ends up a chord over its outermost cells. Vectorised over every ring at once: each round
splits every chord that is still too far at its worst vertex. No ROS here.
"""
from typing import Optional

import numpy as np

# Vertices this close to the line of their neighbours are dropped first (in the rings'
# units): collinear points of the cell trace, and its corner gaps (under 1e-6).
_COLLINEAR = 1e-6


def outer_simplify(xy: np.ndarray, ring_offsets: np.ndarray, tolerance: float,
                   slack: float, fixed: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Return a bool mask over ``xy``: the vertices each simplified ring keeps.

    ``xy`` (N, 2) holds closed rings (first vertex repeated last) one after another,
    ``ring_offsets`` (R + 1) where each starts. Each ring must have the polygon on its
    LEFT (shapely.orient_polygons: exteriors counter-clockwise, holes clockwise). Every
    skipped vertex lies at most ``tolerance`` to the left of the chord that replaces it
    (the polygon grows into a notch) and at most ``slack`` to its right (the polygon
    loses that much; 1e-6 more for a vertex dropped as collinear). Each ring keeps its
    first and last vertex, at least one more, and the vertices of the bool mask
    ``fixed``. The chords are judged one by one: where a ring comes back near itself, a
    chord may cross its other part (keep those vertices).
    """
    xy = np.asarray(xy, dtype=float)
    offsets = np.asarray(ring_offsets, dtype=np.int64)
    keep = np.zeros(len(xy), dtype=bool)
    if len(xy) == 0:
        return keep
    starts, ends = offsets[:-1], offsets[1:] - 1
    # Collinear vertices never need keeping: the rest of the work is on the others.
    sub = _not_collinear(xy, starts, ends)
    if fixed is not None:
        sub |= np.asarray(fixed, dtype=bool)
    index = np.flatnonzero(sub)
    sub_offsets = np.searchsorted(index, offsets)
    sub_keep = _simplify(xy[index], sub_offsets, tolerance, slack,
                         None if fixed is None else np.asarray(fixed, dtype=bool)[index])
    keep[index[sub_keep]] = True
    return keep


def _simplify(xy, offsets, tolerance, slack, fixed) -> np.ndarray:
    """Return the keep mask of :func:`outer_simplify` when no vertex is collinear."""
    starts, ends = offsets[:-1], offsets[1:] - 1
    keep = np.zeros(len(xy), dtype=bool)
    keep[starts] = True
    keep[ends] = True
    if fixed is not None:
        keep |= fixed
    # A third vertex per ring, so that no chord starts and ends at the same point: the
    # one farthest from the start.
    ring = np.repeat(np.arange(len(starts)), offsets[1:] - offsets[:-1])
    far = np.hypot(*(xy - xy[starts[ring]]).T)
    farthest = far == np.maximum.reduceat(far, starts)[ring]
    keep[_first_per_group(np.flatnonzero(farthest), ring)] = True
    # Every skipped vertex with the ends of its chord (the kept vertices around it): a
    # round works on these flat arrays, a chord being a run of equal ends.
    index = np.arange(len(xy))
    before = np.maximum.accumulate(np.where(keep, index, 0))
    after = np.minimum.accumulate(np.where(keep, index, len(xy))[::-1])[::-1]
    v = np.flatnonzero(~keep)
    a, b = before[v], after[v]
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    while len(v):
        v, a, b = _split_round(x, y, keep, v, a, b, tolerance, slack)
    return keep


def _not_collinear(xy, starts, ends) -> np.ndarray:
    """Return the vertices off the line through their neighbours (ring ends always)."""
    prev = np.roll(xy, 1, axis=0)
    nxt = np.roll(xy, -1, axis=0)
    d = nxt - prev
    cross = d[:, 0] * (xy[:, 1] - prev[:, 1]) - d[:, 1] * (xy[:, 0] - prev[:, 0])
    out = np.abs(cross) > _COLLINEAR * np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)
    out[starts] = True
    out[ends] = True
    return out


def _split_round(x, y, keep, v, a, b, tolerance, slack):
    """
    Split every chord whose skipped vertices stray too far at its worst vertex.

    ``v`` are the skipped vertices (ascending), ``a`` and ``b`` the ends of their chords;
    returns those of the chords still to look at.
    """
    ax, ay = x[a], y[a]
    dx, dy = x[b] - ax, y[b] - ay
    norm = np.hypot(dx, dy)
    side = (dx * (y[v] - ay) - dy * (x[v] - ax)) / np.where(norm > 0, norm, 1.0)
    # Worst first: cutting into the polygon beyond the slack, then filling too deep.
    score = np.where(side < -slack, 1e9 - side, np.where(side > tolerance, side, 0.0))
    score[norm == 0] = 1e18           # a chord of zero length: split it anyway
    new = np.empty(len(v), dtype=bool)
    new[0] = True
    np.not_equal(a[1:], a[:-1], out=new[1:])
    first = np.flatnonzero(new)
    chord = np.cumsum(new) - 1
    worst = np.maximum.reduceat(score, first)
    bad = worst > 0
    if not bad.any():
        return v[:0], a[:0], b[:0]
    # The first worst vertex of each bad chord splits it.
    hits = np.flatnonzero((score == worst[chord]) & bad[chord])
    hits = hits[np.concatenate(([True], chord[hits][1:] != chord[hits][:-1]))]
    mid = v[hits]
    keep[mid] = True
    split = np.full(len(first), -1)
    split[chord[hits]] = mid
    at = split[chord]
    stay = (at >= 0) & (v != at)
    v, a, b, at = v[stay], a[stay], b[stay], at[stay]
    after = v > at
    return v, np.where(after, at, a), np.where(after, b, at)


def _first_per_group(index: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Return the first of ``index`` (ascending) in each group (``group`` over all items)."""
    g = group[index]
    return index[np.concatenate(([True], g[1:] != g[:-1]))] if len(index) else index
