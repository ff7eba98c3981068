"""
How far each reference segment is from each nearby convex piece, and along which axis.

The geometry under the feasible sets, vectorised over (segment, piece) pairs: which pairs
are near at all (:func:`candidate_pairs`), the per-piece arrays every iteration needs
(:class:`PieceArrays`), and the distance, separating normal and support of every pair
(:func:`pair_geometry`): the closest-point direction when segment and piece are disjoint,
the axis of least penetration when they touch or overlap.
"""
from cfs_planner.core.cache import bounded_cache
import numpy as np
import shapely

# Models with more pieces than this find the pieces near a segment through an STRtree.
TREE_PIECES = 256
# Up to this many (pair, vertex) elements the pair geometry repeats each pair's values per
# vertex (see pair_geometry_of; tb3_sandbox's 64 pairs of 11 are 704): 20 % faster there,
# 10-15 % slower from about 4000 on (200 pairs of 11: 15 % faster).
REPEAT_ELEMENTS = 2500

# Below this distance (relative to the scene scale) the closest-point normal is unreliable
# and the separating-axis normal is used instead.
_TOUCH = 1e-9

# A segment or piece edge whose squared length is below the smallest normal float counts as
# zero-length (a point): the reciprocals of its squared length and length would overflow to
# inf (and inf * 0 give NaN further on), and its direction is float noise anyway. Above it,
# every reciprocal and every product below stays finite for coordinates up to 1e6.
MIN_SQUARE = float(np.finfo(float).tiny)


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
    r = reach if isinstance(reach, np.ndarray) and reach.shape == (a.shape[0],) \
        and reach.dtype == float else np.broadcast_to(np.asarray(reach, dtype=float),
                                                      (a.shape[0],))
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
    # The boxes' columns contiguous, the gaps made in place, the pairs as flat indices
    # (np.nonzero of a 2-D mask costs three times as much): the same gaps, the same order.
    box = np.ascontiguousarray(bbox.T)
    gx = np.subtract(box[0], hi[:, 0:1])
    np.maximum(gx, np.subtract(lo[:, 0:1], box[2]), out=gx)
    np.maximum(gx, 0.0, out=gx)
    gy = np.subtract(box[1], hi[:, 1:2])
    np.maximum(gy, np.subtract(lo[:, 1:2], box[3]), out=gy)
    np.maximum(gy, 0.0, out=gy)
    gx *= gx
    gy *= gy
    gx += gy
    return np.divmod(np.flatnonzero(gx <= (r * r)[:, None]), bbox.shape[0])


class PieceArrays:
    """
    Per-piece arrays of a model that every iteration needs (computed once per model).

    ``data`` (7, P, V): vertex x, vertex y, edge x, edge y (edge j runs from vertex j to
    vertex j + 1), ``-1 / |e|^2`` and ``1 / |e|`` (-0 and 0 for the zero-length edges of
    padding and of point pieces, and for edges shorter than ``MIN_SQUARE`` allows), and
    0 or -inf (a zero-length edge is no separating axis), each quantity a (P, V) block so
    that the pairs' rows, gathered along axis 1, are flat arrays (see
    :func:`pair_geometry_of`); ``polygon`` (P,) True for pieces
    with area (3 or more vertices); ``scale`` the largest coordinate magnitude (for the
    touching tolerance).
    """

    def __init__(self, verts: np.ndarray, counts: np.ndarray, bbox=None, scale=None,
                 known=None):
        verts = np.asarray(verts, dtype=float)
        if known is None or not len(known[0]):
            self.data = _piece_data(verts)
        else:
            # ``known = (data, source)``: row p is row source[p] of data when that is >= 0
            # (every row is computed on its own: the same numbers).
            old, source = known
            self.data = old[:, np.maximum(source, 0)]
            new = np.flatnonzero(source < 0)
            if new.size:
                self.data[:, new] = _piece_data(verts[new])
        self.polygon = np.asarray(counts) >= 3
        if scale is None:
            scale = float(np.abs(verts).max()) if verts.size else 0.0
        self.scale = float(scale)
        # Above this many pieces the candidate pairs come from a tree over their boxes.
        self.tree = None
        if bbox is not None and len(bbox) > TREE_PIECES:
            self.tree = shapely.STRtree(shapely.box(bbox[:, 0], bbox[:, 1], bbox[:, 2],
                                                    bbox[:, 3]))


def _piece_data(verts: np.ndarray) -> np.ndarray:
    """Return the ``data`` rows of :class:`PieceArrays` for (P, V, 2) ``verts``."""
    p, v = verts.shape[0], verts.shape[1]
    data = np.empty((7, p, v))
    # Written in place, x and y together (no roll, no stack): the same numbers.
    vert, edge = data[0:2], data[2:4]
    np.copyto(vert, verts.transpose(2, 0, 1))
    np.subtract(vert[:, :, 1:], vert[:, :, :-1], out=edge[:, :, :-1])
    np.subtract(vert[:, :, :1], vert[:, :, -1:], out=edge[:, :, -1:])
    square = edge * edge
    ee = np.add(square[0], square[1], out=square[0])
    ok = ee > MIN_SQUARE
    data[4] = -0.0
    data[5:7] = 0.0
    np.divide(-1.0, ee, out=data[4], where=ok)
    np.sqrt(ee, out=data[5], where=ok)
    np.divide(1.0, data[5], out=data[5], where=ok)
    data[6][~ok] = -np.inf
    return data


# Keyed by id(model); the entry holds the model, so the id is not reused while cached.
_piece_cache = bounded_cache('piece arrays', 64)


def piece_arrays(model) -> PieceArrays:
    """Return the :class:`PieceArrays` of ``model`` (cached while the model lives)."""
    key = id(model)
    hit = _piece_cache.get(key)
    if hit is not None and hit[0] is model:
        return hit[1]
    arrays = PieceArrays(model.vertices, model.counts, model.bbox,
                         getattr(model, 'scale', None))
    _piece_cache.put(key, (model, arrays))
    return arrays


def merged_piece_arrays(model, a, source) -> None:
    """
    Cache the arrays of ``model``, whose row p is ``a``'s row ``source[p]`` or new (-1).

    A grown model keeps the rows of the one it grew from: only the new pieces' rows are
    computed (when ``a``'s arrays are cached and as wide as ``model``'s).
    """
    hit = _piece_cache.get(id(a))
    if hit is None or hit[0] is not a or hit[1].data.shape[2] != model.vertices.shape[1]:
        return
    arrays = PieceArrays(model.vertices, model.counts, model.bbox,
                         getattr(model, 'scale', None), known=(hit[1].data, source))
    _piece_cache.put(id(model), (model, arrays))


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
    return pair_geometry_of(a, np.asarray(b, dtype=float), arrays.data, arrays.polygon, scale)


def _unit_clip(x):
    np.maximum(x, 0.0, out=x)
    return np.minimum(x, 1.0, out=x)


def gather(arrays: PieceArrays, piece: np.ndarray) -> np.ndarray:
    """Return the (7, K, V) ``data`` of pieces ``piece`` (contiguous: flat per quantity)."""
    return np.take(arrays.data, piece, axis=1)


def pair_geometry_of(a, b, data, polygon, scale):
    """
    Kernel of :func:`pair_geometry` on gathered (7, K, V) :class:`PieceArrays` data.

    Up to ``REPEAT_ELEMENTS`` (K * V) on (rows, K, V) arrays, the x and y parts (and the
    segment's two ends) stacked as rows and each pair's own values repeated per vertex:
    a plan's few dozen pairs cost mostly per numpy call, and calls on same-shaped
    contiguous arrays cost least. Beyond, the formulas per axis with the pairs' values
    broadcast (:func:`_broadcast_geometry`: less memory). Either way every element gets
    the float operations of the formulas as written per axis, and the candidates keep
    their order (so the same ties): the same numbers.
    """
    k = a.shape[0]
    v = data.shape[2]
    if k * v > REPEAT_ELEMENTS:
        return _broadcast_geometry(a, b, data, polygon, scale)
    rows = np.arange(k)
    g = data
    # Per pair: a, d = b - a, 1 / |d|^2, 1 / |d|.
    pair = np.empty((6, k))
    pair[0:2] = a.T
    np.subtract(b.T, a.T, out=pair[2:4])
    dx, dy = pair[2], pair[3]
    d2 = pair[2:4] * pair[2:4]
    dd = np.add(d2[0], d2[1], out=d2[0])
    seg_ok = dd > MIN_SQUARE
    all_ok = seg_ok.all()
    np.divide(1.0, dd if all_ok else np.where(seg_ok, dd, 1.0), out=pair[4])
    inv_d = np.sqrt(pair[4], out=pair[5])
    rep = np.repeat(pair, v, axis=1).reshape(6, k, v)
    rel = np.empty((4, k, v))          # vertex - a (x, y), vertex - b (x, y)
    np.subtract(g[0:2], rep[0:2], out=rel[0:2])
    np.subtract(rel[0:2], rep[2:4], out=rel[2:4])
    # Candidate gap vectors (segment point minus polygon point), x and y of each: the
    # vertices against the segment, then the ends a and b against the edges.
    gap = np.empty((6, k, v))
    # The closest points' parameters: t along the segment per vertex, s along each edge
    # per end (g[4] is -1 / |e|^2: the same numbers as -(p.e) / |e|^2), clipped at once.
    params = np.empty((3, k, v))
    prod = rel[0:2] * rep[2:4]
    t = np.add(prod[0], prod[1], out=params[0])
    t *= rep[4]
    ends = rel.reshape(2, 2, k, v)                           # (end, axis, K, V)
    prod = ends * g[2:4]
    s = np.add(prod[:, 0], prod[:, 1], out=params[1:3])
    s *= g[4]
    _unit_clip(params)
    np.multiply(t, rep[2:4], out=gap[0:2])
    gap[0:2] -= rel[0:2]
    edge_gap = gap[2:6].reshape(2, 2, k, v)
    np.multiply(s[:, None], g[2:4], out=edge_gap)
    np.subtract(np.negative(ends), edge_gap, out=edge_gap)
    sq = gap * gap
    # (K, 3V) in the order vertices, end a, end b, as argmin's ties need.
    dist2 = np.add(sq[0::2], sq[1::2]).transpose(1, 0, 2).reshape(k, 3 * v)
    best = dist2.argmin(axis=1)
    distance = np.sqrt(dist2[rows, best])
    touch = distance <= _TOUCH * scale
    inv = 1.0 / np.where(touch, 1.0, distance)
    group, at = np.divmod(best, v)
    normal = gap.reshape(3, 2, k, v)[group, :, rows, at]      # (K, 2)
    normal *= inv[:, None]

    # Separating-axis test. Edge j's outward normal (ey, -ex)/|e| has the edge as its
    # supporting line, so its separation is min over the ends of n.(end - v_j); padding
    # edges have inv_len 0 and are masked out.
    sep = np.empty((k, v + 2))
    cross = g[2] * ends[:, 1] - g[3] * ends[:, 0]
    cross *= g[5]
    np.minimum(cross[0], cross[1], out=sep[:, :v])
    sep[:, :v] += g[6]
    # Segment normal s = (-dy, dx)/|d|: w = s.(v - a); separation along +s is -max w,
    # along -s is min w.
    w = rel[1] * rep[2] - rel[0] * rep[3]
    w *= rep[5]
    np.negative(np.maximum.reduce(w, axis=1), out=sep[:, v])
    np.minimum.reduce(w, axis=1, out=sep[:, v + 1])
    if not all_ok:
        sep[~seg_ok, v:] = -np.inf
    penetrating, snx, sny = _least_penetration(sep, rows, touch, polygon, data[2], data[3],
                                               data[5], dx, dy, inv_d)
    if snx is not None:
        normal[:, 0] = np.where(penetrating, snx, normal[:, 0])
        normal[:, 1] = np.where(penetrating, sny, normal[:, 1])
        distance = np.where(penetrating, 0.0, distance)
    proj = normal.T[:, :, None] * g[0:2]
    support = np.maximum.reduce(np.add(proj[0], proj[1]), axis=1)
    return distance, normal, support, penetrating


def _least_penetration(sep, rows, touch, polygon, ex, ey, inv_len, dx, dy, inv_d):
    """
    Return which pairs penetrate and, for those, the axis of least penetration.

    ``sep`` (K, V + 2) holds each pair's separation along its V edge normals, then along
    the segment's normal s and -s (-inf where the segment has no length). A pair
    penetrates when it touches, or when a polygon piece is separated along no axis; its
    axis is the one of largest separation: an edge's outward normal (ey, -ex) / |e| from
    ``ex``, ``ey``, ``inv_len`` (K, V), or +-s = +-(-dy, dx) / |d| from the segment's
    ``dx``, ``dy``, ``inv_d`` (K,). Returns ``(penetrating, x, y)``, ``x`` and ``y``
    None when no pair penetrates (both kernels, :func:`pair_geometry_of`).
    """
    v = sep.shape[1] - 2
    best_axis = sep.argmax(axis=1)
    best_sep = sep[rows, best_axis]
    penetrating = touch | (polygon & (best_sep <= 0.0))
    if not penetrating.any():
        return penetrating, None, None
    on_edge = best_axis < v
    j = np.minimum(best_axis, v - 1)
    sign = np.where(best_axis == v + 1, -1.0, 1.0)
    il = inv_len[rows, j]
    snx = np.where(on_edge, ey[rows, j] * il, -dy * inv_d * sign)
    sny = np.where(on_edge, -ex[rows, j] * il, dx * inv_d * sign)
    none_valid = ~np.isfinite(best_sep)      # a zero-length segment on a point piece
    snx[none_valid] = 0.0
    sny[none_valid] = 1.0
    return penetrating, snx, sny


def _broadcast_geometry(a, b, data, polygon, scale):
    """:func:`pair_geometry_of` of many pairs: per axis, the pairs' values broadcast."""
    k = a.shape[0]
    rows = np.arange(k)
    vx, vy, ex, ey, neg_inv_ee, inv_len, no_axis = data                 # (K, V) each
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay                  # (K, 1)
    avx, avy = vx - ax, vy - ay                              # vertex - a
    bvx, bvy = avx - dx, avy - dy                            # vertex - b
    dd = dx * dx + dy * dy                                   # (K, 1)
    seg_ok = dd > MIN_SQUARE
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
        s = _unit_clip((px * ex + py * ey) * neg_inv_ee)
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
    penetrating, snx, sny = _least_penetration(sep, rows, touch, polygon, ex, ey, inv_len,
                                               dx[:, 0], dy[:, 0], inv_d[:, 0])
    if snx is not None:
        nx = np.where(penetrating, snx, nx)
        ny = np.where(penetrating, sny, ny)
        distance = np.where(penetrating, 0.0, distance)
    support = (nx[:, None] * vx + ny[:, None] * vy).max(axis=1)
    normal = np.empty((k, 2))
    normal[:, 0] = nx
    normal[:, 1] = ny
    return distance, normal, support, penetrating
