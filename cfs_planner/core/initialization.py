"""
The first reference path of the CFS loop.

``global`` (:func:`global_init`): the shortest path of a visibility graph over the
obstacles inflated by the robot radius plus a search margin, resampled to the waypoint
count with every corner kept, so it is collision-free and in the right homotopy class
(a U-shaped trap or a maze cannot hold the CFS loop in a local minimum). A start or goal
that is free but closer than the search margin to an obstacle (a replan from a pose on the
previous plan) is joined both by exact legs and through its exit point into the search
free space, whichever gives the shorter path.

``straight`` (:func:`straight_init`): the seed's line from start to goal, with points that
fall inside an obstacle piece moved vertically out.

The inflated free space and its visibility graph are cached per obstacle set; edges are
tested lazily (only those an A* search needs) and memoised, so a replan with unchanged
obstacles costs little more than connecting the new start.
"""
from collections import OrderedDict
import heapq
import math
import threading
from typing import Optional

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry import object_array, wkb_keys
from cfs_planner.core.obstacle_model import build_obstacle_model
import numpy as np
import shapely

# The search inflates obstacles by robot_radius + SEARCH_MARGIN_FACTOR * safety_margin, so
# the initial path is strictly inside the CFS constraints (radius + safety_margin).
SEARCH_MARGIN_FACTOR = 3.0
MIN_SEARCH_MARGIN = 1e-6
# Mitre ratio limit of the inflation (corners sharper than this are inflated round).
MITRE_LIMIT = 2.0
# Cap on the quadrant segments of the round inflation.
MAX_QUAD_SEGS = 8
# How far the round corners of the global search may exceed the true ones, as a share of
# the robot radius (when that is more than the search margin): fewer corner vertices,
# fewer nodes to expand (the CFS loop then fits the path to the true shapes).
ARC_EXCESS = 0.05
ROADMAP_CACHE_SIZE = 16
# The least search margin, in float tolerances (1e-9 of the scene size).
ZERO_WIDTH_FACTOR = 4.0
# Sine of the turning angle below which a polyline vertex is no corner.
COLLINEAR_TOLERANCE = 1e-9
# Rays cast from a start or goal inside the search margin to find its way into free space.
EXIT_RAYS = 32
# Relative size (sine of the angle) below which a line counts as running along an edge.
TANGENT_TOLERANCE = 1e-9
# The bounded search: first ellipse bound, straight distance * (1 + ELLIPSE_SLACK); growth
# factor of the slack after a failed bound; a bound whose ellipse holds this share of the
# nodes searches them all.
ELLIPSE_SLACK = 0.02
ELLIPSE_GROWTH = 4.0
ELLIPSE_FULL = 0.6


class _Roadmap:
    """
    Free space of one scene at one inflation, with the visibility graph nodes.

    Free space is the bounds shrunk by ``inflation`` minus the union of the inflated
    obstacles (touching obstacles leave no gap); its reflex vertices are the graph nodes.
    Visibility is tested against the free space grown by a float tolerance, so touching
    or running along its boundary is allowed: a segment is visible when its first end lies
    in that grown free space and the segment does not meet its boundary (one vectorised,
    prepared ``intersects``).
    """

    def __init__(self, scene, inflation: float, max_excess: float):
        b = scene.bounds
        self.inflation = inflation
        lo_x, lo_y = b.min_x + inflation, b.min_y + inflation
        hi_x, hi_y = b.max_x - inflation, b.max_y - inflation
        scale = max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
        eps = 1e-9 * scale
        if lo_x > hi_x or lo_y > hi_y:
            self.free = self.free_tol = shapely.Polygon()
        else:
            box = shapely.box(lo_x, lo_y, hi_x, hi_y)
            box_tol = shapely.box(lo_x - eps, lo_y - eps, hi_x + eps, hi_y + eps)
            polys = [ob.polygon for ob in scene.obstacles]
            if polys:
                self.free = free_space(box, inflate(polys, inflation, max_excess))
                # Free space grown by a float tolerance: visibility is tested against it,
                # so segments between nodes (vertices of ``free``) never meet its boundary
                # (robust, and in GEOS much faster than boundary contact).
                self.free_tol = self.free.buffer(eps, join_style='mitre')
            else:
                self.free, self.free_tol = box, box_tol
        shapely.prepare(self.free_tol)
        # Its boundary, prepared: a segment that starts inside and never meets it stays
        # inside (GEOS answers that through a segment index and stops at the first hit,
        # several times faster than ``covers`` of a line with a free space of many holes).
        self.edge = shapely.boundary(self.free_tol)
        shapely.prepare(self.edge)
        self.parts = shapely.get_parts(self.free_tol)
        if len(self.parts) > 1:
            shapely.prepare(self.parts)
        self._nodes()
        self.lock = threading.Lock()

    def _nodes(self):
        """Reflex vertices of free space, with their ring neighbours for the tangent test."""
        if self.free.is_empty:
            self.nodes = self.prev = self.next = np.zeros((0, 2))
            self.rel_a = self.rel_b = self.nodes
        else:
            oriented = shapely.orient_polygons(self.free)  # exterior CCW, holes CW
            rings = shapely.get_rings(shapely.get_parts(oriented))
            c, p, n, _, size = ring_neighbours(rings)
            e1, e2 = c - p, n - c
            turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
            norm = np.hypot(*e1.T) * np.hypot(*e2.T)
            reflex = (turn < -1e-12 * norm) & (size >= 3)  # right turn, free space on the left
            self.nodes, self.prev, self.next = c[reflex], p[reflex], n[reflex]
        self.rel_a = self.prev - self.nodes
        self.rel_b = self.next - self.nodes
        self.size_a = np.hypot(self.rel_a[:, 0], self.rel_a[:, 1])
        self.size_b = np.hypot(self.rel_b[:, 0], self.rel_b[:, 1])
        # Unit neighbour directions, one contiguous array per component, for the fused
        # tangent test of :meth:`tangent_candidates` (the hot loop of the search).
        self._x, self._y = (np.ascontiguousarray(v) for v in self.nodes.T)
        ua = _unit(self.rel_a)
        ub = _unit(self.rel_b)
        self._ax, self._ay = (np.ascontiguousarray(v) for v in ua.T)
        self._bx, self._by = (np.ascontiguousarray(v) for v in ub.T)
        # The largest float-noise allowance of the tangent test over any pair of nodes:
        # |cross| <= TANGENT_TOLERANCE * (|dx| + |dy|) with unit neighbours and
        # |dx| + |dy| <= 2 * span, so a rejected pair has a product below -_noise.
        span = float(np.ptp(self.nodes, axis=0).max()) if len(self.nodes) else 0.0
        self._noise = TANGENT_TOLERANCE * 2.0 * (2.0 * span) ** 2
        k = len(self.nodes)
        self.vis = np.zeros((k, k), dtype=np.int8)  # 0 unknown, 1 visible, 2 blocked
        self.cand = {}  # node -> nodes tangent-compatible with it
        self.pairs = _PairTest(k)
        self.seen = set()  # nodes expanded in a bounded search (tested over part only)
        self.leg_memo = {}  # (x, y, clearance) -> leg status per node, for the goal

    def tangent_candidates(self, u: int, view=None) -> np.ndarray:
        """
        Return the nodes v whose line to node u is tangent at both ends.

        Over every node (memoised), or over the nodes of ``view`` (a :class:`_View`).
        A search that expands many nodes gets the test of all pairs at once
        (:class:`_PairTest`), the same answers for less numpy overhead.
        """
        cand = self.cand.get(u)
        if cand is None and (view is None or u in self.seen):
            # Over every node, remembered: a node expanded again (a replan on the same
            # obstacles) then costs a lookup.
            rows = self.pairs.rows(lambda: self.tangent_matrix(
                self._x, self._y, self._ax, self._ay, self._bx, self._by))
            cand = np.flatnonzero(rows[u]) if rows is not None else self._tangent_index(
                u, self._x, self._y, self._ax, self._ay, self._bx, self._by, u)
            self.cand[u] = cand
        if cand is not None:
            return cand if view is None else cand[view.member[cand]]
        self.seen.add(u)
        own = view.local.get(u)
        rows = None if own is None else view.pairs.rows(lambda: self.tangent_matrix(
            view.x, view.y, view.ax, view.ay, view.bx, view.by))
        if rows is not None:
            return view.index[np.flatnonzero(rows[own])]
        return view.index[self._tangent_index(u, view.x, view.y, view.ax, view.ay, view.bx,
                                              view.by, own)]

    def tangent_matrix(self, x, y, ax, ay, bx, by) -> np.ndarray:
        """
        Return the (k, k) table of :meth:`_tangent_index` over nodes ``x, y, ...``.

        Row i tells which nodes are tangent-compatible with node i (False on the
        diagonal), by the same floating-point operations element by element, so a row
        equals the per-node answer.
        """
        k = len(x)
        dx = x[None, :] - x[:, None]
        dy = y[None, :] - y[:, None]
        ca = dx * ay[:, None] - dy * ax[:, None]
        cb = dx * by[:, None] - dy * bx[:, None]
        # The cheap test at the first end, then the full test on the pairs that pass it.
        pre = ca * cb >= -self._noise
        np.fill_diagonal(pre, False)
        i, j = np.nonzero(pre)
        bad = _not_tangent(dx[i, j], dy[i, j], ca[i, j], cb[i, j], ax[j], ay[j], bx[j], by[j])
        out = np.zeros((k, k), dtype=bool)
        out[i[~bad], j[~bad]] = True
        return out

    def _tangent_index(self, u, x, y, ax, ay, bx, by, own):
        """
        Return the positions in ``x, y, ...`` of the nodes tangent-compatible with u.

        The test of :func:`_tangent_at` at both ends, on unit neighbour directions: a line
        is not tangent at a node when the node's neighbours lie strictly (beyond float
        noise) on opposite sides of it. At most nodes (the vertices of round corners) few
        directions are tangent, so a cheap test at u alone (a superset: its float-noise
        allowance is the largest any pair can have) comes first and the full test only
        runs on what passes it.
        """
        dx = x - self._x[u]
        dy = y - self._y[u]
        ca = dx * self._ay[u] - dy * self._ax[u]
        cb = dx * self._by[u] - dy * self._bx[u]
        pre = np.flatnonzero(ca * cb >= -self._noise)
        if own is not None:
            pre = pre[pre != own]
        bad = _not_tangent(dx[pre], dy[pre], ca[pre], cb[pre], ax[pre], ay[pre], bx[pre],
                           by[pre])
        return pre[~bad]

    def covers_point(self, p) -> bool:
        return bool(self.free_tol.covers(shapely.Point(float(p[0]), float(p[1]))))

    def node_edges_visible(self, u: int, idx: np.ndarray) -> np.ndarray:
        """Tell for each node v of ``idx`` whether the segment from node ``u`` is visible."""
        lines = np.empty((len(idx), 2, 2))
        lines[:, 0] = self.nodes[u]
        lines[:, 1] = self.nodes[idx]
        # Nodes lie inside the grown free space: meeting its boundary is all to test.
        return ~shapely.intersects(self.edge, shapely.linestrings(lines))

    def component_of(self, p):
        """Return the index of the free-space part that covers ``p``, or None."""
        parts = self.parts
        if len(parts) == 1:
            return 0 if self.covers_point(p) else None
        hit = np.flatnonzero(shapely.covers(parts, shapely.Point(float(p[0]), float(p[1]))))
        return int(hit[0]) if hit.size else None

    def segments_visible(self, a, b) -> np.ndarray:
        """Tell for each segment a[i] -> b[i] whether it stays in free space."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        if len(a) == 0 or self.free.is_empty:
            return np.zeros(len(a), dtype=bool)
        same = np.all(a == b, axis=1)
        out = np.empty(len(a), dtype=bool)
        if same.any():
            out[same] = shapely.covers(self.free_tol, shapely.points(a[same]))
        if (~same).any():
            lines = shapely.linestrings(np.stack([a[~same], b[~same]], axis=1))
            out[~same] = ~shapely.intersects(self.edge, lines) \
                & shapely.covers(self.free_tol, shapely.points(a[~same]))
        return out


def provably_disconnected(scene) -> bool:
    """
    Tell whether no path can join start and goal (a proof, not a search).

    True when they lie in different parts of a free space that contains the true one. That
    free space is the bounds shrunk by the robot radius minus the obstacles grown by
    it with inscribed round corners (GEOS puts the arc vertices on the true circle, so the
    grown polygons lie inside the true ones), grown by a float tolerance. A True answer is
    a proof; a False one only says that the search may still find a way.
    """
    b = scene.bounds
    r = float(scene.robot_radius)
    eps = 1e-9 * max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
    if b.min_x + r > b.max_x - r or b.min_y + r > b.max_y - r:
        return True
    box = shapely.box(b.min_x + r - eps, b.min_y + r - eps, b.max_x - r + eps,
                      b.max_y - r + eps)
    polys = object_array(ob.polygon for ob in scene.obstacles)
    if len(polys) == 0:
        return False
    grown = shapely.buffer(polys, r, quad_segs=MAX_QUAD_SEGS) if r > 0 else polys
    grown = shapely.buffer(grown, -eps, join_style='mitre', mitre_limit=10.0)
    free = free_space(box, grown[~shapely.is_empty(grown)])
    parts = shapely.get_parts(free)
    if len(parts) == 0:
        return True
    ends = shapely.points([scene.start, scene.goal])
    inside = [np.flatnonzero(shapely.covers(parts, p)) for p in ends]
    if inside[0].size == 0 or inside[1].size == 0:
        return False   # an end on the boundary of a part (float noise): no proof
    return not np.intersect1d(inside[0], inside[1]).size


def free_space(box, grown):
    """
    Return ``box`` minus the union of the ``grown`` polygons (a shapely geometry).

    Only groups of grown polygons that touch each other or the box boundary go through
    boolean overlay; an isolated polygon strictly inside the box becomes a hole directly
    (the common case in a field of separate obstacles, and much faster).
    """
    grown = object_array(grown)
    if len(grown) == 0:
        return box
    tree = shapely.STRtree(grown)
    a, b = tree.query(grown, predicate='intersects')
    n = len(grown)
    x0, y0, x1, y1 = shapely.bounds(box)
    corners = shapely.get_coordinates(box)
    if (len(corners) == 5 and shapely.get_num_interior_rings(box) == 0
            and np.all((corners[:, 0] == x0) | (corners[:, 0] == x1))
            and np.all((corners[:, 1] == y0) | (corners[:, 1] == y1))):
        # An axis-aligned rectangle: a polygon lies in its interior when its bounds do.
        gb = shapely.bounds(grown)
        inside = (gb[:, 0] > x0) & (gb[:, 1] > y0) & (gb[:, 2] < x1) & (gb[:, 3] < y1)
    else:
        inside = shapely.contains_properly(box, grown)
    simple = inside & (shapely.get_num_interior_rings(grown) == 0) \
        & (shapely.get_type_id(grown) == 3)
    alone = np.bincount(a, minlength=n) == 1  # intersects only itself
    holes_ok = simple & alone
    rest = grown[~holes_ok]
    free = box.difference(shapely.union_all(rest)) if len(rest) else box
    if not holes_ok.any():
        return free
    holes = grown[holes_ok]
    parts = list(shapely.get_parts(free))
    if not parts:
        return free
    if len(parts) == 1:
        owner = np.zeros(len(holes), dtype=np.int64)
    else:
        probe = shapely.get_point(shapely.get_exterior_ring(holes), 0)
        h_idx, p_idx = shapely.STRtree(object_array(parts)).query(probe,
                                                                  predicate='intersects')
        owner = np.full(len(holes), -1, dtype=np.int64)
        owner[h_idx] = p_idx
        if np.any(owner < 0):  # a hole outside every part: should not happen; be exact
            return box.difference(shapely.union_all(grown))
    exteriors = shapely.get_exterior_ring(holes)
    out = []
    for k, part in enumerate(parts):
        mine = exteriors[owner == k]
        if len(mine) == 0:
            out.append(part)
            continue
        rings = [part.exterior] + list(part.interiors) + list(mine)
        out.append(shapely.polygons(rings[0], holes=object_array(rings[1:])))
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)


def inflate(polygons, distance: float, max_excess: float):
    """
    Grow polygons by ``distance`` with polygonal arcs that circumscribe the true arcs.

    The result contains the Minkowski sum of each polygon with a disc of radius
    ``distance`` and exceeds it by at most ``max_excess`` (mitre corners when that allows,
    else round corners of the needed number of segments, at a slightly larger distance).
    """
    polys = object_array(polygons)
    if distance <= 0:
        return polys
    mitre_excess = distance * (MITRE_LIMIT - 1.0)
    if mitre_excess <= max_excess:
        # A mitre corner is exact offset lines meeting beyond the corner (circumscribing);
        # GEOS bevels corners sharper than the limit with a chord that can cut the true
        # offset, so polygons with such corners (or odd geometry) take the round way.
        sharp = _has_sharp_corner(polys, MITRE_LIMIT * 0.98)
        out = np.empty(len(polys), dtype=object)
        if (~sharp).any():
            out[~sharp] = shapely.buffer(polys[~sharp], distance, join_style='mitre',
                                         mitre_limit=MITRE_LIMIT)
        bad = sharp.copy()
        bad[~sharp] = ~np.all(np.isfinite(shapely.bounds(out[~sharp])), axis=1) \
            | shapely.is_empty(out[~sharp])
        if bad.any():
            out[bad] = _round_inflate(polys[bad], distance, mitre_excess)
        return out
    return _round_inflate(polys, distance, max_excess)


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


def _has_sharp_corner(polys, limit: float) -> np.ndarray:
    """Tell for each polygon whether a convex corner has a mitre ratio above ``limit``."""
    parts, part_owner = shapely.get_parts(shapely.orient_polygons(polys), return_index=True)
    ring_geoms, ring_owner = shapely.get_rings(parts, return_index=True)
    out = np.zeros(len(polys), dtype=bool)
    c, p, n, rid, _ = ring_neighbours(ring_geoms)
    if len(c) == 0:
        return out
    e1, e2 = c - p, n - c
    turn = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0],
                      e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1])
    # Interior on the left: a left turn is a convex corner; its mitre ratio is
    # 1 / cos(turn / 2).
    sharp_vertex = np.cos(0.5 * np.clip(turn, 0.0, math.pi)) < 1.0 / limit
    out[part_owner[ring_owner[rid[sharp_vertex]]]] = True
    return out


def _round_inflate(polys, distance, max_excess):
    # GEOS splits a corner of angle A into round(A / quantum) chords (quantum = pi / 2q),
    # none when A < quantum / 2, so a chord spans at most 1.5 quanta: growing by
    # distance / cos(0.75 quantum) puts every chord outside the true arc.
    ratio = 1.0 / (1.0 + max_excess / distance)
    q = int(math.ceil(3.0 * math.pi / (8.0 * math.acos(ratio))))
    q = max(1, min(q, MAX_QUAD_SEGS))
    grow = distance / math.cos(3.0 * math.pi / (8.0 * q))
    return shapely.buffer(polys, grow, quad_segs=q)


class _LRU:
    def __init__(self, size):
        self.size = size
        self.data = OrderedDict()
        self.lock = threading.Lock()

    def get_or_build(self, key, build):
        with self.lock:
            value = self.data.get(key)
            if value is not None:
                self.data.move_to_end(key)
                return value
        value = build()
        with self.lock:
            self.data[key] = value
            while len(self.data) > self.size:
                self.data.popitem(last=False)
        return value


_roadmaps = _LRU(ROADMAP_CACHE_SIZE)
# Grown pieces of a model for straight_init, keyed by id(model) (the entry holds the model,
# so the id stays unique while cached).
_blocked_cache = _LRU(8)


def clear_caches():
    """Forget every cached search free space and visibility graph (benchmarks, tests)."""
    for cache in (_roadmaps, _blocked_cache):
        with cache.lock:
            cache.data.clear()


def _prepared(geom):
    shapely.prepare(geom)
    return geom


def _roadmap(scene, inflation: float, max_excess: float) -> _Roadmap:
    wkb = tuple(wkb_keys([ob.polygon for ob in scene.obstacles]))
    key = (tuple(scene.bounds.as_list()), float(scene.robot_radius), inflation, max_excess, wkb)
    return _roadmaps.get_or_build(key, lambda: _Roadmap(scene, inflation, max_excess))


def search_margin(config) -> float:
    """Return the clearance beyond the radius that the global search keeps."""
    sm = float(getattr(config, 'safety_margin', 1e-3)) if config is not None else 1e-3
    return max(SEARCH_MARGIN_FACTOR * sm, MIN_SEARCH_MARGIN)


def _not_tangent(dx, dy, ca, cb, ax, ay, bx, by) -> np.ndarray:
    """
    Tell for each pair (u, v) whether the line u -> v is not tangent at u or at v.

    ``dx, dy``: v - u; ``ca, cb``: its crosses with u's unit neighbour directions; ``ax ..
    by``: v's unit neighbour directions. Not tangent at a node: its neighbours lie
    strictly (beyond float noise) on opposite sides of the line.
    """
    tol = TANGENT_TOLERANCE * (np.abs(dx) + np.abs(dy))
    bad = (ca * cb < 0) & (np.abs(ca) > tol) & (np.abs(cb) > tol)
    ca = dx * ay - dy * ax
    cb = dx * by - dy * bx
    bad |= (ca * cb < 0) & (np.abs(ca) > tol) & (np.abs(cb) > tol)
    return bad


def _unit(v):
    """Return the rows of ``v`` scaled to unit length (zero rows stay zero)."""
    v = np.asarray(v, dtype=float).reshape(-1, 2)
    size = np.hypot(v[:, 0], v[:, 1])
    return v / np.where(size > 0, size, 1.0)[:, None]


def search_excess(scene, config) -> float:
    """Return how far the global search's round corners may exceed the true ones."""
    return max(search_margin(config), ARC_EXCESS * float(scene.robot_radius))


def _cross(d, e):
    """Return the z components of d x e (broadcasting over rows)."""
    return d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]


def _tangent_at(rel_a, rel_b, d, size_a=None, size_b=None) -> np.ndarray:
    """
    Tell whether lines leaving nodes along ``d`` are tangent to the obstacle there.

    ``rel_a``/``rel_b`` are the ring neighbours of the nodes relative to them (``size_a``
    / ``size_b`` their lengths, computed when not given); a line through a convex corner
    is tangent when both neighbours lie on one side of it (a shortest path never enters
    an obstacle at a corner).
    """
    rel_a = np.asarray(rel_a, dtype=float)
    rel_b = np.asarray(rel_b, dtype=float)
    if size_a is None:
        size_a = np.hypot(rel_a[..., 0], rel_a[..., 1])
    if size_b is None:
        size_b = np.hypot(rel_b[..., 0], rel_b[..., 1])
    ca = _cross(d, rel_a)
    cb = _cross(d, rel_b)
    # A line along an edge (a start or goal on the inflated boundary, collinear nodes) is
    # tangent: crosses within float noise of zero count as zero.
    tol = TANGENT_TOLERANCE * np.hypot(d[..., 0], d[..., 1])
    return (ca * cb >= 0) | (np.abs(ca) <= tol * size_a) | (np.abs(cb) <= tol * size_b)


def shortest_polyline(scene, config=None, checker: Optional[CollisionChecker] = None,
                      margin: Optional[float] = None, max_excess: Optional[float] = None):
    """
    Return the shortest start -> goal polyline around the inflated obstacles, or None.

    Obstacles are grown by ``robot_radius + margin`` (``margin`` defaults to
    :func:`search_margin` of ``config``) with circumscribing polygonal arcs (at most
    ``max_excess`` too large, default ``margin``), the bounds shrunk by the same amount.
    The result is the exact optimum of the visibility graph of that free space: with
    ``margin=0`` and a point robot it is the true shortest path (``margin`` is raised to
    a few float tolerances, so zero-width passages, which the exact collision rule would
    allow along an obstacle that touches the bounds, are not used). Returns a (K, 2) array
    from start to goal, or None when no path exists. A start or goal that is free for the
    robot but closer than the margin to an obstacle is connected with legs that are
    checked exactly (``checker``) instead.
    """
    if margin is None:
        margin = search_margin(config)
    b = scene.bounds
    # A few float tolerances at least: zero-width passages (along an obstacle touching the
    # bounds, between touching obstacles) are closed rather than half open.
    floor = ZERO_WIDTH_FACTOR * 1e-9 * max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
    margin = max(float(margin), floor)
    if max_excess is None:
        max_excess = max(margin, MIN_SEARCH_MARGIN)
    r = float(scene.robot_radius)
    start = np.asarray(scene.start, dtype=float)
    goal = np.asarray(scene.goal, dtype=float)
    if checker is None:
        checker = CollisionChecker(scene)
    if not (checker.point_is_free(start) and checker.point_is_free(goal)):
        return None
    if np.array_equal(start, goal):
        return np.vstack([start, goal])
    rm = _roadmap(scene, r + margin, max_excess)
    return _astar(rm, start, goal, checker, margin)


class _Legs:
    """
    Legs between one point (the start or the goal) and the graph nodes.

    A point inside the search free space has its legs tested against it; a point closer
    than the margin to an obstacle (but free for the robot) has them checked exactly
    against the original obstacles, keeping half its own clearance (so legs never come
    closer than the point itself is). Legs are checked in small batches in the order the
    search asks for them, and remembered (for the goal, across replans: see ``memo``).
    """

    BATCH = 16

    def __init__(self, rm: _Roadmap, point, checker: CollisionChecker, margin: float,
                 memo: bool = False):
        self.rm = rm
        self.point = point
        self.inside = rm.covers_point(point)
        self.extra = margin if self.inside else \
            min(max(checker.clearance(point), 0.0) / 2.0, margin)
        self.checker = checker
        n = len(rm.nodes)
        key = (float(point[0]), float(point[1]), self.extra)
        status = rm.leg_memo.get(key) if memo else None
        if status is None:
            status = np.zeros(n, dtype=np.int8)  # 0 unknown, 1 free, 2 blocked
            if memo:
                with rm.lock:
                    rm.leg_memo[key] = status
                    while len(rm.leg_memo) > 8:
                        rm.leg_memo.pop(next(iter(rm.leg_memo)))
        self.status = status
        self.order = np.zeros(0, dtype=np.int64)
        self.cursor = 0

    def segments(self, b) -> np.ndarray:
        """Tell for each end b[i] whether the leg point -> b[i] is free."""
        a = np.broadcast_to(self.point, (len(b), 2))
        if self.inside:
            return self.rm.segments_visible(a, b)
        return self.checker.segments_clear(a, b, self.extra)

    def free(self, u: int) -> bool:
        """Tell whether the leg to node ``u`` is clear (checking a batch around it)."""
        st = self.status[u]
        if st:
            return st == 1
        batch = [u]
        order, k = self.order, self.cursor
        while k < len(order) and len(batch) < self.BATCH:
            v = order[k]
            k += 1
            if self.status[v] == 0 and v != u:
                batch.append(v)
        self.cursor = k
        batch = np.asarray(batch, dtype=np.int64)
        ok = self.segments(self.rm.nodes[batch])
        self.status[batch] = np.where(ok, 1, 2)
        return bool(ok[0])


_REGULAR, _FROM_START, _TO_GOAL, _DIRECT = 0, 1, 2, 3


def exit_point(rm: _Roadmap, point, checker: CollisionChecker, extra: float):
    """
    Return a point of the search free space that ``point`` reaches by a clear leg, or None.

    For a start or goal closer than the search margin to an obstacle (the normal case of a
    replan from a pose on the previous plan): no line from it is tangent to the inflated
    obstacle it sits in, so it is joined to the graph through this point instead. The
    nearest point of the search free space is tried first; when its leg is blocked (in a
    narrow wedge the nearest free point can lie behind the tip), the first free point
    along each of ``EXIT_RAYS`` rays, in growing radii, and the nearest one with a clear
    leg is taken. Legs are checked exactly, keeping ``extra`` beyond the radius.
    """
    if rm.free.is_empty:
        return None
    point = np.asarray(point, dtype=float)
    p = shapely.Point(float(point[0]), float(point[1]))
    q = np.asarray(shapely.get_coordinates(shapely.shortest_line(p, rm.free))[-1],
                   dtype=float)
    if not np.all(np.isfinite(q)):
        return None
    if rm.covers_point(q) and checker.segments_clear(point[None], q[None], extra)[0]:
        return q
    angles = np.arange(EXIT_RAYS) * (2.0 * math.pi / EXIT_RAYS)
    unit = np.c_[np.cos(angles), np.sin(angles)]
    x0, y0, x1, y1 = shapely.bounds(rm.free)
    size = max(x1 - x0, y1 - y0, abs(point[0] - x0), abs(point[0] - x1),
               abs(point[1] - y0), abs(point[1] - y1))
    reach = max(4.0 * float(np.hypot(*(q - point))), 4.0 * rm.inflation)
    while True:
        local = shapely.clip_by_rect(rm.free, point[0] - reach, point[1] - reach,
                                     point[0] + reach, point[1] + reach)
        rays = shapely.linestrings(np.stack(
            [np.broadcast_to(point, unit.shape), point + reach * unit], axis=1))
        cut = shapely.intersection(rays, local)
        hit = ~shapely.is_empty(cut)
        if hit.any():
            entry = shapely.get_coordinates(shapely.shortest_line(p, cut[hit])).reshape(
                -1, 2, 2)[:, 1]
            entry = entry[np.argsort(np.hypot(*(entry - point).T), kind='stable')]
            ok = checker.segments_clear(np.broadcast_to(point, entry.shape), entry, extra)
            for e in entry[ok]:
                if rm.covers_point(e):
                    return e
        if reach >= size:
            return None
        reach *= 4.0


class _End:
    """
    One way to join the start or the goal to the graph: the point itself or its exit.

    ``point`` is where the legs to the graph nodes begin, ``chain`` the fixed points
    between it and the real start or goal (ordered from the real end), ``cost`` their
    length, ``legs`` the :class:`_Legs` of ``point``.
    """

    def __init__(self, legs: '_Legs', chain, cost: float):
        self.legs = legs
        self.point = legs.point
        self.chain = chain
        self.cost = cost


def _ends(rm, point, checker, margin, memo):
    """Return the :class:`_End` options of a start or goal (its exit point as well)."""
    legs = _Legs(rm, point, checker, margin, memo=memo)
    out = [_End(legs, [point], 0.0)]
    if not legs.inside:
        q = exit_point(rm, point, checker, legs.extra)
        if q is not None:
            out.append(_End(_Legs(rm, q, checker, margin, memo=memo), [point, q],
                            float(np.hypot(*(q - point)))))
    return out


def _direct_clear(a: _End, b: _End, checker) -> bool:
    """Tell whether the line between two end points is clear (exactly where needed)."""
    if a.legs.inside and b.legs.inside:
        return bool(a.legs.rm.segments_visible(a.point[None], b.point[None])[0])
    return bool(checker.segments_clear(a.point[None], b.point[None],
                                       min(a.legs.extra, b.legs.extra))[0])


class _PairTest:
    """
    When to test all pairs of k nodes for tangency at once instead of node by node.

    One node's test costs about ``PER_CALL + PER_NODE * k`` and the table of all pairs
    about ``BASE + PER_PAIR * k**2`` (microseconds, numpy overhead included); the table is
    made once the per-node tests so far have cost as much (so at most about twice the
    cheaper way), and never for more than ``MAX_NODES`` nodes (its memory).
    """

    PER_CALL, PER_NODE, BASE, PER_PAIR = 20.0, 0.005, 20.0, 0.012
    MAX_NODES = 400

    def __init__(self, k: int):
        self.k = int(k)
        self.calls = 0
        self.table = None
        self.worth = (self.BASE + self.PER_PAIR * self.k * self.k) / (
            self.PER_CALL + self.PER_NODE * self.k) if self.k <= self.MAX_NODES else math.inf

    def rows(self, make) -> Optional[np.ndarray]:
        """Count one node's test; return the table (``make()``) once worth it, else None."""
        if self.table is None:
            self.calls += 1
            if self.calls < self.worth:
                return None
            self.table = make()
        return self.table


class _View:
    """
    The graph nodes a bounded search may use (global indices and their local copies).

    Contiguous copies of the node coordinates and unit neighbour directions, so the
    tangent test of every expansion runs over the subset only.
    """

    def __init__(self, rm: _Roadmap, index: np.ndarray):
        self.index = index
        self.x, self.y = rm._x[index], rm._y[index]
        self.ax, self.ay = rm._ax[index], rm._ay[index]
        self.bx, self.by = rm._bx[index], rm._by[index]
        self.local = {int(g): k for k, g in enumerate(index)}
        self.member = np.zeros(len(rm.nodes), dtype=bool)
        self.member[index] = True
        self.pairs = _PairTest(len(index))


def _astar(rm: _Roadmap, start, goal, checker, margin):
    """
    Search the visibility graph with A*, over nodes in a growing ellipse around start/goal.

    A node v on a path of cost c satisfies |start v| + |v goal| <= c, so a search over
    the nodes in the ellipse of bound ``ub`` that finds a path of cost <= ``ub`` has found
    the optimum of the whole graph. The bound starts just above the straight distance
    (in open fields the shortest path is barely longer, and the ellipse holds a small
    share of the nodes) and grows by ``ELLIPSE_GROWTH`` (or to the cost of the path
    found, which then suffices) until the search succeeds or the ellipse holds every
    node. See :func:`_search` for the search itself.
    """
    nodes = rm.nodes
    sources = _ends(rm, start, checker, margin, memo=False)
    targets = _ends(rm, goal, checker, margin, memo=True)
    if _direct_clear(sources[0], targets[0], checker):
        return np.vstack([start, goal])
    if sources[0].legs.inside and targets[0].legs.inside:
        # Both in the search free space (so no exit points): a path needs them in one part.
        part = rm.component_of(start)
        if part is None or part != rm.component_of(goal):
            return None
    direct = float(np.hypot(*(goal - start)))
    ellipse = np.hypot(nodes[:, 0] - start[0], nodes[:, 1] - start[1]) \
        + np.hypot(nodes[:, 0] - goal[0], nodes[:, 1] - goal[1])
    slack = ELLIPSE_SLACK * max(direct, 1e-9)
    while True:
        ub = direct + slack
        inside = ellipse <= ub
        if np.count_nonzero(inside) >= ELLIPSE_FULL * len(nodes):
            found = _search(rm, sources, targets, goal, checker, None)
            return None if found is None else found[0]
        found = _search(rm, sources, targets, goal, checker,
                        _View(rm, np.flatnonzero(inside)))
        if found is not None and found[1] <= ub:
            return found[0]
        slack *= ELLIPSE_GROWTH
        if found is not None:
            # Every node of the path found lies in the ellipse of its cost.
            slack = min(slack, found[1] - direct)


def _search(rm: _Roadmap, sources, targets, goal, checker, view: Optional[_View]):
    """
    Run A* over the graph nodes (those of ``view`` only, when given), edges checked lazily.

    Edges between nodes are checked in one vectorised call per expanded node (only those
    that are tangent at both ends, turn towards the obstacle at the expanded node and
    improve the best known cost) and remembered in the roadmap. Legs from the start and
    to the goal are checked in small batches, only when the search reaches them in cost
    order (see :class:`_Legs`). A start or goal inside the search margin of an obstacle
    is joined both directly (exact legs) and through its exit point (see
    :func:`exit_point`): the search has several sources and targets and returns the
    shortest way through any of them. Returns ``(path, cost)`` or None.
    """
    nodes, rel_a, rel_b = rm.nodes, rm.rel_a, rm.rel_b
    n = len(nodes)

    def chain_of(s, t, mid):
        pts = sources[s].chain + mid + targets[t].chain[::-1]
        return np.asarray(pts, dtype=float)

    heap = []
    for s, src in enumerate(sources):
        for t, tgt in enumerate(targets):
            if s or t:
                cost = src.cost + tgt.cost + float(np.hypot(*(src.point - tgt.point)))
                heap.append((cost, -1, _DIRECT, cost, s, t))
    h = np.hypot(nodes[:, 0] - goal[0], nodes[:, 1] - goal[1])
    to_goal = [_tangent_at(rel_a, rel_b, tgt.point - nodes, rm.size_a, rm.size_b)
               for tgt in targets]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    origin = np.zeros(n, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    for s, src in enumerate(sources):
        ok = _tangent_at(rel_a, rel_b, src.point - nodes, rm.size_a, rm.size_b)
        if view is not None:
            ok &= view.member
        cand = np.flatnonzero(ok)
        d0 = src.cost + np.hypot(nodes[cand, 0] - src.point[0], nodes[cand, 1] - src.point[1])
        heap.extend((float(d + h[k]), int(k), _FROM_START, float(d), s, 0)
                    for k, d in zip(cand, d0))
        src.legs.order = cand[np.argsort(d0 + h[cand], kind='stable')]
        src.legs.cursor = 0
    heapq.heapify(heap)
    vis = rm.vis
    xs, ys, hs = rm._x.tolist(), rm._y.tolist(), h.tolist()
    rax, ray = rel_a[:, 0].tolist(), rel_a[:, 1].tolist()
    rbx, rby = rel_b[:, 0].tolist(), rel_b[:, 1].tolist()
    tgt_xy = [(float(tgt.point[0]), float(tgt.point[1])) for tgt in targets]
    while heap:
        f, u, kind, gu, s, t = heapq.heappop(heap)
        if kind == _DIRECT:
            if _direct_clear(sources[s], targets[t], checker):
                return chain_of(s, t, []), f
            continue
        if kind == _TO_GOAL:
            if targets[t].legs.free(u):
                mid = []
                while u >= 0:
                    mid.append(nodes[u])
                    u = parent[u]
                return chain_of(s, t, mid[::-1]), f
            continue
        if closed[u] or gu > g[u]:
            continue
        if kind == _FROM_START:
            if not sources[s].legs.free(u):
                continue
            g[u], parent[u], origin[u] = gu, -2, s
        closed[u] = True
        # Scalars as Python floats: numpy on 2-vectors costs more than the arithmetic.
        hx, hy = xs[u], ys[u]
        if parent[u] == -2:
            p = sources[origin[u]].point
            ix, iy = hx - float(p[0]), hy - float(p[1])
        else:
            ix, iy = hx - xs[parent[u]], hy - ys[parent[u]]
        side = ix * (ray[u] + rby[u]) - iy * (rax[u] + rbx[u])
        for t, tgt in enumerate(targets):
            if to_goal[t][u]:
                tx, ty = tgt_xy[t][0] - hx, tgt_xy[t][1] - hy
                if (ix * ty - iy * tx) * side >= 0:
                    gt = gu + math.hypot(tx, ty)
                    heapq.heappush(heap, (gt + tgt.cost, u, _TO_GOAL, gu, origin[u], t))
        idx = rm.tangent_candidates(u, view)
        idx = idx[~closed[idx]]
        dx = rm._x[idx] - hx
        dy = rm._y[idx] - hy
        keep = (ix * dy - iy * dx) * side >= 0
        idx, dx, dy = idx[keep], dx[keep], dy[keep]
        if idx.size == 0:
            continue
        newg = gu + np.hypot(dx, dy)
        better = newg < g[idx]
        idx, newg = idx[better], newg[better]
        if idx.size == 0:
            continue
        with rm.lock:
            unknown = idx[vis[u, idx] == 0]
            if unknown.size:
                ok = rm.node_edges_visible(u, unknown)
                vals = np.where(ok, 1, 2).astype(np.int8)
                vis[u, unknown] = vals
                vis[unknown, u] = vals
            visible = vis[u, idx] == 1
        idx, newg = idx[visible], newg[visible]
        g[idx] = newg
        parent[idx] = u
        origin[idx] = origin[u]
        for k, gk in zip(idx.tolist(), newg.tolist()):
            heapq.heappush(heap, (gk + hs[k], k, _REGULAR, gk, 0, 0))
    return None


def resample_keep_corners(polyline, n: int, exact: bool = False) -> np.ndarray:
    """
    Resample a polyline to ``n`` interior points, keeping every corner as a waypoint.

    Returns an (m + 2, 2) array from the first to the last vertex of ``polyline``. The
    corners (interior vertices) are always kept and the remaining ``n - corners`` points
    are spread over the legs in proportion to their lengths, evenly within each leg, so
    m = n; when the polyline has more corners than ``n``, all of them are kept and the
    result has more than ``n`` interior points (m = corners). Collinear vertices (within
    ``COLLINEAR_TOLERANCE``) are not corners. With ``exact`` the result
    always has m = n: surplus corners with the smallest turning angles are dropped first
    (the polyline then changes, so check it again). Repeated vertices are merged; a
    zero-length polyline gives ``n`` copies of its point.
    """
    pts = np.asarray(polyline, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        raise ValueError('polyline: needs at least one point')
    if n < 0:
        raise ValueError(f'n: must be >= 0, got {n}')
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) == 1:
        return np.repeat(pts, n + 2, axis=0)
    if len(pts) > 2:
        # Collinear vertices (the evenly spread points of a previous path) are no corners.
        e = np.diff(pts, axis=0)
        cross = np.abs(e[:-1, 0] * e[1:, 1] - e[:-1, 1] * e[1:, 0])
        dot = np.sum(e[:-1] * e[1:], axis=1)
        size = np.hypot(*e[:-1].T) * np.hypot(*e[1:].T)
        straight = (cross <= COLLINEAR_TOLERANCE * size) & (dot > 0)
        if straight.any():
            pts = pts[np.r_[True, ~straight, True]]
    if exact and len(pts) - 2 > n:
        e = np.diff(pts, axis=0)
        turn = np.abs(np.arctan2(e[:-1, 0] * e[1:, 1] - e[:-1, 1] * e[1:, 0],
                                 np.sum(e[:-1] * e[1:], axis=1)))
        keep = np.ones(len(pts), dtype=bool)
        keep[1 + np.argsort(turn, kind='stable')[:len(pts) - 2 - n]] = False
        pts = pts[keep]
    legs = np.hypot(*np.diff(pts, axis=0).T)
    corners = len(pts) - 2
    extra = max(n - corners, 0)
    # Largest-remainder allocation of the extra points over the legs.
    share = legs / legs.sum() * extra
    alloc = np.floor(share).astype(int)
    rest = extra - alloc.sum()
    if rest > 0:
        order = np.argsort(-(share - alloc), kind='stable')
        alloc[order[:rest]] += 1
    out = [pts[:1]]
    for k in range(len(legs)):
        m = alloc[k]
        if m:
            t = (np.arange(1, m + 1) / (m + 1))[:, None]
            out.append(pts[k] + t * (pts[k + 1] - pts[k]))
        out.append(pts[k + 1:k + 2])
    return np.vstack(out)


def global_init(scene, num_waypoints: int, config=None,
                checker: Optional[CollisionChecker] = None) -> Optional[np.ndarray]:
    """
    Return the global initial path (start, interior points, goal), or None.

    None means no path exists at the search inflation (start and goal lie in different
    free components, or the start or goal is not free). The result has
    ``num_waypoints + 2`` rows unless the shortest polyline has more corners than
    ``num_waypoints`` and dropping them (flattest first, see :func:`reduce_corners`) would
    collide: then the corners that must stay are kept and the path is longer (see
    :func:`resample_keep_corners`). Its segments keep ``robot_radius + search_margin``
    from every obstacle, except legs to a start or goal that is itself closer than that
    (those are checked exactly, as are the segments that replace dropped corners).
    """
    if checker is None:
        checker = CollisionChecker(scene)
    poly = shortest_polyline(scene, config, checker, max_excess=search_excess(scene, config))
    if poly is None:
        return None
    return resample_keep_corners(reduce_corners(poly, num_waypoints, checker), num_waypoints)


def reduce_corners(polyline, n: int, checker: CollisionChecker) -> np.ndarray:
    """
    Drop corners of ``polyline``, flattest first, while it has more than ``n`` of them.

    A corner is dropped only when the segment that replaces it is collision-free
    (``checker``), so the result stays free if the input is; it has more than ``n``
    corners only when no remaining corner can go.
    """
    pts = np.asarray(polyline, dtype=float).reshape(-1, 2)
    while len(pts) - 2 > n:
        e = np.diff(pts, axis=0)
        turn = np.abs(np.arctan2(e[:-1, 0] * e[1:, 1] - e[:-1, 1] * e[1:, 0],
                                 np.sum(e[:-1] * e[1:], axis=1)))
        order = np.argsort(turn, kind='stable') + 1
        # The new segment joins two points inside the (convex) bounds: only the
        # obstacles can block it.
        ok = np.flatnonzero(checker.segments_clear(pts[order - 1], pts[order + 1]))
        if ok.size == 0:
            break
        pts = np.delete(pts, int(order[ok[0]]), axis=0)
    return pts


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
    start = np.asarray(scene.start, dtype=float)
    goal = np.asarray(scene.goal, dtype=float)
    n = int(num_waypoints)
    t = (np.arange(1, n + 1) / (n + 1))[:, None]
    path = np.vstack([start, start + t * (goal - start), goal])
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
