"""
Planar geometry helpers: convex decomposition of obstacle polygons and small array tools.

:func:`convex_decomposition` turns any valid polygon (holes allowed, either orientation,
repeated or collinear vertices) into convex pieces that cover it exactly: their union is
the polygon and they only meet along edges. It triangulates with shapely's constrained
Delaunay triangulation and merges triangles across their diagonals while the result stays
convex (Hertel-Mehlhorn), never letting a piece grow beyond ``max_vertices`` corners.

Obstacles are small (a handful of vertices), so the per-vertex work runs on plain Python
floats, which is faster there than numpy's per-call overhead; rings of at least
``_NUMPY_MIN_VERTICES`` vertices are tested with numpy on the whole ring at once. Both
paths evaluate the same orientation test with the same floating-point operations.
"""
from collections import OrderedDict
import threading
from typing import List, Sequence

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

# Default cap on the corners of one convex piece, so padded (P, V, 2) arrays stay small.
MAX_PIECE_VERTICES = 12

# Relative tolerance of the orientation test: |cross| <= COLLINEAR_TOL * |e1| * |e2| is
# treated as collinear (float noise of exact inputs only; |e| is the L1 edge length).
COLLINEAR_TOL = 1e-12

# Rings with at least this many vertices get their turns from numpy, shorter ones from
# a plain Python loop.
_NUMPY_MIN_VERTICES = 48
# Geometries whose WKB (the key of every per-obstacle cache) is remembered.
WKB_MEMO_SIZE = 4096

_wkb_memo = OrderedDict()   # id(geometry) -> (geometry, its WKB bytes)
_wkb_lock = threading.Lock()


def object_array(items) -> np.ndarray:
    """
    Return a 1-D object array of ``items`` (shapely geometries), made element by element.

    ``np.array(list_of_geometries, dtype=object)`` probes every element for the array
    protocols (about 1 us a geometry, more than many GEOS calls on them); filling an
    empty array does not. An object ndarray is returned as it is.
    """
    if isinstance(items, np.ndarray) and items.dtype == object and items.ndim == 1:
        return items
    items = list(items)
    out = np.empty(len(items), dtype=object)
    for k, item in enumerate(items):
        out[k] = item
    return out


def clear_caches():
    """Forget the remembered WKB keys (benchmarks, tests)."""
    with _wkb_lock:
        _wkb_memo.clear()


def wkb_keys(geometries) -> List[bytes]:
    """
    Return the WKB of each shapely geometry as bytes, remembered per geometry object.

    The per-obstacle caches (convex pieces, shrunk polygons, the search free space) are
    keyed by the geometry's WKB, and each plan asks for the keys of the same obstacles
    several times; shapely geometries are immutable, so the bytes of one object never
    change (the memo holds the object, so its id is not reused while remembered).
    """
    geoms = list(geometries)
    out = [None] * len(geoms)
    missing = []
    with _wkb_lock:
        for k, g in enumerate(geoms):
            hit = _wkb_memo.get(id(g))
            if hit is not None and hit[0] is g:
                out[k] = hit[1]
            else:
                missing.append(k)
    if missing:
        made = [bytes(w) for w in shapely.to_wkb(object_array([geoms[k] for k in missing]))]
        with _wkb_lock:
            for k, w in zip(missing, made):
                out[k] = w
                _wkb_memo[id(geoms[k])] = (geoms[k], w)
            while len(_wkb_memo) > WKB_MEMO_SIZE:
                _wkb_memo.popitem(last=False)
    return out


def cross2(o, a, b) -> float:
    """Return the z component of (a - o) x (b - o): > 0 for a left turn o -> a -> b."""
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _turn(o, a, b) -> int:
    """+1 for a left turn, -1 for a right turn, 0 for (numerically) collinear points."""
    ox, oy = o[0], o[1]
    ax, ay = a[0], a[1]
    bx, by = b[0], b[1]
    c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
    if abs(c) <= COLLINEAR_TOL * (abs(ax - ox) + abs(ay - oy)) * (abs(bx - ax) + abs(by - ay)):
        return 0
    return 1 if c > 0 else -1


def _turns_list(pts) -> List[int]:
    """Turn (+1, -1, 0 as :func:`_turn`) at every vertex of a ring of float pairs."""
    tol = COLLINEAR_TOL
    out = []
    for (ox, oy), (ax, ay), (bx, by) in zip(pts[-1:] + pts[:-1], pts, pts[1:] + pts[:1]):
        c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
        if abs(c) <= tol * (abs(ax - ox) + abs(ay - oy)) * (abs(bx - ax) + abs(by - ay)):
            out.append(0)
        else:
            out.append(1 if c > 0 else -1)
    return out


def _turns_array(ring: np.ndarray) -> np.ndarray:
    """Turn (+1, -1, 0 as :func:`_turn`) at every vertex of an (n, 2) ring, vectorised."""
    if len(ring) == 0:
        return np.zeros(0, dtype=int)
    o = np.concatenate((ring[-1:], ring[:-1]))
    b = np.concatenate((ring[1:], ring[:1]))
    ox, oy = o[:, 0], o[:, 1]
    ax, ay = ring[:, 0], ring[:, 1]
    bx, by = b[:, 0], b[:, 1]
    c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
    bound = COLLINEAR_TOL * (np.abs(ax - ox) + np.abs(ay - oy)) * (np.abs(bx - ax)
                                                                   + np.abs(by - ay))
    return np.where(np.abs(c) <= bound, 0, np.where(c > 0, 1, -1))


def _clean_list(pts: list):
    """Drop repeated, then collinear vertices of a ring of float pairs; return it and its turns."""
    d = [p for i, p in enumerate(pts) if i == 0 or p != pts[i - 1]]
    while len(d) > 1 and d[-1] == d[0]:
        d.pop()
    turns = _turns_list(d)
    while len(d) > 3 and 0 in turns:
        d = [p for p, t in zip(d, turns) if t]
        turns = _turns_list(d)
    return d, turns


def _clean_array(ring: np.ndarray):
    """Do :func:`_clean_list` on an (n, 2) array with numpy; return the array and its turns."""
    if len(ring) > 1:
        moved = np.any(ring[1:] != ring[:-1], axis=1)
        ring = ring[np.concatenate(([True], moved))]
        if len(ring) > 1 and (ring[-1] == ring[0]).all():
            ring = ring[:-1]
    turns = _turns_array(ring)
    while len(ring) > 3 and not turns.all():
        ring = ring[turns != 0]
        turns = _turns_array(ring)
    return ring, turns


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring given without its closing point (> 0 when CCW)."""
    ring = np.asarray(ring, dtype=float)
    x = ring[:, 0]
    y = ring[:, 1]
    x_next = np.concatenate((x[1:], x[:1]))
    y_next = np.concatenate((y[1:], y[:1]))
    return 0.5 * float(np.dot(x, y_next) - np.dot(y, x_next))


def drop_collinear(ring: np.ndarray) -> np.ndarray:
    """Remove repeated and collinear vertices of a ring given without its closing point."""
    ring = np.asarray(ring, dtype=float).reshape(-1, 2)
    if len(ring) >= _NUMPY_MIN_VERTICES:
        return _clean_array(ring)[0]
    return np.asarray(_clean_list(ring.tolist())[0], dtype=float).reshape(-1, 2)


def is_convex_ring(ring: np.ndarray) -> bool:
    """Tell whether the ring (no closing point, CCW or CW) turns only one way."""
    ring = np.asarray(ring, dtype=float).reshape(-1, 2)
    if len(ring) < 3:
        return False
    if len(ring) >= _NUMPY_MIN_VERTICES:
        turns = _turns_array(ring)
        return not ((turns > 0).any() and (turns < 0).any())
    turns = _turns_list(ring.tolist())
    return not (1 in turns and -1 in turns)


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


def _clean_exterior(part: Polygon):
    """Return the cleaned exterior of ``part`` (list of float pairs), its turns, and n input."""
    ring = shapely.get_coordinates(part)[:-1]
    if len(ring) >= _NUMPY_MIN_VERTICES:
        clean, turns = _clean_array(ring)
        return clean.tolist(), turns.tolist(), len(ring)
    clean, turns = _clean_list(ring.tolist())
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
    positions of triangles that may have a corner :func:`_turn` calls straight.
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
            ring, turns = _clean_list(ring)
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
    # turn (as :func:`_turn` tells it) at either would make the union non-convex.
    tol = COLLINEAR_TOL
    straight = False
    for o, a, b in ((p_rot[-2], u, q_rot[1]), (q_rot[-2], v, p_rot[1])):
        ox, oy = pts[o]
        ax, ay = pts[a]
        bx, by = pts[b]
        c = (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)
        bound = tol * (abs(ax - ox) + abs(ay - oy)) * (abs(bx - ax) + abs(by - ay))
        if abs(c) <= bound:
            straight = True
        elif c < 0:
            return None
    merged = p_rot + q_rot[1:-1]
    if cap is not None and len(merged) > cap:  # only then can its corners exceed the cap
        real = len(merged) - _turns_list([pts[k] for k in merged]).count(0)
        if real > cap:
            return None
    return merged, straight


def pieces_union(pieces: Sequence[np.ndarray]):
    """Return the union of convex pieces as one shapely geometry (checks, pictures)."""
    return shapely.union_all([Polygon(p) for p in pieces])
