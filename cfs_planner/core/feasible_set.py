"""
Convex feasible sets of a reference path: one half-plane per (segment, nearby piece).

A piece is a convex polygon plus a disc of radius ``radii[p]`` (see
:class:`cfs_planner.core.obstacles.model.ObstacleModel`). For a segment ``[a, b]`` of the reference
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
from typing import Optional

from cfs_planner.core.cache import bounded_cache
import numpy as np
import shapely

# Models with more pieces than this find the pieces near a segment through an STRtree.
TREE_PIECES = 256
# Below this distance (relative to the scene scale) the closest-point normal is unreliable
# and the separating-axis normal is used instead.
_TOUCH = 1e-9
# A segment or piece edge whose squared length is below the smallest normal float counts as
# zero-length (a point): the reciprocals of its squared length and length would overflow to
# inf (and inf * 0 give NaN further on), and its direction is float noise anyway. Above it,
# every reciprocal and every product below stays finite for coordinates up to 1e6.
_MIN_SQUARE = float(np.finfo(float).tiny)


@dataclass(frozen=True)
class HalfPlanes:
    """
    Half-planes ``normal . x >= offset`` for both endpoints of segment ``segment``.

    Segment ``s`` joins path points ``s`` and ``s + 1``. Arrays have one entry per
    constraint, sorted by segment. ``distance`` is the reference segment's distance to the
    piece core (polygon without its disc; 0 when they intersect), ``penetrating`` marks
    pairs where the normal came from the separating-axis test. ``ends`` (None: both)
    tells which endpoints a constraint binds; the seed's point-wise sets
    (:func:`point_halfplanes`) bind one point each.
    """

    segment: np.ndarray      # (K,) int
    piece: np.ndarray        # (K,) int
    normal: np.ndarray       # (K, 2) unit
    offset: np.ndarray       # (K,)
    distance: np.ndarray     # (K,)
    penetrating: np.ndarray  # (K,) bool
    ends: Optional[np.ndarray] = None  # (K,) int: 1 first end only, 2 second only, 3 both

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
        if self.ends is not None:
            ga = np.where(self.ends & 1, ga, -np.inf)
            gb = np.where(self.ends & 2, gb, -np.inf)
        return np.maximum(0.0, np.maximum(ga, gb))

    def incidences(self):
        """Return ``(path point, constraint)`` index arrays: every point a row binds."""
        seg = self.segment
        num = len(self)
        rows = np.arange(num)
        if self.ends is None:
            return np.concatenate([seg, seg + 1]), np.concatenate([rows, rows])
        first = (self.ends & 1) > 0
        second = (self.ends & 2) > 0
        return (np.concatenate([seg[first], seg[second] + 1]),
                np.concatenate([rows[first], rows[second]]))


def _empty() -> HalfPlanes:
    z = np.zeros(0, dtype=np.int64)
    return HalfPlanes(z, z.copy(), np.zeros((0, 2)), np.zeros(0), np.zeros(0),
                      np.zeros(0, dtype=bool))


def candidate_pairs(path: np.ndarray, bbox: np.ndarray, reach, tree=None) -> tuple:
    """
    Return (segment, piece) index arrays whose bounding boxes are within ``reach``.

    ``bbox`` is (P, 4) ``[min_x, min_y, max_x, max_y]`` of the pieces including their
    discs; ``reach`` a scalar or (S,) per segment. A cheap superset of the pairs whose true
    distance is within reach (the box gap never exceeds the true distance). ``tree``, an
    STRtree over the piece boxes, finds the pairs near each segment without testing all
    of them (a real map has thousands of pieces); the answer is the same.
    """
    a = path[:-1]
    b = path[1:]
    lo = np.minimum(a, b)
    hi = np.maximum(a, b)
    r = np.broadcast_to(np.asarray(reach, dtype=float), (a.shape[0],))
    if tree is not None and np.all(np.isfinite(r)):
        seg, piece = tree.query(shapely.box(lo[:, 0] - r, lo[:, 1] - r, hi[:, 0] + r,
                                            hi[:, 1] + r), predicate='intersects')
        gx = np.maximum(0.0, np.maximum(bbox[piece, 0] - hi[seg, 0],
                                        lo[seg, 0] - bbox[piece, 2]))
        gy = np.maximum(0.0, np.maximum(bbox[piece, 1] - hi[seg, 1],
                                        lo[seg, 1] - bbox[piece, 3]))
        keep = gx * gx + gy * gy <= r[seg] * r[seg]
        seg, piece = seg[keep], piece[keep]
        order = np.lexsort((piece, seg))          # the order of the full test below
        return seg[order], piece[order]
    gx = np.maximum(0.0, np.maximum(bbox[None, :, 0] - hi[:, None, 0],
                                    lo[:, None, 0] - bbox[None, :, 2]))
    gy = np.maximum(0.0, np.maximum(bbox[None, :, 1] - hi[:, None, 1],
                                    lo[:, None, 1] - bbox[None, :, 3]))
    seg, piece = np.nonzero(gx * gx + gy * gy <= (r * r)[:, None])
    return seg, piece


class PieceArrays:
    """
    Per-piece arrays of a model that every iteration needs (computed once per model).

    ``data`` (P, 7, V): vertex x, vertex y, edge x, edge y (edge j runs from vertex j to
    vertex j + 1), ``1 / |e|^2`` and ``1 / |e|`` (both 0 for the zero-length edges of
    padding and of point pieces, and for edges shorter than ``_MIN_SQUARE`` allows), and
    0 or -inf (a zero-length edge is no separating axis); ``polygon`` (P,) True for pieces
    with area (3 or more vertices); ``scale`` the largest coordinate magnitude (for the
    touching tolerance).
    """

    def __init__(self, verts: np.ndarray, counts: np.ndarray, bbox=None):
        verts = np.asarray(verts, dtype=float)
        vx, vy = verts[:, :, 0], verts[:, :, 1]
        ex = np.roll(vx, -1, axis=1) - vx
        ey = np.roll(vy, -1, axis=1) - vy
        ee = ex * ex + ey * ey
        ok = ee > _MIN_SQUARE
        safe = np.where(ok, ee, 1.0)
        inv_ee = np.where(ok, 1.0 / safe, 0.0)
        inv_len = np.where(ok, 1.0 / np.sqrt(safe), 0.0)
        no_axis = np.where(ok, 0.0, -np.inf)
        self.data = np.ascontiguousarray(
            np.stack([vx, vy, ex, ey, inv_ee, inv_len, no_axis], axis=1))
        self.polygon = np.asarray(counts) >= 3
        self.scale = float(np.abs(verts).max()) if verts.size else 0.0
        # Above this many pieces the candidate pairs come from a tree over their boxes.
        self.tree = None
        if bbox is not None and len(bbox) > TREE_PIECES:
            self.tree = shapely.STRtree(shapely.box(bbox[:, 0], bbox[:, 1], bbox[:, 2],
                                                    bbox[:, 3]))


# Keyed by id(model); the entry holds the model, so the id is not reused while cached.
_piece_cache = bounded_cache('piece arrays', 64)


def piece_arrays(model) -> PieceArrays:
    """Return the :class:`PieceArrays` of ``model`` (cached while the model lives)."""
    key = id(model)
    hit = _piece_cache.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    arrays = PieceArrays(model.vertices, model.counts, model.bbox)
    _piece_cache.put(key, (model, arrays))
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
    seg_ok = dd > _MIN_SQUARE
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


def segment_halfplanes(path: np.ndarray, model, inflation: float, reach=np.inf,
                       box=None, tolerance: float = 0.0) -> HalfPlanes:
    """
    Half-planes keeping every segment of the next path out of every piece within reach.

    ``path``: (M, 2) reference (start, interior points, goal); ``model``: an ObstacleModel;
    ``inflation``: robot radius plus safety margin; ``reach``: how far (scalar or per segment)
    the next segment can be from the reference segment (the trust region); pieces farther
    than ``radii + inflation + reach`` from a segment cannot be hit and get no half-plane.
    ``box`` (``(lower, upper)``, each (2,)): the region every point is confined to; a
    violated half-plane that lies wholly outside it (the penetration axis of an obstacle
    that touches the bounds, pointing out of them) is replaced by the best axis that
    leaves room inside it. Only pairs that the reference misses by more than ``tolerance``
    count as violated there (a path resting on its half-planes misses them by the QP's
    tolerance).
    """
    path = np.asarray(path, dtype=float)
    num_segments = path.shape[0] - 1
    if model.num_pieces == 0 or num_segments <= 0:
        return _empty()
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (num_segments,))
    arrays = piece_arrays(model)
    # The boxes include the discs, so the box gap only needs the inflation and the reach.
    seg, piece = candidate_pairs(path, model.bbox, float(inflation) + reach, arrays.tree)
    if seg.size == 0:
        return _empty()
    scale = 1.0 + max(arrays.scale, float(np.abs(path).max()))
    distance, normal, support, penetrating = _pair_geometry(
        path[seg], path[seg + 1], arrays.data[piece], arrays.polygon[piece], scale)
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[seg]
    seg, piece, normal, support, distance, penetrating, radii = (
        seg[keep], piece[keep], normal[keep], support[keep], distance[keep],
        penetrating[keep], radii[keep])
    if seg.size:
        violated = penetrating | (distance < radii + float(inflation) - tolerance)
        _one_side(path, seg, arrays.data[piece], radii + float(inflation), normal, support,
                  violated)
        if box is not None:
            _inside_box(path, seg, arrays.data[piece], radii + float(inflation), normal,
                        support, violated, box)
    offset = support + radii + float(inflation)
    return HalfPlanes(seg, piece, normal, offset, distance, penetrating)


def point_halfplanes(path: np.ndarray, model, inflation: float, reach=np.inf,
                     box=None, tolerance: float = 0.0) -> HalfPlanes:
    """
    Return the seed's convex feasible sets: half-planes of each interior point alone.

    For every interior point of ``path`` and every piece within ``radii + inflation +
    reach`` (``reach`` scalar or per interior point): the tangent half-plane of the
    inflated piece at its point closest to the reference point (for a circle, where the
    line from the centre to the point crosses the circle), binding that point only.
    A reference whose points are out of every piece satisfies all of them, so the QP is
    feasible and the cost decreases monotonically, as in the seed; the segments between
    the points are not constrained (the CFS loop adds them afterwards).
    """
    path = np.asarray(path, dtype=float)
    n = path.shape[0] - 2
    if model.num_pieces == 0 or n <= 0:
        return _empty()
    pts = path[1:-1]
    reach = np.broadcast_to(np.asarray(reach, dtype=float), (n,))
    both = np.stack([pts, pts], axis=1).reshape(-1, 2)       # zero-length "segments"
    arrays = piece_arrays(model)
    idx, piece = candidate_pairs(both, model.bbox,
                                 np.repeat(float(inflation) + reach, 2)[:-1], arrays.tree)
    keep = idx % 2 == 0
    idx, piece = idx[keep] // 2, piece[keep]
    if idx.size == 0:
        return _empty()
    scale = 1.0 + max(arrays.scale, float(np.abs(path).max()))
    distance, normal, support, penetrating = _pair_geometry(
        pts[idx], pts[idx], arrays.data[piece], arrays.polygon[piece], scale)
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[idx]
    idx, piece, normal, support, distance, penetrating, radii = (
        idx[keep], piece[keep], normal[keep], support[keep], distance[keep],
        penetrating[keep], radii[keep])
    if box is not None and idx.size:
        _inside_box(path, idx + 1, arrays.data[piece], radii + float(inflation), normal,
                    support, penetrating | (distance < radii + float(inflation) - tolerance), box,
                    points=True)
    offset = support + radii + float(inflation)
    # Point i + 1 of the path is the first end of segment i + 1.
    return HalfPlanes(idx + 1, piece, normal, offset, distance, penetrating,
                      np.ones(idx.size, dtype=np.int64))


def _one_side(path, seg, data, grow, normal, support, violated):
    """
    Push each run of violating segments out of its pieces towards ONE side (in place).

    A reference that runs through several overlapping pieces (the seed's circles of one
    obstacle, the convex pieces of a non-convex one) gets, per piece, the normal towards
    the segment's own closest point, so pieces whose centres lie on opposite sides push it
    opposite ways: half-planes that no point satisfies, a slack that never goes to zero
    and an iteration that never leaves the obstacle. The same happens across the shared
    point of two neighbouring segments pushed to opposite sides. So along each run of
    consecutive segments that violate some piece, where the violated pieces disagree
    (normals to the left and to the right of the path), those on the losing side get
    their segment's own normal of the winning side: the side (left or right of the path)
    that needs the smaller shift to clear every violated piece of the run. A half-plane
    with any normal keeps the segment out of the piece (the offset is the piece's support
    along it), so only the way out changes.
    """
    if not violated.any():
        return
    num = path.shape[0] - 1
    d = path[1:] - path[:-1]
    length = np.hypot(d[:, 0], d[:, 1])
    ok = length * length > _MIN_SQUARE
    s = np.zeros_like(d)
    s[ok] = np.c_[-d[ok, 1], d[ok, 0]] / length[ok, None]     # left normal per segment
    sk = s[seg]
    dot = np.einsum('kd,kd->k', normal, sk)
    left = violated & (dot > 0.0) & ok[seg]
    right = violated & (dot < 0.0) & ok[seg]
    bad = np.bincount(seg[left | right], minlength=num) > 0
    run = np.cumsum(bad & ~np.r_[False, bad[:-1]]) - 1           # run index per segment
    run_of = np.where(bad[seg], run[seg], -1)
    runs = int(run.max()) + 1 if bad.any() else 0
    mixed = (np.bincount(run_of[left], minlength=runs) > 0) & (
        np.bincount(run_of[right], minlength=runs) > 0)
    if not mixed.any():
        return
    cand = (left | right) & (run_of >= 0)
    cand[cand] = mixed[run_of[cand]]
    proj = sk[cand, 0:1] * data[cand, 0] + sk[cand, 1:2] * data[cand, 1]   # (K, V)
    hi, lo = proj.max(axis=1), proj.min(axis=1)
    base = np.einsum('kd,kd->k', sk[cand], path[seg[cand]])
    idx = run_of[cand]
    need_left = np.full(runs, -np.inf)
    need_right = np.full(runs, -np.inf)
    np.maximum.at(need_left, idx, hi + grow[cand] - base)
    np.maximum.at(need_right, idx, -lo + grow[cand] + base)
    side = np.where(need_left[idx] <= need_right[idx], 1.0, -1.0)
    flip = side * dot[cand] < 0.0
    rows = np.flatnonzero(cand)[flip]
    normal[rows] = side[flip, None] * sk[rows]
    support[rows] = np.where(side[flip] > 0, hi[flip], -lo[flip])


def _inside_box(path, seg, data, grow, normal, support, violated, box, points=False):
    """
    Replace violated half-planes that no point of ``box`` satisfies (in place).

    Candidates are the segment's two normals, the four axis directions and the piece's
    edge normals; the one that the reference segment violates least among those whose
    half-plane meets the box is taken (any normal keeps the segment out of the piece).
    """
    lower = np.asarray(box[0], dtype=float).reshape(2)
    upper = np.asarray(box[1], dtype=float).reshape(2)

    def room(nx, ny):
        return (np.maximum(nx * lower[0], nx * upper[0])
                + np.maximum(ny * lower[1], ny * upper[1]))

    offset = support + grow
    out = violated & (room(normal[:, 0], normal[:, 1]) < offset)
    if not out.any():
        return
    rows = np.flatnonzero(out)
    a = path[seg[rows]]
    b = a if points else path[seg[rows] + 1]   # ``points``: constraints of single points
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    usable = length * length > _MIN_SQUARE
    inv = np.where(usable, 1.0 / np.where(usable, length, 1.0), 0.0)
    sx, sy = -d[:, 1] * inv, d[:, 0] * inv
    vx, vy, ex, ey, _, inv_len, no_axis = (data[rows, j] for j in range(7))
    k = len(rows)
    cand_x = [sx, -sx, np.ones(k), -np.ones(k), np.zeros(k), np.zeros(k)]
    cand_y = [sy, -sy, np.zeros(k), np.zeros(k), np.ones(k), -np.ones(k)]
    valid = [usable, usable] + [np.ones(k, dtype=bool)] * 4
    for j in range(vx.shape[1]):
        cand_x.append(ey[:, j] * inv_len[:, j])
        cand_y.append(-ex[:, j] * inv_len[:, j])
        valid.append(np.isfinite(no_axis[:, j]))
    cx, cy = np.stack(cand_x, axis=1), np.stack(cand_y, axis=1)      # (K, C)
    ok = np.stack(valid, axis=1)
    sup = (cx[:, :, None] * vx[:, None, :] + cy[:, :, None] * vy[:, None, :]).max(axis=2)
    need = sup + grow[rows, None]
    ends = np.minimum(cx * a[:, 0:1] + cy * a[:, 1:2], cx * b[:, 0:1] + cy * b[:, 1:2])
    ok &= room(cx, cy) >= need
    score = np.where(ok, ends - need, -np.inf)
    best = score.argmax(axis=1)
    fine = np.isfinite(score[np.arange(k), best])
    rows, best = rows[fine], best[fine]
    pick = np.arange(k)[fine]
    normal[rows, 0] = cx[pick, best]
    normal[rows, 1] = cy[pick, best]
    support[rows] = sup[pick, best]
