"""
scipy's SLSQP on the original non-convex problem.

Minimise the path length subject to one signed-distance constraint per (segment,
obstacle): the separating-axis distance to the obstacle's convex pieces, grown by the
radius, with an analytic Jacobian.
"""
import math
import time

from cfs_planner.benchmark.baselines import (GROW_NOISE, inner_box, Method, MethodResult,
                                             straight_points, TimeCap)
from cfs_planner.core.geometry.decomposition import convex_decomposition
import numpy as np
import shapely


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
