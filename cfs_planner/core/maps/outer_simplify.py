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
    kept = np.flatnonzero(keep)
    chord = ~np.isin(kept[:-1], ends)      # a ring's last vertex starts no chord
    a, b = kept[:-1][chord], kept[1:][chord]
    while len(a):
        a, b = _split_round(xy, keep, a, b, tolerance, slack)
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


def _split_round(xy, keep, a, b, tolerance, slack):
    """Split every chord (a, b) whose skipped vertices stray too far; return the new ones."""
    length = b - a - 1
    live = length > 0
    a, b, length = a[live], b[live], length[live]
    if not len(a):
        return a, b
    seg = np.repeat(np.arange(len(a)), length)
    first = np.concatenate(([0], np.cumsum(length)[:-1]))
    k = np.arange(len(seg)) - first[seg] + a[seg] + 1
    chord = xy[b] - xy[a]
    norm = np.hypot(chord[:, 0], chord[:, 1])
    rel = xy[k] - xy[a[seg]]
    side = (chord[seg, 0] * rel[:, 1] - chord[seg, 1] * rel[:, 0])
    side = side / np.where(norm > 0, norm, 1.0)[seg]
    # Worst first: cutting into the polygon beyond the slack, then filling too deep.
    score = np.where(side < -slack, 1e9 - side, np.where(side > tolerance, side, 0.0))
    score[(norm == 0)[seg]] = 1e18      # a chord of zero length: split it anyway
    worst = np.maximum.reduceat(score, first)
    bad = worst > 0
    if not bad.any():
        return a[:0], b[:0]
    hits = _first_per_group(np.flatnonzero((score == worst[seg]) & bad[seg]), seg)
    mid = k[hits]
    keep[mid] = True
    sa, sb = a[seg[hits]], b[seg[hits]]
    return np.concatenate((sa, mid)), np.concatenate((mid, sb))


def _first_per_group(index: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Return the first of ``index`` (ascending) in each group (``group`` over all items)."""
    g = group[index]
    return index[np.concatenate(([True], g[1:] != g[:-1]))] if len(index) else index
