"""
Path density: points added along a planned path so that it is no sparser than asked.

The CFS loop optimises a few dozen waypoints; a ROS controller follows a path at about the
map's resolution. :func:`densify` inserts evenly spaced points on every segment longer than
the spacing, after the loop (the dense path never enters the QP). Points on a segment of a
collision-free path are collision-free, and the length stays the same. :func:`dense_line`
gives the same for the planner's straight line in closed form. No ROS here.
"""
import math
from typing import Optional, Tuple

import numpy as np

# Metres: the spacing a Nav2 user expects, one map cell of Nav2's maps (NavFn and Smac
# return a pose per cell); the node's and the map scenes' default.
NAV2_PATH_RESOLUTION = 0.05
# At most this many points: a guard against a tiny spacing on a huge route.
MAX_POINTS = 10 ** 5


def densify(path, spacing, max_points: int = MAX_POINTS) -> np.ndarray:
    """
    Return ``path`` (M, 2) with points inserted so that no segment is longer than ``spacing``.

    The original points are kept; a segment of length L gets ceil(L / spacing) - 1 evenly
    spaced points. ``spacing`` None or 0 returns the path unchanged. When that would give
    more than ``max_points`` points, the spacing is widened until it does not. Raises
    ValueError for a negative or non-finite spacing.
    """
    path = np.asarray(path, dtype=float)
    if spacing is None or spacing == 0 or len(path) < 2:
        return path
    spacing = float(spacing)
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f'path_resolution: must be a finite number > 0, got {spacing!r}')
    steps = path[1:] - path[:-1]
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    budget = max(int(max_points), len(path))
    while True:
        pieces = np.maximum(np.ceil(lengths / spacing - 1e-9), 1).astype(np.int64)
        total = int(pieces.sum()) + 1
        if total <= budget:
            break
        spacing *= 1.01 * total / budget
    segment = np.repeat(np.arange(len(steps)), pieces)
    first = np.cumsum(pieces) - pieces
    fraction = (np.arange(total - 1) - first[segment]) / pieces[segment]
    out = np.empty((total, 2))
    out[:-1] = path[:-1][segment] + fraction[:, None] * steps[segment]
    out[-1] = path[-1]
    return out


def dense_line(start, goal, num_waypoints: int, spacing,
               max_points: int = MAX_POINTS) -> Optional[Tuple[np.ndarray, int]]:
    """
    Return ``(densify(evenly_spaced(start, goal, num_waypoints), spacing), p)`` at once, or None.

    Every segment of the evenly spaced line gets the same ``p`` pieces, so point k of the
    K = (num_waypoints + 1) p + 1 points is ``start + (k / K) (goal - start)``: one product
    instead of the waypoints, their steps and lengths and densify's gathering (a plan on a
    free straight line cost 15 us in them). Every p-th point is the evenly spaced waypoint
    bit for bit (k / K of k = i p is i / (n + 1), rounded the same); the others differ from
    densify's by rounding (a few ulps of the coordinates). None where densify might cut a
    segment differently (its length at a piece boundary, within rounding) or would widen
    the spacing (too many points): the caller densifies then.
    """
    (x0, y0), (x1, y1) = start, goal
    spacing = float(spacing)
    segments = int(num_waypoints) + 1
    q = math.hypot(x1 - x0, y1 - y0) / segments / spacing - 1e-9
    # Densify's segment lengths are rounded from the waypoints' coordinates: each is off by
    # a few ulps of the largest (2e-16 each), divided by the spacing; the slack is 7 times that.
    slack = 1e-12 * (1.0 + abs(q)) + 1e-13 * max(abs(x0), abs(y0), abs(x1), abs(y1)) / spacing
    pieces = max(math.ceil(q - slack), 1)
    budget = max(int(max_points), segments + 1)
    if pieces != max(math.ceil(q + slack), 1) or segments * pieces >= budget:
        return None
    total = segments * pieces
    fraction = np.arange(total + 1.0)
    fraction /= total
    out = np.empty((total + 1, 2))
    # Axis by axis: the inner loops of a (K, 2) broadcast are 2 long (twice the time).
    out[:, 0] = fraction * (x1 - x0) + x0
    out[:, 1] = fraction * (y1 - y0) + y0
    out[0, 0], out[0, 1], out[-1, 0], out[-1, 1] = x0, y0, x1, y1
    return out, pieces
