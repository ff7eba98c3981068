"""
Convex feasible sets of a reference path: one half-plane per (segment, nearby piece).

A piece is a convex polygon plus a disc of radius ``radii[p]`` (see
:class:`cfs_planner.obstacle_model.ObstacleModel`). For a segment ``[a, b]`` of the reference
path and a piece within reach we take a unit normal ``n`` and the offset
``h = max_v n.v + radii[p] + inflation`` (the support of the piece inflated by the robot
radius and the safety margin). Constraining BOTH endpoints of the new segment to
``n.x >= h`` keeps the whole new segment (a convex combination of its ends) out of the
inflated piece.

``n`` is the direction between the closest points of segment and piece when they are
disjoint (the half-plane that the reference satisfies with the most room), and the axis of
minimum penetration (separating-axis test over the piece's edge normals and the segment's
normal) when the segment touches or enters the piece, so an infeasible reference is pushed
out the shortest way.

Everything is vectorised over (segment, piece) pairs with numpy: in a Python CFS loop,
building constraints would otherwise cost more than solving them.
"""
from dataclasses import dataclass

import numpy as np

# Below this distance (relative to the scene scale) the closest-point normal is unreliable
# and the separating-axis normal is used instead.
_TOUCH = 1e-9


@dataclass(frozen=True)
class HalfPlanes:
    """
    Half-planes ``normal . x >= offset`` for both endpoints of segment ``segment``.

    Segment ``s`` joins path points ``s`` and ``s + 1``. Arrays have one entry per
    constraint, sorted by segment. ``distance`` is the reference segment's distance to the
    piece core (polygon without its disc; 0 when they intersect), ``penetrating`` marks
    pairs where the normal came from the separating-axis test.
    """

    segment: np.ndarray      # (K,) int
    piece: np.ndarray        # (K,) int
    normal: np.ndarray       # (K, 2) unit
    offset: np.ndarray       # (K,)
    distance: np.ndarray     # (K,)
    penetrating: np.ndarray  # (K,) bool

    def __len__(self):
        return int(self.segment.shape[0])

    def counts_per_segment(self, num_segments: int) -> np.ndarray:
        """Count the half-planes of each segment, (num_segments,) int."""
        return np.bincount(self.segment, minlength=num_segments)

    def violation(self, path: np.ndarray) -> np.ndarray:
        """Per constraint, ``max(0, offset - n.x)`` over the two endpoints of its segment."""
        path = np.asarray(path, dtype=float)
        a = path[self.segment]
        b = path[self.segment + 1]
        ga = self.offset - np.einsum('kd,kd->k', self.normal, a)
        gb = self.offset - np.einsum('kd,kd->k', self.normal, b)
        return np.maximum(0.0, np.maximum(ga, gb))


def _empty() -> HalfPlanes:
    z = np.zeros(0, dtype=np.int64)
    return HalfPlanes(z, z.copy(), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                      np.zeros(0, dtype=bool))


def candidate_pairs(path: np.ndarray, bbox: np.ndarray, reach) -> tuple:
    """
    Return (segment, piece) index arrays whose bounding boxes are within ``reach``.

    ``bbox`` is (P, 4) ``[min_x, min_y, max_x, max_y]`` of the pieces including their
    discs; ``reach`` a scalar or (S,) per segment. A cheap superset of the pairs whose true
    distance is within reach (the box gap never exceeds the true distance).
    """
    a = path[:-1]
    b = path[1:]
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    gx = np.maximum(0.0, np.maximum(bbox[None, :, 0] - hi[:, None, 0],
                                    lo[:, None, 0] - bbox[None, :, 2]))
    gy = np.maximum(0.0, np.maximum(bbox[None, :, 1] - hi[:, None, 1],
                                    lo[:, None, 1] - bbox[None, :, 3]))
    r = np.broadcast_to(np.asarray(reach, dtype=float), (a.shape[0],))
    seg, piece = np.nonzero(gx * gx + gy * gy <= (r * r)[:, None])
    return seg, piece


class PieceArrays:
    """
    Per-piece arrays of a model that every iteration needs (computed once per model).

    ``data`` (P, 7, V): vertex x, vertex y, edge x, edge y (edge j runs from vertex j to
    vertex j + 1), ``1 / |e|^2`` and ``1 / |e|`` (both 0 for the zero-length edges of
    padding and of point pieces), and 0 or -inf (a zero-length edge is no separating
    axis); ``polygon`` (P,) True for pieces with area (3 or more vertices); ``scale`` the
    largest coordinate magnitude (for the touching tolerance).
    """

    def __init__(self, verts: np.ndarray, counts: np.ndarray):
        verts = np.asarray(verts, dtype=float)
        vx, vy = verts[:, :, 0], verts[:, :, 1]
        ex = np.roll(vx, -1, axis=1) - vx
        ey = np.roll(vy, -1, axis=1) - vy
        ee = ex * ex + ey * ey
        ok = ee > 0.0
        safe = np.where(ok, ee, 1.0)
        inv_ee = np.where(ok, 1.0 / safe, 0.0)
        inv_len = np.where(ok, 1.0 / np.sqrt(safe), 0.0)
        no_axis = np.where(ok, 0.0, -np.inf)
        self.data = np.ascontiguousarray(
            np.stack([vx, vy, ex, ey, inv_ee, inv_len, no_axis], axis=1))
        self.polygon = np.asarray(counts) >= 3
        self.scale = float(np.abs(verts).max()) if verts.size else 0.0


_piece_cache = {}


def piece_arrays(model) -> PieceArrays:
    """Return the :class:`PieceArrays` of ``model`` (cached while the model lives)."""
    key = id(model)
    hit = _piece_cache.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    arrays = PieceArrays(model.vertices, model.counts)
    if len(_piece_cache) >= 64:
        _piece_cache.clear()
    _piece_cache[key] = (model, arrays)
    return arrays


def pair_geometry(a: np.ndarray, b: np.ndarray, verts: np.ndarray, counts: np.ndarray):
    """
    Distance and separating normal of K segment/convex-polygon pairs.

    ``a``, ``b``: (K, 2) segment ends; ``verts``: (K, V, 2) CCW vertices padded by repeating
    the last one; ``counts``: (K,) real vertex counts (1 for a point, 2 for a segment).
    Returns ``(distance, normal, support, penetrating)``: the distance between segment and
    polygon (0 when they intersect), the unit normal pointing from the polygon towards the
    segment (minimum-penetration axis when they intersect), the polygon's support
    ``max_v normal . v`` and whether the separating-axis normal was used.
    """
    arrays = PieceArrays(verts, counts)
    a = np.asarray(a, dtype=float)
    scale = 1.0 + max(arrays.scale, float(np.abs(a).max()) if a.size else 0.0)
    return _pair_geometry(a, np.asarray(b, dtype=float), arrays.data, arrays.polygon, scale)


def _unit_clip(x):
    return np.minimum(np.maximum(x, 0.0), 1.0, out=x)


def _pair_geometry(a, b, data, polygon, scale):
    """Kernel of :func:`pair_geometry` on gathered :class:`PieceArrays` rows."""
    k = a.shape[0]
    rows = np.arange(k)
    vx, vy, ex, ey, inv_ee, inv_len, no_axis = (data[:, j] for j in range(7))  # (K, V)
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay                  # (K, 1)
    avx, avy = vx - ax, vy - ay                              # vertex - a
    bvx, bvy = avx - dx, avy - dy                            # vertex - b
    dd = dx * dx + dy * dy                                   # (K, 1)
    seg_ok = dd > 0.0
    inv_dd = 1.0 / np.where(seg_ok, dd, 1.0)
    v = vx.shape[1]
    # Candidate gap vectors (segment point minus polygon point), (K, 3V) each.
    gx = np.empty((k, 3 * v))
    gy = np.empty((k, 3 * v))
    # Vertices against the segment.
    t = _unit_clip((avx * dx + avy * dy) * inv_dd)
    np.subtract(t * dx, avx, out=gx[:, :v])
    np.subtract(t * dy, avy, out=gy[:, :v])
    # Segment ends against the edges.
    for j, (px, py) in enumerate(((avx, avy), (bvx, bvy)), start=1):
        s = _unit_clip(-(px * ex + py * ey) * inv_ee)
        np.subtract(-px, s * ex, out=gx[:, j * v:(j + 1) * v])
        np.subtract(-py, s * ey, out=gy[:, j * v:(j + 1) * v])
    dist2 = gx * gx + gy * gy
    best = dist2.argmin(axis=1)
    distance = np.sqrt(dist2[rows, best])
    touch = distance <= _TOUCH * scale
    inv = 1.0 / np.where(touch, 1.0, distance)
    nx = gx[rows, best] * inv
    ny = gy[rows, best] * inv

    # Separating-axis test. Edge j's outward normal (ey, -ex)/|e| has the edge as its
    # supporting line, so its separation is min over the ends of n.(end - v_j); padding
    # edges have inv_len 0 and are masked out.
    sep = np.empty((k, v + 2))
    sep_e = sep[:, :v]
    np.minimum((ex * avy - ey * avx) * inv_len, (ex * bvy - ey * bvx) * inv_len, out=sep_e)
    sep_e += no_axis
    # Segment normal s = (-dy, dx)/|d|: w = s.(v - a); separation along +s is -max w,
    # along -s is min w.
    inv_d = np.sqrt(inv_dd)
    w = (avy * dx - avx * dy) * inv_d
    sep[:, v] = -w.max(axis=1)
    sep[:, v + 1] = w.min(axis=1)
    if not seg_ok.all():
        sep[~seg_ok[:, 0], v:] = -np.inf
    best_axis = sep.argmax(axis=1)
    best_sep = sep[rows, best_axis]
    penetrating = touch | (polygon & (best_sep <= 0.0))
    if penetrating.any():
        on_edge = best_axis < v
        j = np.minimum(best_axis, v - 1)
        sign = np.where(best_axis == v + 1, -1.0, 1.0)
        il = inv_len[rows, j]
        snx = np.where(on_edge, ey[rows, j] * il, -dy[:, 0] * inv_d[:, 0] * sign)
        sny = np.where(on_edge, -ex[rows, j] * il, dx[:, 0] * inv_d[:, 0] * sign)
        none_valid = ~np.isfinite(best_sep)      # a zero-length segment on a point piece
        snx[none_valid] = 0.0
        sny[none_valid] = 1.0
        nx = np.where(penetrating, snx, nx)
        ny = np.where(penetrating, sny, ny)
        distance = np.where(penetrating, 0.0, distance)
    support = (nx[:, None] * vx + ny[:, None] * vy).max(axis=1)
    normal = np.empty((k, 2))
    normal[:, 0] = nx
    normal[:, 1] = ny
    return distance, normal, support, penetrating


def segment_halfplanes(path: np.ndarray, model, inflation: float, reach=np.inf) -> HalfPlanes:
    """
    Half-planes keeping every segment of the next path out of every piece within reach.

    ``path``: (M, 2) reference (start, interior points, goal); ``model``: an ObstacleModel;
    ``inflation``: robot radius plus safety margin; ``reach``: how far (scalar or per segment)
    the next segment can be from the reference segment (the trust region); pieces farther
    than ``radii + inflation + reach`` from a segment cannot be hit and get no half-plane.
    """
    path = np.asarray(path, dtype=float)
    num_segments = path.shape[0] - 1
    if model.num_pieces == 0 or num_segments <= 0:
        return _empty()
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (num_segments,))
    # The boxes include the discs, so the box gap only needs the inflation and the reach.
    seg, piece = candidate_pairs(path, model.bbox, float(inflation) + reach)
    if seg.size == 0:
        return _empty()
    arrays = piece_arrays(model)
    scale = 1.0 + max(arrays.scale, float(np.abs(path).max()))
    distance, normal, support, penetrating = _pair_geometry(
        path[seg], path[seg + 1], arrays.data[piece], arrays.polygon[piece], scale)
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[seg]
    offset = support + radii + float(inflation)
    return HalfPlanes(seg[keep], piece[keep], normal[keep], offset[keep], distance[keep],
                      penetrating[keep])
