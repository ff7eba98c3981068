"""
The seed's initialisation: the straight line, with blocked points moved vertically out.

Kept for the seed-faithful configuration and as the fallback when the global search,
which keeps a margin beyond the radius, finds no way.
"""
import functools
import math
from typing import Optional

from cfs_planner.core.cache import bounded_cache
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.offset import inflate
from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.core.search.margins import MIN_SEARCH_MARGIN, search_margin
import numpy as np
import shapely

# Grown pieces of a model, keyed by id(model) (the entry holds the model, so the id stays
# unique while cached).
_blocked_cache = bounded_cache('straight-line blocked region', 8)


def _prepared(geom):
    shapely.prepare(geom)
    return geom


def inflated_pieces(model, extra: float, max_excess: Optional[float] = None):
    """
    Return every piece of ``model`` grown by ``extra`` as a circumscribing shapely polygon.

    A polygon piece (radius 0) is inflated with :func:`inflate`; a circle piece becomes a
    regular polygon around the disc of radius ``radii + extra``. Each result contains the
    true grown piece.
    """
    if max_excess is None:
        max_excess = max(extra, MIN_SEARCH_MARGIN)
    out = []
    k = 32
    stretch = 1.0 / math.cos(math.pi / k)
    angles = np.arange(k) * (2.0 * math.pi / k)
    unit = np.c_[np.cos(angles), np.sin(angles)]
    for p in range(model.num_pieces):
        ring = model.piece(p)
        rho = float(model.radii[p])
        if rho > 0 or len(ring) < 3:
            rr = (rho + extra) * stretch
            out.append(shapely.Polygon(ring.mean(axis=0) + rr * unit) if len(ring) == 1
                       else shapely.buffer(shapely.MultiPoint(ring).convex_hull,
                                           (rho + extra) * stretch, quad_segs=k // 4))
        else:
            out.append(shapely.Polygon(ring))
    polys = object_array(out)
    plain = model.radii[:len(polys)] <= 0 if len(polys) else np.zeros(0, dtype=bool)
    if extra > 0 and plain.any():
        polys[plain] = inflate(polys[plain], extra, max_excess)
    return polys


def evenly_spaced(start, goal, num_waypoints: int) -> np.ndarray:
    """Return the segment start -> goal with ``num_waypoints`` evenly spaced interior points."""
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    # All rows at once, then the ends exactly (a third of the time of stacking them).
    path = start + _fractions(int(num_waypoints)) * (goal - start)
    path[0] = start
    path[-1] = goal
    return path


@functools.lru_cache(maxsize=16)
def _fractions(n: int) -> np.ndarray:
    """Return the column (n + 2, 1) of k / (n + 1), read-only (shared by every call)."""
    out = (np.arange(n + 2) / (n + 1))[:, None]
    out.flags.writeable = False
    return out


def straight_init(scene, num_waypoints: int, config=None, model=None) -> np.ndarray:
    """
    Return the seed's initial path: the straight line, with blocked points moved vertically.

    ``num_waypoints`` interior points are spread evenly on the segment start -> goal. A
    point inside a piece of ``model`` (default: built from ``config``) grown by
    ``robot_radius + search margin`` moves
    straight up or down, whichever is shorter, to the nearest height at its x that is out
    of every grown piece and inside the bounds shrunk by the radius. A point with no such
    height stays where it is (the CFS loop recovers from an infeasible reference). The
    result has ``num_waypoints + 2`` rows.
    """
    n = int(num_waypoints)
    path = evenly_spaced(scene.start, scene.goal, n)
    if model is None:
        model = build_obstacle_model(scene, config if config is not None else PlannerConfig())
    if model.num_pieces == 0 or n == 0:
        return path
    r = float(scene.robot_radius)
    margin = search_margin(config)
    blocked = _blocked_cache.get_or_build(
        (id(model), r + margin),
        lambda: (model, _prepared(shapely.union_all(inflated_pieces(model, r + margin)))))[1]
    b = scene.bounds
    lo, hi = b.min_y + r, b.max_y - r
    if lo > hi:
        return path
    inner = path[1:-1]
    hit = shapely.intersects(blocked, shapely.points(inner))
    if not hit.any():
        return path
    idx = np.flatnonzero(hit)
    lines = shapely.linestrings(np.stack([
        np.c_[inner[idx, 0], np.full(len(idx), lo)],
        np.c_[inner[idx, 0], np.full(len(idx), hi)]], axis=1))
    cuts = shapely.intersection(lines, blocked)
    for k, cut in zip(idx, cuts):
        y = inner[k, 1]
        spans = sorted((float(g.bounds[1]), float(g.bounds[3]))
                       for g in shapely.get_parts(cut) if not g.is_empty)
        best = None
        # Free heights are the gaps between merged blocked spans (and the bounds).
        merged = []
        for s0, s1 in spans:
            if merged and s0 <= merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], s1)
            else:
                merged.append([s0, s1])
        for s0, s1 in merged:
            if s0 <= y <= s1:
                eps = 1e-9 * max(1.0, abs(s1), abs(s0))
                options = [v for v in (s1 + eps, s0 - eps) if lo <= v <= hi]
                options = [v for v in options
                           if not any(m0 < v < m1 for m0, m1 in merged)]
                if options:
                    best = min(options, key=lambda v: abs(v - y))
                break
        if best is not None:
            inner[k, 1] = best
    return path
