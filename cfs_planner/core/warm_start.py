"""
Warm starts: the previous plan, cut to the robot's pose, kept while it is still the best.

A replan from a pose on the previous plan starts from what is left of that plan when it is
still collision-free, and gives way to the global search when the search finds a way
shorter by more than ``WARM_START_SLACK`` (an obstacle was removed or moved).
"""
from typing import Optional

from cfs_planner.core.geometry.polygon import drop_straight
from cfs_planner.core.init.global_path import global_init
from cfs_planner.core.init.resample import reduce_corners, resample_keep_corners
import numpy as np

# A warm start is dropped for the global search when the search is shorter by more than this
# fraction (a new, shorter homotopy class, e.g. after an obstacle was removed).
WARM_START_SLACK = 1e-3


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths of an (M, 2) path."""
    path = np.asarray(path, dtype=float)
    if path.shape[0] < 2:
        return 0.0
    d = path[1:] - path[:-1]
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def trim_warm_start(previous, start, goal, goal_tolerance: float = 1e-6) -> Optional[np.ndarray]:
    """
    Cut a previous path to start at ``start``: drop what lies behind its closest point.

    Returns ``[start, remaining points..., goal]`` or None when ``previous`` is unusable
    (not an (M, 2) finite array with M >= 2, or not ending at ``goal``).
    """
    try:
        w = np.asarray(previous, dtype=float)
    except (TypeError, ValueError):
        return None
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 2 or not np.all(np.isfinite(w)):
        return None
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if np.linalg.norm(w[-1] - goal) > goal_tolerance * (1.0 + np.abs(goal).max()):
        return None
    a, b = w[:-1], w[1:]
    d = b - a
    dd = np.einsum('kd,kd->k', d, d)
    t = np.clip(np.einsum('kd,kd->k', start - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    closest = a + t[:, None] * d
    j = int(np.argmin(np.einsum('kd,kd->k', closest - start, closest - start)))
    rest = w[j + 1:]
    out = np.vstack([start[None, :], rest])
    out[-1] = goal
    # Drop points that coincide with their predecessor (e.g. the start itself).
    keep = np.concatenate([[True], np.any(np.diff(out, axis=0) != 0.0, axis=1)])
    keep[-1] = True
    out = out[keep]
    if out.shape[0] < 2:
        out = np.vstack([start, goal])
    return out


def warm_start_path(scene, config, checker, warm_start):
    """
    Return ``(path, how)`` from a previous plan, or None when it cannot be used.

    None: the previous path is unusable (see :func:`trim_warm_start`) or no longer free.
    ``how`` is 'warm start', or 'global search' when the search found a way shorter by
    more than ``WARM_START_SLACK``.
    """
    n = config.num_waypoints
    # A dense previous path (path_resolution) is its corners again, in the same place:
    # reduce_corners is quadratic in the points.
    trimmed = trim_warm_start(drop_straight(warm_start), scene.start, scene.goal)
    if trimmed is None or not checker.path_is_free(trimmed):
        return None
    # Exactly n points when dropping the flattest corners keeps it free, else as few more
    # as the obstacles allow (still free).
    path = resample_keep_corners(reduce_corners(trimmed, n, checker), n)
    if config.initialization == 'straight':
        return path, 'warm start'
    # A removed or moved obstacle may have opened a shorter way that the old plan's
    # homotopy class cannot reach; the (cached, cheap) global search tells, and the warm
    # start is kept only when it is as short.
    searched = global_init(scene, n, config, checker=checker)
    if searched is None or path_length(searched) >= path_length(path) * (1.0 - WARM_START_SLACK):
        return path, 'warm start'
    return searched, 'global search'
