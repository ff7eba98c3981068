"""
Path density: points added along a planned path so that it is no sparser than asked.

The CFS loop optimises a few dozen waypoints; a ROS controller follows a path at about the
map's resolution. :func:`densify` inserts evenly spaced points on every segment longer than
the spacing, after the loop (the dense path never enters the QP). Points on a segment of a
collision-free path are collision-free, and the length stays the same. No ROS here.
"""
import math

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


def drop_collinear(path, tolerance: float = 1e-9) -> np.ndarray:
    """
    Return ``path`` without the interior points that lie on the segment joining neighbours.

    The inverse of :func:`densify` (the polyline is the same, up to ``tolerance`` relative
    to the segment lengths): a dense path handed back as a warm start costs the search what
    its few corners cost, not what its hundreds of points would.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or len(path) < 3:
        return path
    before = path[1:-1] - path[:-2]
    after = path[2:] - path[1:-1]
    cross = before[:, 0] * after[:, 1] - before[:, 1] * after[:, 0]
    dot = np.einsum('kd,kd->k', before, after)
    scale = np.hypot(*before.T) * np.hypot(*after.T)
    on_segment = (np.abs(cross) <= tolerance * scale) & (dot > 0)
    keep = np.concatenate([[True], ~on_segment, [True]])
    return path[keep]
