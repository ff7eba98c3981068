"""
Convex feasible sets of a reference path: one half-plane per (segment, nearby piece).

A piece is a convex polygon plus a disc of radius ``radii[p]`` (see
:class:`cfs_planner.core.obstacles.model.ObstacleModel`). For a segment ``[a, b]`` of the
reference path and a piece within reach we take a unit normal ``n`` and the offset
``h = max_v n.v + radii[p] + inflation`` (the support of the piece inflated by the robot
radius and the safety margin). Constraining BOTH endpoints of the new segment to
``n.x >= h`` keeps the whole new segment (a convex combination of its ends) out of the
inflated piece.

``n`` is the direction between the closest points of segment and piece when they are
disjoint (the half-plane that the reference satisfies with the most room), and the axis of
minimum penetration (separating-axis test over the piece's edge normals and the segment's
normal) when the segment touches or enters the piece, so an infeasible reference is pushed
out the shortest way.

Everything is vectorised over (segment, piece) pairs with numpy (the distances and axes
are :mod:`cfs_planner.core.separation`'s): in a Python CFS loop, building constraints
would otherwise cost more than solving them.
"""
from dataclasses import dataclass
from typing import Optional

from cfs_planner.core.obstacles.model import pieces_near
from cfs_planner.core.separation import (candidate_pairs, gather, MIN_SQUARE,
                                         pair_geometry_of, piece_arrays)
import numpy as np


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
    if num_segments <= 0:
        return _empty()
    if not (isinstance(reach, np.ndarray) and reach.shape == (num_segments,)
            and reach.dtype == float):      # (the loop's reach is one already)
        reach = np.broadcast_to(np.asarray(reach, dtype=float), (num_segments,))
    # Only the pieces that can be in reach (a lazy model decomposes just those).
    model = pieces_near(model, path, float(inflation) + float(reach.max()))
    if model.num_pieces == 0:
        return _empty()
    arrays = piece_arrays(model)
    # The boxes include the discs, so the box gap only needs the inflation and the reach.
    seg, piece = candidate_pairs(path, model.bbox, float(inflation) + reach, arrays.tree)
    if seg.size == 0:
        return _empty()
    scale = 1.0 + max(arrays.scale, float(np.abs(path).max()))
    data = gather(arrays, piece)
    distance, normal, support, penetrating = pair_geometry_of(
        path[seg], path[seg + 1], data, arrays.polygon[piece], scale)
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[seg]
    seg, piece, normal, support, distance, penetrating, radii = (
        seg[keep], piece[keep], normal[keep], support[keep], distance[keep],
        penetrating[keep], radii[keep])
    grow = radii + float(inflation)
    violated = penetrating | (distance < grow - tolerance)
    if violated.any():
        # (A reference clear of its pieces, as the search's path is, needs neither.)
        data = data[:, keep]
        _one_side(path, seg, data, grow, normal, support, violated)
        if box is not None:
            _inside_box(path, seg, data, grow, normal, support, violated, box)
    offset = support + grow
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
    model = pieces_near(model, path, float(inflation) + float(np.max(reach)))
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
    distance, normal, support, penetrating = pair_geometry_of(
        pts[idx], pts[idx], gather(arrays, piece), arrays.polygon[piece], scale)
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[idx]
    idx, piece, normal, support, distance, penetrating, radii = (
        idx[keep], piece[keep], normal[keep], support[keep], distance[keep],
        penetrating[keep], radii[keep])
    if box is not None and idx.size:
        _inside_box(path, idx + 1, gather(arrays, piece), radii + float(inflation), normal,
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
    ok = length * length > MIN_SQUARE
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
    proj = sk[cand, 0:1] * data[0, cand] + sk[cand, 1:2] * data[1, cand]   # (K, V)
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
    usable = length * length > MIN_SQUARE
    inv = np.where(usable, 1.0 / np.where(usable, length, 1.0), 0.0)
    sx, sy = -d[:, 1] * inv, d[:, 0] * inv
    vx, vy, ex, ey, _, inv_len, no_axis = data[:, rows]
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
