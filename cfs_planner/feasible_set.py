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
    k = a.shape[0]
    rows = np.arange(k)
    ax, ay = a[:, 0:1], a[:, 1:2]
    dx, dy = b[:, 0:1] - ax, b[:, 1:2] - ay                  # (K, 1)
    vx, vy = verts[:, :, 0], verts[:, :, 1]                  # (K, V)
    avx, avy = vx - ax, vy - ay                              # vertex - a
    bvx, bvy = avx - dx, avy - dy                            # vertex - b
    ex = np.roll(vx, -1, axis=1) - vx                        # edges v_j -> v_{j+1}
    ey = np.roll(vy, -1, axis=1) - vy
    dd = dx * dx + dy * dy                                   # (K, 1)
    ee = ex * ex + ey * ey                                   # (K, V)
    seg_ok = dd > 0.0
    edge_ok = ee > 0.0
    # Vertices against the segment: seg point - vertex.
    t = np.clip((avx * dx + avy * dy) / np.where(seg_ok, dd, 1.0), 0.0, 1.0)
    gx = [t * dx - avx]
    gy = [t * dy - avy]
    # Segment ends against the edges: end - edge point.
    inv_ee = 1.0 / np.where(edge_ok, ee, 1.0)
    for px, py in ((avx, avy), (bvx, bvy)):
        s = np.clip(-(px * ex + py * ey) * inv_ee, 0.0, 1.0)
        gx.append(-px - s * ex)
        gy.append(-py - s * ey)
    gx = np.concatenate(gx, axis=1)                          # (K, 3V)
    gy = np.concatenate(gy, axis=1)
    dist2 = gx * gx + gy * gy
    best = np.argmin(dist2, axis=1)
    distance = np.sqrt(dist2[rows, best])
    scale = 1.0 + np.abs(verts).max(axis=(1, 2)) + np.abs(a).max(axis=1)
    touch = distance <= _TOUCH * scale
    inv = 1.0 / np.where(touch, 1.0, distance)
    nx = gx[rows, best] * inv
    ny = gy[rows, best] * inv

    # Separating-axis test. Edge j's outward normal (ey, -ex)/|e| has the edge as its
    # supporting line, so its separation is min over the ends of n.(end - v_j).
    elen = np.sqrt(ee)
    inv_len = np.where(edge_ok, 1.0 / np.where(edge_ok, elen, 1.0), 0.0)
    sep_a = (ex * avy - ey * avx) * inv_len
    sep_b = (ex * bvy - ey * bvx) * inv_len
    sep_edge = np.where(edge_ok, np.minimum(sep_a, sep_b), -np.inf)
    # Segment normal s = (-dy, dx)/|d|: w = s.(v - a); separation along +s is -max w,
    # along -s is min w.
    dlen = np.sqrt(dd)
    w = (avy * dx - avx * dy) / np.where(seg_ok, dlen, 1.0)
    sep_seg = np.where(seg_ok, np.stack([-w.max(axis=1), w.min(axis=1)], axis=1), -np.inf)
    sep = np.concatenate([sep_edge, sep_seg], axis=1)        # (K, V + 2)
    best_axis = np.argmax(sep, axis=1)
    best_sep = sep[rows, best_axis]
    inside = (counts >= 3) & (best_sep <= 0.0)
    penetrating = touch | inside
    if np.any(penetrating):
        v = verts.shape[1]
        on_edge = best_axis < v
        j = np.minimum(best_axis, v - 1)
        sign = np.where(best_axis == v + 1, -1.0, 1.0)
        inv_d = 1.0 / np.where(seg_ok[:, 0], dlen[:, 0], 1.0)
        snx = np.where(on_edge, ey[rows, j] * inv_len[rows, j], -dy[:, 0] * inv_d * sign)
        sny = np.where(on_edge, -ex[rows, j] * inv_len[rows, j], dx[:, 0] * inv_d * sign)
        none_valid = ~np.isfinite(best_sep)      # a zero-length segment on a point piece
        snx[none_valid] = 0.0
        sny[none_valid] = 1.0
        nx = np.where(penetrating, snx, nx)
        ny = np.where(penetrating, sny, ny)
        distance = np.where(penetrating, 0.0, distance)
    support = (nx[:, None] * vx + ny[:, None] * vy).max(axis=1)
    return distance, np.stack([nx, ny], axis=1), support, penetrating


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
    a = path[seg]
    b = path[seg + 1]
    distance, normal, support, penetrating = pair_geometry(
        a, b, model.vertices[piece], model.counts[piece])
    radii = model.radii[piece]
    keep = distance <= radii + float(inflation) + reach[seg]
    offset = support + radii + float(inflation)
    return HalfPlanes(seg[keep], piece[keep], normal[keep], offset[keep], distance[keep],
                      penetrating[keep])
