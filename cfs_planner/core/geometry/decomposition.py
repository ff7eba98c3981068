"""
Convex decomposition of obstacle polygons: exact convex pieces that cover them.

:func:`convex_decomposition` turns any valid polygon (holes allowed, either orientation,
repeated or collinear vertices) into convex pieces that cover it exactly: their union is
the polygon and they only meet along edges. It triangulates with shapely's constrained
Delaunay triangulation and merges triangles across their diagonals while the result stays
convex (Hertel-Mehlhorn), never letting a piece grow beyond ``max_vertices`` corners.
"""
from typing import List, Sequence

from cfs_planner.core.geometry.polygon import (ccw, clean_array, clean_list, COLLINEAR_TOL,
                                               NUMPY_MIN_VERTICES, signed_area, turn,
                                               turns_list)
import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

# Default cap on the corners of one convex piece, so padded (P, V, 2) arrays stay small.
MAX_PIECE_VERTICES = 12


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


def _clean_exterior(part: Polygon):
    """Return the cleaned exterior of ``part`` (list of float pairs), its turns, and n input."""
    ring = shapely.get_coordinates(part)[:-1]
    if len(ring) >= NUMPY_MIN_VERTICES:
        clean, turns = clean_array(ring)
        return clean.tolist(), turns.tolist(), len(ring)
    clean, turns = clean_list(ring.tolist())
    return clean, turns, len(ring)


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
        if part.interiors:
            pieces.extend(_hertel_mehlhorn(part, max_vertices, simplify=True))
            continue
        ring, turns, n_input = _clean_exterior(part)
        left, right = 1 in turns, -1 in turns
        if len(ring) >= 3 and not (left and right):
            ring = np.asarray(ring, dtype=float)
            if right or (not left and signed_area(ring) < 0):
                ring = ring[::-1].copy()
            pieces.extend(split_convex(ring, max_vertices))
            continue
        pieces.extend(_hertel_mehlhorn(part, max_vertices, simplify=len(ring) != n_input))
    return pieces


def _triangles(part: Polygon):
    """
    Constrained Delaunay triangles of ``part`` as CCW vertex-index triples.

    Returns (points, triangles, slivers): points are the distinct triangle corners as float
    pairs in lexicographic order (the triangulation copies input vertices exactly, so equal
    coordinates are the same vertex); zero-area triangles are left out; slivers are the
    positions of triangles that may have a corner :func:`turn` calls straight.
    """
    xy = shapely.get_coordinates(shapely.constrained_delaunay_triangles(part)).tolist()
    corners = [(x, y) for x, y in xy]
    pts = sorted(set(corners))
    index = {p: i for i, p in enumerate(pts)}
    tris = []
    slivers = set()
    tol = COLLINEAR_TOL
    for k in range(0, len(corners), 4):
        a, b, c = corners[k], corners[k + 1], corners[k + 2]
        area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if area2 == 0:
            continue
        # The cross product is +-area2 at every corner and the bound there is at most
        # tol * perimeter**2 / 4 (L1 lengths): above tol * perimeter**2 no corner is straight.
        perimeter = (abs(b[0] - a[0]) + abs(b[1] - a[1]) + abs(c[0] - b[0]) + abs(c[1] - b[1])
                     + abs(a[0] - c[0]) + abs(a[1] - c[1]))
        if abs(area2) <= tol * perimeter * perimeter:
            slivers.add(len(tris))
        if area2 > 0:
            tris.append([index[a], index[b], index[c]])
        else:
            tris.append([index[c], index[b], index[a]])
    return pts, tris, slivers


def _hertel_mehlhorn(part: Polygon, max_vertices, simplify: bool = True) -> List[np.ndarray]:
    """Triangulate ``part`` and merge triangles across diagonals while convex."""
    clean = part
    if simplify:
        clean = shapely.simplify(part, 0.0)  # drops collinear and repeated vertices exactly
        if clean.is_empty or not isinstance(clean, Polygon) or clean.area <= 0:
            clean = part
    pts, tris, dirty = _triangles(clean)  # dirty: pieces that may hold a straight corner
    owner = {}
    for k, (a, b, c) in enumerate(tris):
        owner[a, b] = owner[b, c] = owner[c, a] = k
    # Longest diagonals first: removing them tends to leave fatter pieces.
    diagonals = [(u, v) for (u, v) in owner if u < v and (v, u) in owner]
    diagonals.sort(key=lambda e: -((pts[e[0]][0] - pts[e[1]][0]) ** 2
                                   + (pts[e[0]][1] - pts[e[1]][1]) ** 2))
    polys = dict(enumerate(tris))
    for u, v in diagonals:
        p = owner.get((u, v))
        q = owner.get((v, u))
        if p is None or q is None or p == q:
            continue
        merged = _merge(polys[p], polys[q], u, v, pts, max_vertices)
        if merged is None:
            continue
        merged, straight = merged
        qq = polys.pop(q)
        for i in range(len(qq)):
            owner[qq[i - 1], qq[i]] = p
        del owner[(u, v)]
        del owner[(v, u)]
        polys[p] = merged
        if straight or q in dirty:
            dirty.add(p)
    rings = []
    for k, ids in polys.items():
        ring = [pts[i] for i in ids]
        if k in dirty and len(ring) > 3:  # turns elsewhere are the triangles', all real
            ring, turns = clean_list(ring)
            if -1 in turns:  # not expected: merging keeps the triangles' CCW order
                ring = ccw(np.asarray(ring, dtype=float)).tolist()
        rings.append(ring)
    # One array for all pieces, handed out as slices: cheaper than an array per piece.
    flat = np.array([p for ring in rings for p in ring], dtype=float).reshape(-1, 2)
    out = []
    start = 0
    for ring in rings:
        stop = start + len(ring)
        if len(ring) >= 3:
            out.extend(split_convex(flat[start:stop], max_vertices))
        start = stop
    return out


def _merge(pp, qq, u, v, pts, cap):
    """
    Merge CCW id lists pp (holding edge u->v) and qq (holding v->u), if still convex.

    Returns None or (merged ids, whether u or v became a straight corner).
    """
    i = pp.index(u)
    p_rot = pp[i + 1:] + pp[:i + 1]        # starts at v, ends at u
    j = qq.index(v)
    q_rot = qq[j + 1:] + qq[:j + 1]        # starts at u, ends at v
    # At u: ... p_rot[-2] -> u -> q_rot[1]; at v: q_rot[-2] -> v -> p_rot[1]. A right
    # turn (as :func:`turn` tells it) at either would make the union non-convex.
    straight = False
    for o, a, b in ((p_rot[-2], u, q_rot[1]), (q_rot[-2], v, p_rot[1])):
        t = turn(pts[o], pts[a], pts[b])
        if t == 0:
            straight = True
        elif t < 0:
            return None
    merged = p_rot + q_rot[1:-1]
    if cap is not None and len(merged) > cap:  # only then can its corners exceed the cap
        real = len(merged) - turns_list([pts[k] for k in merged]).count(0)
        if real > cap:
            return None
    return merged, straight


def pieces_union(pieces: Sequence[np.ndarray]):
    """Return the union of convex pieces as one shapely geometry (checks, pictures)."""
    return shapely.union_all([Polygon(p) for p in pieces])
