"""
The exact final check of a path against the original obstacles, with shapely.

A path (M, 2) is free when every point lies in the bounds shrunk by the robot radius and
every segment keeps a distance of at least the radius from every original obstacle
polygon. For a point robot (radius 0) a segment may touch a corner or run along an edge,
but must not enter an obstacle's interior. The only tolerance is ``TOLERANCE`` (1e-9 m),
for float noise: nothing that the check accepts penetrates by more than that.
"""
import math
from typing import Optional

from cfs_planner.core.cache import bounded_cache, RecentBases, wkb_keys
from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.geometry.region import tiled_parts
from cfs_planner.core.shapely_calls import linestrings as _lines, points as _points, \
    tree_dwithin, tree_intersects
import numpy as np
import shapely
from shapely.geometry import Polygon

# Float-noise tolerance of every test, in metres.
TOLERANCE = 1e-9


def _fmt(p) -> str:
    return f'[{p[0]:.6g}, {p[1]:.6g}]'


def _finite_key(p):
    """Return ``p`` as a tuple of two finite floats, or why it is not one (a string)."""
    if isinstance(p, np.ndarray) and p.shape == (2,) and p.dtype == np.float64:
        x, y = p.tolist()          # a plan's start and goal: without numpy's checks
        if math.isfinite(x) and math.isfinite(y):
            return x, y
    p = np.asarray(p, dtype=float).reshape(-1)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        return f'point {p.tolist()} is not a finite [x, y]'
    return float(p[0]), float(p[1])


SHRUNK_CACHE_SIZE = 4096
_shrunk_cache = bounded_cache('shrunk obstacles', SHRUNK_CACHE_SIZE)
# The obstacles' arrays, tiles and tree per obstacle tuple (a map's later plans share one:
# its 200 obstacles took 50 us to gather and index for every plan).
_indexed = bounded_cache('indexed obstacles', 8)
# The recent entries by a small key, for the obstacle tuples that extend one of them.
_index_bases = RecentBases('indexed obstacle bases', 4)


def _indexed_obstacles(obstacles: tuple):
    """
    Return ``(ids, polygons, parts, owner, tree)`` of ``obstacles`` (cached per tuple).

    A new tuple of a recent one's obstacles (the node gathers its layers for every plan)
    takes its entry; one that extends a recent one (a dropped box on a map) takes that
    one's arrays and tiles and tiles only the added obstacles (the tree over all parts
    costs microseconds).
    """
    # Keyed by the tuple's id; the entry holds the tuple, so the id is not reused meanwhile.
    hit = _indexed.get(id(obstacles))
    if hit is not None and hit[0] is obstacles:
        return hit[1]
    ob_ids = tuple(map(id, obstacles))
    base = _index_bases.longest_prefix(ob_ids, least_added=0)
    if base is not None and base[0] == len(ob_ids):
        # The same obstacles in a new tuple (the node gathers its layers for every plan).
        entry = base[1][1]
        _indexed.put(id(obstacles), (obstacles, entry))
        return entry
    if base is None:
        ids = [ob.id for ob in obstacles]
        polygons = object_array(ob.polygon for ob in obstacles)
        # Queries run on tiles of the large polygons (see tiled_parts); _query maps them back.
        parts, owner = tiled_parts(polygons)
        entry = (ids, polygons, parts, owner, shapely.STRtree(parts))
    else:
        known, (_, (b_ids, b_polygons, b_parts, b_owner, _)) = base
        added = obstacles[known:]
        polygons = object_array(ob.polygon for ob in added)
        new_parts, new_owner = tiled_parts(polygons)
        parts = np.concatenate([b_parts, new_parts])
        entry = (b_ids + [ob.id for ob in added], np.concatenate([b_polygons, polygons]),
                 parts, np.concatenate([b_owner, new_owner + len(b_polygons)]),
                 shapely.STRtree(parts))
    _indexed.put(id(obstacles), (obstacles, entry))
    # The base holds the obstacles, so their ids are not reused while it is kept.
    _index_bases.put(ob_ids, (obstacles, entry))
    return entry


def _shrunk(polygons: np.ndarray) -> np.ndarray:
    """Return the polygons shrunk by TOLERANCE, cached per geometry (replans reuse them)."""
    if not len(polygons):
        return polygons
    return object_array(_shrunk_cache.get_or_build_many(
        wkb_keys(polygons),
        lambda missing: shapely.buffer(polygons[missing], -TOLERANCE, join_style='mitre',
                                       mitre_limit=10.0)))


class CollisionChecker:
    """
    Exact collision checks of points and paths in one scene.

    Build once per scene (it holds an STRtree of the obstacles); every query is vectorised.
    """

    def __init__(self, scene):
        self.scene = scene
        self.radius = float(scene.robot_radius)
        b = scene.bounds
        r = self.radius
        self.inner = (b.min_x + r, b.min_y + r, b.max_x - r, b.max_y - r)
        self.ids, self.polygons, self.parts, self.owner, self.tree = _indexed_obstacles(
            tuple(scene.obstacles))
        if self.radius > TOLERANCE:
            # Collision when closer than radius - TOLERANCE to the original polygon.
            self._predicate = 'dwithin'
            self._distance = self.radius - TOLERANCE
        else:
            # Collision when meeting the polygon shrunk by TOLERANCE (its interior, robustly).
            # The shrunk polygons lie inside the originals, so the tree over the originals
            # finds every candidate; each obstacle is shrunk only when first a candidate
            # (a start or goal check then shrinks one obstacle, not all).
            self._predicate = 'intersects'
            self._distance = None
            self._shrunk_of = np.full(len(self.parts), None, dtype=object)
        # Answers for points already asked (a plan asks about its start and goal again in
        # the search); a checker belongs to one scene, so they cannot change.
        self._points = {}

    # ---- points ---------------------------------------------------------------------

    def _bounds_problem(self, index: Optional[int], p) -> Optional[str]:
        lo_x, lo_y, hi_x, hi_y = self.inner
        t = TOLERANCE
        if lo_x - t <= p[0] <= hi_x + t and lo_y - t <= p[1] <= hi_y + t:
            return None
        what = 'point' if index is None else f'point {index}'
        b = self.scene.bounds
        if not b.contains(p):
            return f'{what} {_fmt(p)} lies outside the bounds {b.as_list()}'
        return (f'{what} {_fmt(p)} lies within the robot radius {self.radius:g} of the '
                f'bounds {b.as_list()}')

    def point_collision(self, p) -> Optional[str]:
        """Return why the robot cannot stand at ``p`` (bounds or an obstacle), or None."""
        return self.points_collision((p,))[0]

    def points_collision(self, points) -> list:
        """
        Return :meth:`point_collision` of each of ``points``, with one tree query for all.

        A plan asks about its start and goal together: one query of both points costs
        about what one point cost through the public query.
        """
        keys, answers, todo = [], {}, []
        for p in points:
            key = _finite_key(p)
            keys.append(key)
            if not isinstance(key, tuple):
                continue
            if key not in answers:
                known = self._points.get(key, False)
                if known is False:
                    known = self._bounds_problem(None, key)
                    if known is None and len(self.polygons):
                        todo.append(key)
                answers[key] = known
        if todo:
            which, hit = self._query(_points(np.array(todo)))
            for j in (np.unique(which).tolist() if which.size else ()):
                answers[todo[j]] = self._obstacle_problem(todo[j], int(hit[which == j].min()))
        for key, problem in answers.items():
            if key not in self._points:
                if len(self._points) >= 16:
                    self._points.clear()
                self._points[key] = problem
        return [answers[key] if isinstance(key, tuple) else key for key in keys]

    def _obstacle_problem(self, p, k: int) -> str:
        """Say how the point ``p`` (in the bounds) meets obstacle ``k``, the first it meets."""
        poly = self.polygons[k]
        d = float(shapely.distance(poly, shapely.Point(p)))
        if d <= TOLERANCE:
            return f'point {_fmt(p)} lies inside obstacle {self.ids[k]}'
        return (f'point {_fmt(p)} lies within the robot radius {self.radius:g} of '
                f'obstacle {self.ids[k]} (distance {d:.6g})')

    def point_is_free(self, p) -> bool:
        """Tell whether the robot can stand at ``p``."""
        return self.point_collision(p) is None

    # ---- paths ----------------------------------------------------------------------

    def _query(self, geoms):
        """Return the (geometry, obstacle) index pairs in collision, shape (2, K)."""
        if len(self.polygons) == 0 or len(geoms) == 0:
            return np.zeros((2, 0), dtype=np.int64)
        if self._predicate == 'dwithin':
            pairs = tree_dwithin(self.tree, geoms, self._distance)
        else:
            pairs = tree_intersects(self.tree, geoms)
            if pairs.shape[1]:
                shrunk = self._shrunk_targets(np.unique(pairs[1]))
                hit = shapely.intersects(np.asarray(geoms, dtype=object)[pairs[0]],
                                         shrunk[pairs[1]])
                pairs = pairs[:, hit]
        # The pairs are the query's own new array: the parts become their obstacles in
        # place (np.stack of the two rows cost more than the query of a path's line).
        pairs[1] = self.owner[pairs[1]]
        return pairs

    def _shrunk_targets(self, needed) -> np.ndarray:
        """Shrink the obstacles ``needed`` that are not yet (cached); return them all."""
        todo = needed[shapely.is_missing(self._shrunk_of[needed])] if len(needed) else needed
        if len(todo):
            self._shrunk_of[todo] = _shrunk(self.parts[todo])
        return self._shrunk_of

    def first_collision(self, path) -> Optional[str]:
        """
        Return a readable reason why ``path`` (M, 2) is not free, or None when it is.

        Names the first offending point or segment (by index) and the obstacle id.
        """
        try:
            path = np.asarray(path, dtype=float)
        except (TypeError, ValueError):
            return 'path is not an array of numbers'
        if path.ndim != 2 or path.shape[1] != 2 or path.shape[0] == 0:
            return f'path must be a non-empty (M, 2) array, got shape {path.shape}'
        # The path's extent answers the finiteness, the bounds and the one-point tests at
        # once when all pass (the usual case); each test is made point by point otherwise.
        low, high = path.min(axis=0), path.max(axis=0)
        lo_x, lo_y, hi_x, hi_y = self.inner
        t = TOLERANCE
        if not (lo_x - t <= low[0] and high[0] <= hi_x + t
                and lo_y - t <= low[1] and high[1] <= hi_y + t):
            bad = ~np.all(np.isfinite(path), axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                return f'point {i} {path[i].tolist()} is not finite'
            out = ((path[:, 0] < lo_x - t) | (path[:, 0] > hi_x + t)
                   | (path[:, 1] < lo_y - t) | (path[:, 1] > hi_y + t))
            i = int(np.flatnonzero(out)[0])
            return self._bounds_problem(i, path[i])
        if len(path) == 1:
            problem = self.point_collision(path[0])
            return None if problem is None else 'point 0: ' + problem
        if (low < high).any():
            # The whole path as one line first: it is within the distance of (or meets) an
            # obstacle exactly when one of its segments is, and one query of one line costs
            # a quarter of one per segment; the segments are only needed to name a problem.
            # (A line of one repeated point has no extent for the tree: not this way.)
            if not self._query(_lines(path[None]))[1].size:    # (a one-element array)
                return None
        seg = np.stack([path[:-1], path[1:]], axis=1)
        degenerate = np.all(seg[:, 0] == seg[:, 1], axis=1)
        geoms = np.empty(len(seg), dtype=object)
        if (~degenerate).any():
            geoms[~degenerate] = _lines(seg[~degenerate])
        if degenerate.any():
            geoms[degenerate] = _points(seg[degenerate, 0])
        seg_idx, ob_idx = self._query(geoms)
        if seg_idx.size == 0:
            return None
        order = np.lexsort((ob_idx, seg_idx))
        i, k = int(seg_idx[order[0]]), int(ob_idx[order[0]])
        d = float(shapely.distance(geoms[i], self.polygons[k]))
        where = f'segment {i} ({_fmt(seg[i, 0])} -> {_fmt(seg[i, 1])})'
        if d <= TOLERANCE:
            return f'{where} enters obstacle {self.ids[k]}'
        return (f'{where} passes within the robot radius {self.radius:g} of obstacle '
                f'{self.ids[k]} (distance {d:.6g})')

    def path_is_free(self, path) -> bool:
        """Tell whether every point and segment of ``path`` is free."""
        return self.first_collision(path) is None

    def clearance(self, p, at_most: Optional[float] = None) -> float:
        """
        Return the distance from ``p`` to the nearest obstacle minus the radius (or inf).

        With ``at_most``, a clearance above it may come back as any number above it (inf
        when no obstacle is that near): only the obstacles the tree finds within the radius
        plus ``at_most`` are measured (the search asks only for half the clearance, up to
        its margin; the distance to every obstacle was most of the seed's two calls).
        """
        if not len(self.polygons):
            return math.inf
        # The point as the one-element array the tree takes (shapely.Point costs more).
        geoms = _points(np.array(((float(p[0]), float(p[1])),)))
        point = geoms[0]
        polygons = self.polygons
        if at_most is not None:
            # A little beyond: a polygon at the limit, measured by its tiles, is found.
            reach = (self.radius + max(float(at_most), 0.0)) * (1.0 + 1e-9) + TOLERANCE
            near = self._within(geoms, reach)
            if not near.size:
                return math.inf
            polygons = polygons[np.unique(self.owner[near])]
        return float(shapely.distance(polygons, point).min()) - self.radius

    def segments_clear(self, a, b, extra: float = 0.0) -> np.ndarray:
        """
        Tell for each segment a[i] -> b[i] whether it keeps radius + ``extra`` from obstacles.

        Only the obstacles are checked (not the bounds), vectorised; with radius + extra at
        most the tolerance, a segment is clear when it does not enter any obstacle interior.
        """
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        d = self.radius + max(float(extra), 0.0) - TOLERANCE
        if len(a) == 1 and len(self.polygons):  # the common single leg, without overhead
            return np.array([self.segment_clear(a[0], b[0], extra)])
        # Row k is [a_k, b_k]: as (K, 2, 2) the lines' coordinates.
        ends = np.concatenate((a, b), axis=1)
        out = np.isfinite(ends).all(axis=1)
        if not len(self.polygons) or not out.any():
            return out
        same = (ends[:, :2] == ends[:, 2:]).all(axis=1)
        if not same.any() and out.all():
            # Every one a finite line (the search's legs): one call makes them all.
            geoms = _lines(ends.reshape(-1, 2, 2))
        else:
            same &= out
            line = ~same & out
            geoms = np.full(len(a), None, dtype=object)
            if same.any():
                geoms[same] = _points(a[same])
            if line.any():
                geoms[line] = _lines(ends[line].reshape(-1, 2, 2))
        if d > 0:
            hits = tree_dwithin(self.tree, geoms, d)[0]
        else:
            hits = self._query(geoms)[0]
        out[hits] = False
        return out

    def segment_clear(self, p, q, extra: float = 0.0) -> bool:
        """Tell whether the one segment p -> q keeps radius + ``extra`` from obstacles."""
        x0, y0, x1, y1 = float(p[0]), float(p[1]), float(q[0]), float(q[1])
        if not math.isfinite(x0 + y0 + x1 + y1):
            return False
        if not len(self.polygons):
            return True
        d = self.radius + max(float(extra), 0.0) - TOLERANCE
        # (linestrings makes the same line in half the time of LineString; of a (1, 2, 2)
        # array, as the one-element array the tree takes.)
        geoms = _points(np.array(((x0, y0),))) if x0 == x1 and y0 == y1 else \
            _lines(np.array((((x0, y0), (x1, y1)),)))
        if d > 0:
            return not self._within(geoms, d).size
        return not self._query(geoms)[1].size

    def _within(self, geoms, distance: float) -> np.ndarray:
        """Return the tree indices of the parts within ``distance`` of one geometry."""
        return tree_dwithin(self.tree, geoms, distance)[1]

    def free_space(self) -> Polygon:
        """Return the region the robot centre may occupy (for pictures and tests)."""
        lo_x, lo_y, hi_x, hi_y = self.inner
        if lo_x > hi_x or lo_y > hi_y:
            return Polygon()
        box = shapely.box(lo_x, lo_y, hi_x, hi_y)
        if not len(self.polygons):
            return box
        grown = shapely.buffer(self.polygons, self.radius) if self.radius > 0 else self.polygons
        return box.difference(shapely.union_all(grown))
