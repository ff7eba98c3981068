"""
Planar geometry helpers: convex decomposition of obstacle polygons and small array tools.

:func:`convex_decomposition` turns any valid polygon (holes allowed, either orientation,
repeated or collinear vertices) into convex pieces that cover it exactly: their union is
the polygon and they only meet along edges. It triangulates with shapely's constrained
Delaunay triangulation and merges triangles across their diagonals while the result stays
convex (Hertel-Mehlhorn), never letting a piece grow beyond ``max_vertices`` corners.
"""
from typing import List, Sequence

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

# Default cap on the corners of one convex piece, so padded (P, V, 2) arrays stay small.
MAX_PIECE_VERTICES = 12

# Relative tolerance of the orientation test: |cross| <= COLLINEAR_TOL * |e1| * |e2| is
# treated as collinear (float noise of exact inputs only).
COLLINEAR_TOL = 1e-12


def cross2(o, a, b) -> float:
    """Return the z component of (a - o) x (b - o): > 0 for a left turn o -> a -> b."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _turn(o, a, b) -> int:
    """+1 for a left turn, -1 for a right turn, 0 for (numerically) collinear points."""
    c = cross2(o, a, b)
    ea = abs(a[0] - o[0]) + abs(a[1] - o[1])
    eb = abs(b[0] - a[0]) + abs(b[1] - a[1])
    if abs(c) <= COLLINEAR_TOL * ea * eb:
        return 0
    return 1 if c > 0 else -1


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring given without its closing point (> 0 when CCW)."""
    x = ring[:, 0]
    y = ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def drop_collinear(ring: np.ndarray) -> np.ndarray:
    """Remove repeated and collinear vertices of a ring given without its closing point."""
    pts = [tuple(p) for p in np.asarray(ring, dtype=float)]
    dedup = []
    for p in pts:
        if not dedup or p != dedup[-1]:
            dedup.append(p)
    while len(dedup) > 1 and dedup[0] == dedup[-1]:
        dedup.pop()
    changed = True
    while changed and len(dedup) > 3:
        changed = False
        keep = []
        n = len(dedup)
        for i in range(n):
            prev = keep[-1] if keep else dedup[i - 1]
            if _turn(prev, dedup[i], dedup[(i + 1) % n]) == 0:
                changed = True
                continue
            keep.append(dedup[i])
        dedup = keep
    return np.asarray(dedup, dtype=float).reshape(-1, 2)


def is_convex_ring(ring: np.ndarray) -> bool:
    """Tell whether the ring (no closing point, CCW or CW) turns only one way."""
    ring = np.asarray(ring, dtype=float)
    n = len(ring)
    if n < 3:
        return False
    turns = {_turn(ring[i - 1], ring[i], ring[(i + 1) % n]) for i in range(n)}
    turns.discard(0)
    return len(turns) <= 1


def ccw(ring: np.ndarray) -> np.ndarray:
    """Return the ring in counter-clockwise order."""
    ring = np.asarray(ring, dtype=float)
    return ring[::-1].copy() if signed_area(ring) < 0 else ring


def split_convex(ring: np.ndarray, max_vertices: int) -> List[np.ndarray]:
    """
    Split a convex CCW ring into convex pieces of at most ``max_vertices`` corners.

    Halves the ring across a diagonal, recursively, so pieces stay fat.
    """
    if max_vertices is None or len(ring) <= max_vertices:
        return [ring]
    n = len(ring)
    m = n // 2
    left = ring[:m + 1]
    right = np.vstack([ring[m:], ring[:1]])
    return split_convex(left, max_vertices) + split_convex(right, max_vertices)


def _parts(polygon) -> Sequence[Polygon]:
    if isinstance(polygon, MultiPolygon):
        return list(polygon.geoms)
    if isinstance(polygon, Polygon):
        return [polygon]
    raise TypeError(f'convex_decomposition: expected a shapely Polygon or MultiPolygon, '
                    f'got {type(polygon).__name__}')


def convex_decomposition(polygon, max_vertices: int = MAX_PIECE_VERTICES) -> List[np.ndarray]:
    """
    Exact convex cover of a valid shapely Polygon or MultiPolygon.

    Returns a list of (k, 2) float arrays, CCW, without the closing point and without
    collinear vertices. Their union equals ``polygon`` and their interiors are disjoint.
    A convex polygon with at most ``max_vertices`` corners stays one piece; larger convex
    pieces are halved across diagonals (``max_vertices=None`` disables the cap).
    """
    if max_vertices is not None and max_vertices < 3:
        raise ValueError(f'max_vertices: must be >= 3 or None, got {max_vertices}')
    pieces: List[np.ndarray] = []
    for part in _parts(polygon):
        if part.is_empty or part.area <= 0:
            continue
        if not part.interiors:
            ring = drop_collinear(np.asarray(part.exterior.coords)[:-1])
            if len(ring) >= 3 and is_convex_ring(ring):
                pieces.extend(split_convex(ccw(ring), max_vertices))
                continue
        pieces.extend(_hertel_mehlhorn(part, max_vertices))
    return pieces


def _hertel_mehlhorn(part: Polygon, max_vertices) -> List[np.ndarray]:
    """Triangulate ``part`` and merge triangles across diagonals while convex."""
    clean = shapely.simplify(part, 0.0)  # drops collinear and repeated vertices exactly
    if clean.is_empty or not isinstance(clean, Polygon) or clean.area <= 0:
        clean = part
    tris = shapely.get_parts(shapely.constrained_delaunay_triangles(clean))
    coords = shapely.get_coordinates(tris).reshape(-1, 4, 2)[:, :3, :]
    # Index vertices by exact coordinates (the triangulation copies input vertices).
    flat = coords.reshape(-1, 2)
    uniq, inverse = np.unique(flat, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1, 3)
    a, b, c = uniq[inverse[:, 0]], uniq[inverse[:, 1]], uniq[inverse[:, 2]]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    keep = area2 != 0
    inverse = inverse[keep]
    flip = area2[keep] < 0
    inverse[flip] = inverse[flip][:, ::-1]
    pts = [tuple(p) for p in uniq]
    polys = {k: [int(v) for v in tri] for k, tri in enumerate(inverse)}
    owner = {}
    for k, tri in polys.items():
        for i in range(3):
            owner[(tri[i], tri[(i + 1) % 3])] = k
    # Longest diagonals first: removing them tends to leave fatter pieces.
    diagonals = [(u, v) for (u, v) in owner if u < v and (v, u) in owner]
    diagonals.sort(key=lambda e: -((pts[e[0]][0] - pts[e[1]][0]) ** 2
                                   + (pts[e[0]][1] - pts[e[1]][1]) ** 2))
    cap = max_vertices if max_vertices is not None else None
    for u, v in diagonals:
        if (u, v) not in owner or (v, u) not in owner:
            continue
        p, q = owner[(u, v)], owner[(v, u)]
        if p == q:
            continue
        merged = _merge(polys[p], polys[q], u, v, pts, cap)
        if merged is None:
            continue
        for i in range(len(polys[q])):
            owner[(polys[q][i], polys[q][(i + 1) % len(polys[q])])] = p
        del owner[(u, v)]
        del owner[(v, u)]
        polys[p] = merged
        del polys[q]
    out = []
    for ids in polys.values():
        ring = drop_collinear(np.asarray([pts[i] for i in ids]))
        if len(ring) >= 3:
            out.extend(split_convex(ccw(ring), max_vertices))
    return out


def _merge(pp, qq, u, v, pts, cap):
    """Merge CCW id lists pp (holding edge u->v) and qq (holding v->u), if still convex."""
    i = pp.index(u)
    p_rot = pp[i + 1:] + pp[:i + 1]        # starts at v, ends at u
    j = qq.index(v)
    q_rot = qq[j + 1:] + qq[:j + 1]        # starts at u, ends at v
    # At u: ... p_rot[-2] -> u -> q_rot[1]; at v: q_rot[-2] -> v -> p_rot[1].
    tu = _turn(pts[p_rot[-2]], pts[u], pts[q_rot[1]])
    tv = _turn(pts[q_rot[-2]], pts[v], pts[p_rot[1]])
    if tu < 0 or tv < 0:
        return None
    merged = p_rot + q_rot[1:-1]
    if cap is not None:
        n = len(merged)
        real = sum(1 for k in range(n)
                   if _turn(pts[merged[k - 1]], pts[merged[k]], pts[merged[(k + 1) % n]]) != 0)
        if real > cap:
            return None
    return merged


def pieces_union(pieces: Sequence[np.ndarray]):
    """Return the union of convex pieces as one shapely geometry (checks, pictures)."""
    return shapely.union_all([Polygon(p) for p in pieces])
