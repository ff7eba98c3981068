"""
The baselines a user would reach for, each behind one small interface.

* :class:`SeedCvxpy`: the seed paper's method as written (section III-V), in cvxpy with
  Clarabel: the objective ``a * sum ||x_i - x_{i-1}|| + b * ||x - ref||`` (norms, not
  squares), the seed's circles, one tangent half-plane per (point, circle), straight
  initialisation with points moved vertically out of the circles, and the stop rule of
  :mod:`cfs_planner.core.planner` (relative decrease of the optimal value below the tolerance).
* :class:`Slsqp`: scipy's SLSQP on the original non-convex problem: minimise the path
  length subject to a signed-distance constraint per (segment, obstacle).
* :class:`ExactVisibility`: the exact Euclidean shortest path among the polygons
  (extremitypathfinder's visibility graph), the lower bound on length.

Every method returns a :class:`MethodResult`; the runner judges its path with the same
exact check as the planner's. A method whose package is missing reports itself unavailable
(:meth:`Method.availability`) instead of failing.
"""
from dataclasses import dataclass, field
import importlib
import math
import time
from typing import Optional, Tuple

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.decomposition import convex_decomposition
import numpy as np
import scipy.sparse
import shapely
from shapely.geometry import Point, Polygon

# Added to the robot radius when growing obstacles: float noise of paths that run along
# the grown boundary (the exact check allows 1e-9).
GROW_NOISE = 1e-7


@dataclass
class MethodResult:
    """
    What one run of one method produced.

    ``claimed`` is the method's own word that it found a path (it may still collide);
    ``path`` is (M, 2) with start and goal, or None; ``status`` is the method's own status.
    """

    claimed: bool
    path: Optional[np.ndarray]
    status: str
    iterations: int = 0
    timed_out: bool = False
    extra: dict = field(default_factory=dict)


class TimeCap(Exception):
    """Raised inside a baseline when its per-scene time cap has run out."""


class Method:
    """A planning method under test."""

    name = 'method'
    label = 'method'
    requires: Tuple[str, ...] = ()
    time_cap: Optional[float] = None     # seconds per run; None: no cap
    repeats: Optional[int] = None        # None: the runner's default

    def availability(self) -> Tuple[bool, str]:
        """Return (True, '') when every required package imports, else (False, why)."""
        for module in self.requires:
            try:
                importlib.import_module(module)
            except Exception as exc:  # noqa: BLE001 - any import failure means unavailable
                return False, f'{module} is not installed ({type(exc).__name__}: {exc})'
        return True, ''

    def run(self, scene) -> MethodResult:
        """Plan on one scene."""
        raise NotImplementedError


def straight_points(scene, n: int) -> np.ndarray:
    """Start, ``n`` evenly spaced interior points, goal: (n + 2, 2)."""
    t = np.linspace(0.0, 1.0, n + 2)[:, None]
    return (1.0 - t) * np.asarray(scene.start) + t * np.asarray(scene.goal)


def inner_box(scene) -> Tuple[float, float, float, float]:
    """Return the bounds shrunk by the robot radius (where the robot centre may be)."""
    b, r = scene.bounds, scene.robot_radius
    return b.min_x + r, b.min_y + r, b.max_x - r, b.max_y - r


# --- the seed's method in cvxpy ---------------------------------------------------------

class SeedCvxpy(Method):
    """The seed paper's method as written, in cvxpy (Clarabel)."""

    name = 'seed_cvxpy'
    label = 'seed method in cvxpy (Clarabel)'
    requires = ('cvxpy', 'clarabel')

    def __init__(self, config: Optional[PlannerConfig] = None, time_cap: float = 20.0):
        self.config = (config or PlannerConfig(obstacle_model='circle',
                                               initialization='straight',
                                               objective='squared')).validate()
        self.time_cap = time_cap

    def circles(self, scene):
        """Return the seed's circles, centres (M, 2) and radii (M,), from the circle model."""
        from cfs_planner.core.obstacles.model import build_obstacle_model
        config = self.config
        if config.obstacle_model != 'circle':
            config = PlannerConfig(**{**config.__dict__, 'obstacle_model': 'circle'})
        model = build_obstacle_model(scene, config)
        return (np.asarray(model.vertices[:, 0, :], dtype=float).reshape(-1, 2),
                np.asarray(model.radii, dtype=float).reshape(-1))

    @staticmethod
    def seed_init(scene, n, centres, radii, clearance) -> np.ndarray:
        """Initialise as the seed does: a straight line, points moved vertically out of circles."""
        path = straight_points(scene, n)
        lo_x, lo_y, hi_x, hi_y = inner_box(scene)
        for i in range(1, n + 1):
            x, y = path[i]
            best = None
            for direction in (1.0, -1.0):
                yy = y
                for _ in range(10000):
                    d = np.hypot(centres[:, 0] - x, centres[:, 1] - yy) if len(radii) else []
                    inside = np.flatnonzero(d < radii + clearance) if len(radii) else []
                    if len(inside) == 0:
                        break
                    # jump to the far side of the highest (lowest) circle that holds the point
                    k = inside
                    dx = np.minimum(np.abs(centres[k, 0] - x), radii[k] + clearance)
                    half = np.sqrt(np.maximum((radii[k] + clearance) ** 2 - dx ** 2, 0.0))
                    yy = (np.max(centres[k, 1] + half) + 1e-9 if direction > 0
                          else np.min(centres[k, 1] - half) - 1e-9)
                if lo_y <= yy <= hi_y and (best is None or abs(yy - y) < abs(best - y)):
                    best = yy
            if best is not None:
                path[i, 1] = best
        path[:, 0] = np.clip(path[:, 0], lo_x, hi_x)
        return path

    def run(self, scene) -> MethodResult:
        """Iterate the seed's convex problem until its optimal value stops decreasing."""
        import cvxpy as cp
        t0 = time.perf_counter()
        cfg = self.config
        n = cfg.num_waypoints
        a, b = cfg.weight_length, cfg.weight_reference
        clearance = scene.robot_radius + cfg.safety_margin
        centres, radii = self.circles(scene)
        m = len(radii)
        ref = self.seed_init(scene, n, centres, radii, clearance)
        lo_x, lo_y, hi_x, hi_y = inner_box(scene)
        start = np.asarray(scene.start, dtype=float)
        goal = np.asarray(scene.goal, dtype=float)

        x = cp.Variable((n, 2))
        flat = cp.vec(x, order='C')          # [x_1, y_1, x_2, y_2, ...]
        full = cp.vstack([start[None, :], x, goal[None, :]])
        length = a * cp.sum(cp.norm(full[1:] - full[:-1], 2, axis=1))
        box = [x[:, 0] >= lo_x, x[:, 0] <= hi_x, x[:, 1] >= lo_y, x[:, 1] <= hi_y]
        rows = np.repeat(np.arange(n * m), 2)
        cols = (2 * np.repeat(np.arange(n), m)[:, None] + np.arange(2)[None, :]).reshape(-1)

        def tangents(points):
            """One tangent half-plane per (point, circle): n_ij . x_i >= n_ij . c_j + R_j."""
            diff = points[:, None, :] - centres[None, :, :]          # (n, m, 2)
            dist = np.linalg.norm(diff, axis=2)
            degenerate = dist < 1e-12
            diff[degenerate] = (0.0, 1.0)                            # the seed's vertical move
            dist[degenerate] = 1.0
            unit = diff / dist[:, :, None]
            off = np.einsum('nmk,mk->nm', unit, centres) + radii[None, :] + clearance
            matrix = scipy.sparse.csr_matrix((unit.reshape(-1), (rows, cols)),
                                             shape=(n * m, 2 * n))
            return matrix, off.reshape(-1)

        prev = None
        path = None
        status = 'not started'
        iterations = 0
        converged = False
        timed_out = False
        while iterations < cfg.max_iterations:
            left = self.time_cap - (time.perf_counter() - t0) if self.time_cap else None
            if left is not None and left <= 0:
                timed_out = True
                status = f'time cap {self.time_cap:g} s'
                break
            # the seed's problem, built afresh from the reference as CVX would be
            objective = length + b * cp.norm(flat - ref[1:-1].reshape(-1), 2)
            constraints = list(box)
            if m:
                matrix, off = tangents(ref[1:-1])
                constraints.append(matrix @ flat >= off)
            problem = cp.Problem(cp.Minimize(objective), constraints)
            opts = {'time_limit': max(left, 0.01)} if left is not None else {}
            try:
                problem.solve(solver=cp.CLARABEL, **opts)
            except cp.error.SolverError as exc:
                status = f'solver error: {exc}'
                break
            iterations += 1
            status = str(problem.status)
            if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
                path = None
                timed_out = status == 'user_limit'     # Clarabel's time limit (the cap)
                if timed_out:
                    status = f'time cap {self.time_cap:g} s (inside the solver)'
                break
            value = float(problem.value)
            ref = np.vstack([start[None, :], x.value, goal[None, :]])
            path = ref
            if prev is not None and prev - value <= cfg.tolerance * abs(prev):
                converged = True
                break
            prev = value
        claimed = path is not None and not timed_out
        return MethodResult(claimed=claimed, path=path if claimed else None, status=status,
                            iterations=iterations, timed_out=timed_out,
                            extra={'converged': converged, 'circles': m})


# --- SLSQP on the original problem ------------------------------------------------------

def grown_pieces(polygon, radius: float, sides: int = 32) -> list:
    """
    Return convex polygons, (k, 2) CCW arrays, that cover ``polygon`` grown by ``radius``.

    Each convex piece is grown by the regular ``sides``-gon whose inradius is the radius
    (plus a float-noise allowance): the hull of the piece's vertices plus that polygon
    circumscribes the exact rounded piece, so a path that stays out of it keeps the radius.
    (Shapely's buffer simplifies its input by a fraction of the distance first, so its
    arcs may cut slightly into the exact offset; this construction does not.)
    """
    pieces = convex_decomposition(polygon)
    if radius <= 0:
        return [np.asarray(p, dtype=float) for p in pieces]
    big = (radius + GROW_NOISE) / math.cos(math.pi / sides)
    angles = 2 * math.pi * np.arange(sides) / sides
    ngon = big * np.c_[np.cos(angles), np.sin(angles)]
    out = []
    for p in pieces:
        pts = (np.asarray(p)[:, None, :] + ngon[None, :, :]).reshape(-1, 2)
        hull = shapely.MultiPoint(pts).convex_hull
        out.append(np.asarray(shapely.orient_polygons(hull).exterior.coords)[:-1])
    return out


def padded_pieces(scene, sides: int = 16):
    """
    Return the convex pieces of every obstacle, grown by the robot radius, as padded arrays.

    Pieces come from :func:`grown_pieces` (circumscribing the exact rounded pieces for a
    disc robot). Returns vertices (P, V, 2) CCW padded by repeating the last vertex, the
    valid-edge mask (P, V), outward unit edge normals (P, V, 2), their offsets (P, V) and
    the owner index (P,).
    """
    r = float(scene.robot_radius)
    pieces, owner = [], []
    for k, ob in enumerate(scene.obstacles):
        for piece in grown_pieces(ob.polygon, r, sides):
            pieces.append(np.asarray(piece, dtype=float))
            owner.append(k)
    if not pieces:
        z = np.zeros((0, 1, 2))
        return z, np.zeros((0, 1), bool), z, np.zeros((0, 1)), np.zeros(0, int)
    vmax = max(len(p) for p in pieces)
    verts = np.empty((len(pieces), vmax, 2))
    mask = np.zeros((len(pieces), vmax), bool)
    for i, p in enumerate(pieces):
        verts[i, :len(p)] = p
        verts[i, len(p):] = p[-1]
        mask[i, :len(p)] = True
    nxt = np.concatenate([verts[:, 1:], verts[:, :1]], axis=1)
    for i, p in enumerate(pieces):   # the closing edge of a padded piece starts at its last
        nxt[i, len(p) - 1] = p[0]
    edge = nxt - verts
    length = np.linalg.norm(edge, axis=2)
    mask &= length > 1e-12
    safe = np.where(length > 1e-12, length, 1.0)
    normals = np.stack([edge[..., 1], -edge[..., 0]], axis=2) / safe[..., None]  # CCW: right
    offsets = np.einsum('pvk,pvk->pv', normals, verts)
    return verts, mask, normals, offsets, np.asarray(owner)


def segment_gaps(a, b, verts, mask, normals, offsets, owner, num_obstacles, want_jac=False):
    """
    Separating-axis gap of every segment to every obstacle (min over its pieces).

    The gap of a segment and a convex piece is the largest separation over the candidate
    axes (the piece's edge normals and the segment's normal): positive exactly when they
    are disjoint, never more than their distance, and minus the penetration depth when they
    overlap. Returns gaps (S, O) and, if asked, d gap / d a and d gap / d b, each (S, O, 2).
    """
    s_count = a.shape[0]
    # piece edge axes: min over the segment's endpoints of n.p - offset
    na = np.einsum('pvk,sk->spv', normals, a)
    nb = np.einsum('pvk,sk->spv', normals, b)
    use_a = na <= nb
    edge_gap = np.where(use_a, na, nb) - offsets[None]
    edge_gap = np.where(mask[None], edge_gap, -np.inf)                 # (S, P, V)
    j_edge = np.argmax(edge_gap, axis=2)                               # (S, P)
    g_edge = np.take_along_axis(edge_gap, j_edge[..., None], 2)[..., 0]
    # segment normal axis, both signs
    d = b - a
    length = np.linalg.norm(d, axis=1)
    ok = length > 1e-12
    u = np.where(ok[:, None], d / np.where(ok, length, 1.0)[:, None], np.array([1.0, 0.0]))
    nrm = np.stack([-u[:, 1], u[:, 0]], axis=1)                       # (S, 2)
    proj = np.einsum('pvk,sk->spv', verts, nrm)                        # (S, P, V)
    na_s = np.einsum('sk,sk->s', nrm, a)[:, None]
    j_max = np.argmax(proj, axis=2)
    j_min = np.argmin(proj, axis=2)
    g_pos = na_s - np.take_along_axis(proj, j_max[..., None], 2)[..., 0]
    g_neg = np.take_along_axis(proj, j_min[..., None], 2)[..., 0] - na_s
    if not ok.all():
        g_pos[~ok] = -np.inf
        g_neg[~ok] = -np.inf
    stacked = np.stack([g_edge, g_pos, g_neg], axis=2)                 # (S, P, 3)
    which = np.argmax(stacked, axis=2)
    gap_piece = np.take_along_axis(stacked, which[..., None], 2)[..., 0]
    # per obstacle: min over its pieces
    gaps = np.full((s_count, num_obstacles), np.inf)
    np.minimum.at(gaps, (slice(None), owner), gap_piece)
    if not want_jac:
        return gaps
    # the piece that attains the min for each (segment, obstacle)
    p_count = gap_piece.shape[1]
    attains = gap_piece == gaps[:, owner]                              # (S, P)
    candidates = np.where(attains, np.arange(p_count)[None, :], p_count)
    best_piece = np.full((s_count, num_obstacles), p_count)
    np.minimum.at(best_piece, (slice(None), owner), candidates)
    s_idx = np.arange(s_count)[:, None]
    kind = which[s_idx, best_piece]                                    # (S, O)
    ga = np.zeros((s_count, num_obstacles, 2))
    gb = np.zeros((s_count, num_obstacles, 2))
    # edge axis: gradient n on the endpoint that attains the min
    je = j_edge[s_idx, best_piece]
    n_edge = normals[best_piece, je]                                   # (S, O, 2)
    on_a = use_a[s_idx, best_piece, je]
    sel = kind == 0
    ga[sel & on_a] = n_edge[sel & on_a]
    gb[sel & ~on_a] = n_edge[sel & ~on_a]
    # segment axis: f = s * nrm . (a - v*), nrm = R (b - a) / |b - a|
    for sign, code, jv in ((1.0, 1, j_max), (-1.0, 2, j_min)):
        sel = kind == code
        if not sel.any():
            continue
        si, oi = np.nonzero(sel)
        pk = best_piece[si, oi]
        v = verts[pk, jv[si, pk]]
        w = a[si] - v                                                  # (K, 2)
        uu, nn, ll = u[si], nrm[si], length[si]
        # d nrm / d b = R (I - u u^T) / L and d nrm / d a = -d nrm / d b, with R the
        # quarter turn (R^T = -R), so (d nrm / d b)^T w = -(I - u u^T) R w / L
        rw = np.stack([-w[:, 1], w[:, 0]], axis=1)
        db = -(rw - uu * np.einsum('kj,kj->k', uu, rw)[:, None]) / ll[:, None]
        da = nn - db
        ga[si, oi] = sign * da
        gb[si, oi] = sign * db
    return gaps, ga, gb


class Slsqp(Method):
    """SLSQP on the original non-convex problem: length subject to obstacle distances."""

    name = 'slsqp'
    label = 'SLSQP (scipy) on the non-convex problem'
    requires = ('scipy',)

    def __init__(self, num_waypoints: int = 50, max_iterations: int = 200,
                 time_cap: float = 20.0, margin: float = 1e-3):
        self.n = num_waypoints
        self.max_iterations = max_iterations
        self.time_cap = time_cap
        self.margin = margin

    def run(self, scene) -> MethodResult:
        """Minimise the path length from the straight line; constraints per (segment, obstacle)."""
        from scipy.optimize import minimize
        t0 = time.perf_counter()
        n = self.n
        start = np.asarray(scene.start, dtype=float)
        goal = np.asarray(scene.goal, dtype=float)
        verts, mask, normals, offsets, owner = padded_pieces(scene)
        num_obstacles = len(scene.obstacles)
        lo_x, lo_y, hi_x, hi_y = inner_box(scene)
        x0 = straight_points(scene, n)[1:-1]
        eps2 = 1e-12
        evaluations = [0]

        def check_time():
            if self.time_cap and time.perf_counter() - t0 > self.time_cap:
                raise TimeCap()

        def full(z):
            return np.vstack([start[None, :], z.reshape(n, 2), goal[None, :]])

        def length(z):
            check_time()
            evaluations[0] += 1
            p = full(z)
            return float(np.sum(np.sqrt(np.sum(np.diff(p, axis=0) ** 2, axis=1) + eps2)))

        def length_grad(z):
            p = full(z)
            d = np.diff(p, axis=0)
            unit = d / np.sqrt(np.sum(d ** 2, axis=1) + eps2)[:, None]
            return (unit[:-1] - unit[1:]).reshape(-1)

        def cons(z):
            check_time()
            p = full(z)
            return (segment_gaps(p[:-1], p[1:], verts, mask, normals, offsets, owner,
                                 num_obstacles) - self.margin).reshape(-1)

        def cons_jac(z):
            p = full(z)
            _, ga, gb = segment_gaps(p[:-1], p[1:], verts, mask, normals, offsets, owner,
                                     num_obstacles, want_jac=True)
            s_count = n + 1
            jac = np.zeros((s_count, num_obstacles, n, 2))
            idx = np.arange(s_count)
            # segment s runs from point s to point s + 1; interior point i is variable i - 1
            a_var = idx - 1          # variable of the segment's first point (-1: start)
            b_var = idx              # variable of its second point (n: goal)
            has_a = a_var >= 0
            has_b = b_var < n
            jac[idx[has_a], :, a_var[has_a], :] += ga[has_a]
            jac[idx[has_b], :, b_var[has_b], :] += gb[has_b]
            return jac.reshape(s_count * num_obstacles, 2 * n)

        constraints = []
        if num_obstacles:
            constraints = [{'type': 'ineq', 'fun': cons, 'jac': cons_jac}]
        bounds = [(lo_x, hi_x), (lo_y, hi_y)] * n
        try:
            res = minimize(length, x0.reshape(-1), jac=length_grad, method='SLSQP',
                           bounds=bounds, constraints=constraints,
                           options={'maxiter': self.max_iterations, 'ftol': 1e-6})
        except TimeCap:
            return MethodResult(claimed=False, path=None,
                                status=f'time cap {self.time_cap:g} s', timed_out=True,
                                extra={'evaluations': evaluations[0]})
        path = full(res.x)
        return MethodResult(claimed=bool(res.success), path=path if res.success else None,
                            status=str(res.message), iterations=int(res.nit),
                            extra={'evaluations': evaluations[0],
                                   'final_iterate': path.tolist()})


# --- the exact shortest path ------------------------------------------------------------

def circumscribed_free_space(scene, sides: int = 32):
    """
    Return the free space, each disc-grown obstacle replaced by a circumscribing polygon.

    For radius 0 this is exact. For a disc robot the grown pieces (:func:`grown_pieces`)
    have edges tangent to the exact rounded obstacle, so a path around them is safe and
    at most a factor ``1 / cos(pi / sides)`` (0.5 % of the radius per corner at 32) longer
    than optimal.
    """
    box = shapely.box(*inner_box(scene))
    if not scene.obstacles:
        return box
    r = float(scene.robot_radius)
    polys = [Polygon(p) for ob in scene.obstacles for p in grown_pieces(ob.polygon, r, sides)]
    return box.difference(shapely.union_all(polys))


class ExactVisibility(Method):
    """The exact Euclidean shortest path: extremitypathfinder's visibility graph."""

    name = 'exact_vg'
    label = 'exact visibility graph (extremitypathfinder)'
    requires = ('extremitypathfinder',)

    def __init__(self, max_vertices: Optional[int] = 1500, sides: int = 32):
        self.max_vertices = max_vertices
        self.sides = sides

    def run(self, scene) -> MethodResult:
        """Build the free space, store and prepare the map, query start -> goal (all timed)."""
        t0 = time.perf_counter()
        checker = CollisionChecker(scene)
        for what, p in (('start', scene.start), ('goal', scene.goal)):
            problem = checker.point_collision(p)
            if problem:
                return MethodResult(False, None, f'{what} not free: {problem}')
        free = circumscribed_free_space(scene, self.sides)
        part = None
        for g in getattr(free, 'geoms', [free]):
            if isinstance(g, Polygon) and g.covers(Point(scene.start)):
                part = g
                break
        if part is None or not part.covers(Point(scene.goal)):
            return MethodResult(False, None, 'no path: start and goal are not connected',
                                extra={'geometry_s': time.perf_counter() - t0})
        # the library wants no repeated or collinear vertices: simplify by 0 drops them
        part = shapely.orient_polygons(shapely.simplify(part, 0.0))
        vertices = _vertex_count(part)
        t1 = time.perf_counter()
        if self.max_vertices and vertices > self.max_vertices:
            return MethodResult(False, None, f'skipped: {vertices} vertices exceed the cap of '
                                f'{self.max_vertices} (its preparation grows about as n^1.9)',
                                timed_out=True, extra={'geometry_s': t1 - t0,
                                                       'vertices': vertices, 'skipped': True})
        retried = None
        try:
            env, t2, path, length = _store_and_query(part, scene)
        except Exception as exc:  # noqa: BLE001 - a library failure is a result, not a crash
            # Touching obstacles leave pinch points and zero-width slits that the library's
            # visibility test cannot handle: retry once on the free space shrunk by a hair.
            shrunk = _component(part.buffer(-SHRINK, join_style='mitre'), scene)
            if shrunk is None:
                return MethodResult(False, None, f'library error: {type(exc).__name__}: {exc}',
                                    extra={'geometry_s': t1 - t0, 'vertices': vertices})
            retried = f'{type(exc).__name__}: {exc}'
            try:
                env, t2, path, length = _store_and_query(shrunk, scene)
            except Exception as exc2:  # noqa: BLE001
                return MethodResult(False, None,
                                    f'library error: {type(exc2).__name__}: {exc2} (after '
                                    f'retrying on the free space shrunk by {SHRINK:g})',
                                    extra={'geometry_s': t1 - t0, 'vertices': vertices})
        t3 = time.perf_counter()
        extra = {'geometry_s': t1 - t0, 'prepare_s': t2 - t1, 'query_s': t3 - t2,
                 'vertices': vertices}
        if retried:
            extra['retried_after'] = retried
        if not path or length is None:
            return MethodResult(False, None, 'no path found', extra=extra)
        extra['length'] = float(length)
        return MethodResult(True, np.asarray(path, dtype=float), 'ok', extra=extra)


# Shrink of the free space for the library's second try on degenerate (touching) geometry.
SHRINK = 1e-7


def _vertex_count(polygon) -> int:
    return int(len(polygon.exterior.coords) - 1
               + sum(len(h.coords) - 1 for h in polygon.interiors))


def _component(geometry, scene) -> Optional[Polygon]:
    """Return the polygon of ``geometry`` that holds start and goal (within 1e-6), or None."""
    start, goal = Point(scene.start), Point(scene.goal)
    for g in getattr(geometry, 'geoms', [geometry]):
        if (isinstance(g, Polygon) and g.distance(start) <= 1e-6
                and g.distance(goal) <= 1e-6):
            return shapely.orient_polygons(shapely.simplify(g, 0.0))
    return None


def _store_and_query(part, scene):
    from extremitypathfinder import PolygonEnvironment
    boundary = np.asarray(part.exterior.coords)[:-1]
    holes = [np.asarray(h.coords)[:-1] for h in part.interiors]
    env = PolygonEnvironment()
    env.store(boundary, holes, validate=False)      # store() also prepares the graph
    t2 = time.perf_counter()
    path, length = env.find_shortest_path(scene.start, scene.goal, verify=False)
    return env, t2, path, length
