"""
Regions made of many polygons: a box minus their union, and large polygons cut into tiles.

Both serve speed on real maps and fields of obstacles while keeping the geometry exact.
"""
import math

from cfs_planner.core.cache import bounded_cache, wkb_keys
from cfs_planner.core.geometry.polygon import object_array
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
import shapely

# Polygons with more vertices than this are split into tiles of about this size, for the
# collision checker's queries and the lazily built convex pieces (see tiled_parts).
TILE_VERTICES = 64
_tile_cache = bounded_cache('obstacle tiles', 4096)
# Free spaces of fewer vertices are cut by one GEOS difference (see minus_local): below
# about this size it costs less than the bookkeeping of the parts and holes.
LOCAL_MIN_VERTICES = 1000


def box_minus_union(box, grown):
    """
    Return ``box`` minus the union of the ``grown`` polygons (a shapely geometry).

    Only groups of grown polygons that touch each other or the box boundary go through
    boolean overlay; an isolated polygon strictly inside the box becomes a hole directly
    (the common case in a field of separate obstacles, and much faster).
    """
    return _box_minus_union(box, grown, None)[0]


def box_minus_union_tol(box, grown, eps: float):
    """
    Return ``(free, free_tol)``: :func:`box_minus_union` and it grown by ``eps`` (mitre).

    ``free_tol`` is ``free.buffer(eps, join_style='mitre')``, made without buffering the
    whole free space: the isolated holes are shrunk by ``eps`` one by one (vectorised), and
    only the part made by overlay is buffered.
    """
    return _box_minus_union(box, grown, float(eps))


def _box_minus_union(box, grown, eps):
    """Return (free, free grown by ``eps`` or None); see :func:`box_minus_union_tol`."""
    grown = object_array(grown)
    if len(grown) == 0:
        return box, (None if eps is None else box.buffer(eps, join_style='mitre'))
    # Which polygons meet another: box overlaps from a tree, then the exact test with the
    # larger polygon of each pair prepared (a map's walls would otherwise be tested
    # unprepared against every polygon inside their box).
    a, b = shapely.STRtree(grown).query(grown)
    pair = a < b
    a, b = a[pair], b[pair]
    if len(a):
        size = shapely.get_num_coordinates(grown)
        swap = size[a] < size[b]
        a, b = np.where(swap, b, a), np.where(swap, a, b)
        shapely.prepare(grown[np.unique(a)])   # in place: prepared geometries answer alike
        meet = shapely.intersects(grown[a], grown[b])
        a, b = a[meet], b[meet]
    if len(a):
        grown = _united_groups(grown, a, b)
    x0, y0, x1, y1 = shapely.bounds(box)
    corners = shapely.get_coordinates(box)
    if (len(corners) == 5 and shapely.get_num_interior_rings(box) == 0
            and np.all((corners[:, 0] == x0) | (corners[:, 0] == x1))
            and np.all((corners[:, 1] == y0) | (corners[:, 1] == y1))):
        # An axis-aligned rectangle: a polygon lies in its interior when its bounds do.
        gb = shapely.bounds(grown)
        inside = (gb[:, 0] > x0) & (gb[:, 1] > y0) & (gb[:, 2] < x1) & (gb[:, 3] < y1)
    else:
        inside = shapely.contains_properly(box, grown)
    simple = inside & (shapely.get_num_interior_rings(grown) == 0) \
        & (shapely.get_type_id(grown) == 3)
    holes_ok = simple   # no two polygons meet any more
    rest = grown[~holes_ok]
    free = box.difference(shapely.union_all(rest)) if len(rest) else box
    free_tol = None if eps is None else free.buffer(eps, join_style='mitre')
    if not holes_ok.any():
        return free, free_tol
    holes = grown[holes_ok]
    out = _with_holes(free, shapely.get_exterior_ring(holes))
    if out is None:   # a hole outside every part: should not happen; be exact
        free = box.difference(shapely.union_all(grown))
        return free, (None if eps is None else free.buffer(eps, join_style='mitre'))
    if eps is None:
        return out, None
    # Growing the free space by eps shrinks each isolated hole by eps (mitre alike).
    shrunk = shapely.get_parts(shapely.buffer(holes, -eps, join_style='mitre'))
    shrunk = shrunk[(shapely.get_type_id(shrunk) == 3) & ~shapely.is_empty(shrunk)]
    out_tol = _with_holes(free_tol, shapely.get_exterior_ring(shrunk))
    if out_tol is None:
        out_tol = out.buffer(eps, join_style='mitre')
    return out, out_tol


def minus_local(free, cut):
    """
    Return ``free`` minus the polygon ``cut`` (small), redoing only what ``cut`` meets.

    The same region as ``shapely.difference(free, cut)`` for much less on a map's free
    space (one polygon of many holes): the parts ``cut`` misses stay as they are, and in a
    part it meets only the holes it meets are united with it (into one new hole). A part
    whose outer ring ``cut`` meets loses ``cut`` and those holes from its outer ring
    alone, the other holes put back. Where ``cut`` and the holes enclose a pocket of free
    space, the part is cut by ``shapely.difference`` as a whole, and so is a free space of
    fewer than ``LOCAL_MIN_VERTICES`` vertices.
    """
    if free.is_empty or cut.is_empty:
        return free
    if shapely.get_num_coordinates(free) < LOCAL_MIN_VERTICES:
        return shapely.difference(free, cut)
    parts = shapely.get_parts(free)
    x0, y0, x1, y1 = shapely.bounds(cut)
    pb = shapely.bounds(parts)
    near = np.flatnonzero((pb[:, 0] <= x1) & (pb[:, 2] >= x0) & (pb[:, 1] <= y1)
                          & (pb[:, 3] >= y0))
    shapely.prepare(cut)
    out = list(parts)
    changed = False
    for k in near[shapely.intersects(cut, parts[near])]:
        out[k] = _part_minus(parts[k], cut, (x0, y0, x1, y1))
        changed = True
    if not changed:
        return free
    pieces = shapely.get_parts(object_array(out))
    pieces = pieces[(shapely.get_type_id(pieces) == 3) & ~shapely.is_empty(pieces)]
    if not len(pieces):
        return shapely.Polygon()
    return pieces[0] if len(pieces) == 1 else shapely.multipolygons(pieces)


def _part_minus(part, cut, box):
    """Return one polygon ``part`` minus ``cut`` (see :func:`minus_local`)."""
    x0, y0, x1, y1 = box
    rings = shapely.get_rings(part)
    outer, holes = rings[0], rings[1:]
    if len(holes):
        hb = shapely.bounds(holes)
        maybe = (hb[:, 0] <= x1) & (hb[:, 2] >= x0) & (hb[:, 1] <= y1) & (hb[:, 3] >= y0)
        meet = np.zeros(len(holes), dtype=bool)
        if maybe.any():
            meet[maybe] = shapely.intersects(cut, shapely.polygons(holes[maybe]))
    else:
        meet = np.zeros(0, dtype=bool)
    lump = shapely.union_all(np.r_[object_array([cut]), shapely.polygons(holes[meet])])
    shell = shapely.polygons(outer)
    kept = holes[~meet]
    if (shapely.get_type_id(lump) == 3 and shapely.get_num_interior_rings(lump) == 0
            and shapely.contains_properly(shell, lump)):
        # Strictly inside the outer ring, no pocket: one more hole.
        return shapely.polygons(outer, holes=np.r_[kept, object_array(
            [shapely.get_exterior_ring(lump)])])
    if shapely.get_num_interior_rings(shapely.get_parts(lump)).sum() == 0:
        trimmed = shapely.difference(shell, lump)
        if not len(kept):
            return trimmed
        done = _with_holes(trimmed, kept)
        if done is not None:
            return done
    return shapely.difference(part, cut)


def _united_groups(grown, a, b):
    """
    Return ``grown`` with each group of meeting polygons (pairs ``a[i]``, ``b[i]``) united.

    The groups are the connected components of the meeting pairs; uniting each on its own
    is cheaper than one union of everything, and leaves polygons that meet no other, so
    the groups strictly inside the box become holes directly.
    """
    n = len(grown)
    count, label = connected_components(
        coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    size = np.bincount(label, minlength=count)
    out = list(grown[size[label] == 1])
    order = np.argsort(label, kind='stable')
    starts = np.flatnonzero(np.r_[True, np.diff(label[order]) != 0])
    for k, start in enumerate(starts):
        members = order[start:starts[k + 1] if k + 1 < len(starts) else n]
        if len(members) > 1:
            out.append(shapely.union_all(grown[members]))
    return object_array(out)


def _with_holes(free, exteriors):
    """Return ``free`` with the rings ``exteriors`` (inside its parts) as holes, or None."""
    parts = list(shapely.get_parts(free))
    if not parts or not len(exteriors):
        return free
    if len(parts) == 1:
        owner = np.zeros(len(exteriors), dtype=np.int64)
    else:
        probe = shapely.get_point(exteriors, 0)
        h_idx, p_idx = shapely.STRtree(object_array(parts)).query(probe,
                                                                  predicate='intersects')
        owner = np.full(len(exteriors), -1, dtype=np.int64)
        owner[h_idx] = p_idx
        if np.any(owner < 0):
            return None
    out = []
    for k, part in enumerate(parts):
        mine = exteriors[owner == k]
        if len(mine) == 0:
            out.append(part)
            continue
        rings = [part.exterior] + list(part.interiors) + list(mine)
        out.append(shapely.polygons(rings[0], holes=object_array(rings[1:])))
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)


def tiles(polygons, max_vertices: int):
    """
    Split polygons of more than ``max_vertices`` vertices into tiles; return (parts, owner).

    A tile is the polygon's intersection with one cell of a grid over its bounds, the
    cells overlapping slightly, so the tiles of one polygon cover exactly that polygon
    (their union is the polygon; they overlap only inside it). ``owner[k]`` is the index of
    the polygon tile ``k`` came from. A spatial index over the tiles prunes what an index
    over a large polygon cannot (a map's outer walls span the whole map).
    """
    polys = object_array(polygons)
    counts = shapely.get_num_coordinates(polys)
    big = np.flatnonzero(counts > max_vertices)
    if big.size == 0:
        return polys, np.arange(len(polys))
    parts, owner = [], []
    small = np.ones(len(polys), dtype=bool)
    small[big] = False
    parts.extend(polys[small])
    owner.extend(np.flatnonzero(small))
    for k in big:
        x0, y0, x1, y1 = shapely.bounds(polys[k])
        cells = max(2, int(math.ceil(counts[k] / max_vertices)))
        side = max(math.sqrt(max(x1 - x0, 1e-12) * max(y1 - y0, 1e-12) / cells), 1e-9)
        nx = max(1, int(math.ceil((x1 - x0) / side)))
        ny = max(1, int(math.ceil((y1 - y0) / side)))
        xs = np.linspace(x0, x1, nx + 1)
        ys = np.linspace(y0, y1, ny + 1)
        overlap = 1e-6 * max(x1 - x0, y1 - y0, 1.0)
        gx, gy = np.meshgrid(np.arange(nx), np.arange(ny), indexing='ij')
        gx, gy = gx.ravel(), gy.ravel()
        boxes = shapely.box(xs[gx] - overlap, ys[gy] - overlap, xs[gx + 1] + overlap,
                            ys[gy + 1] + overlap)
        cut = shapely.intersection(polys[k], boxes)
        keep = ~shapely.is_empty(cut) & (shapely.area(cut) > 0)
        for geom in cut[keep]:
            # Keep the polygonal parts only (a cut can leave lines along a cell edge).
            pieces = [p for g in shapely.get_parts(geom) for p in shapely.get_parts(g)
                      if p.geom_type == 'Polygon']
            if pieces:
                parts.append(pieces[0] if len(pieces) == 1 else shapely.MultiPolygon(pieces))
                owner.append(k)
    return object_array(parts), np.asarray(owner, dtype=np.int64)


def tiled_parts(polygons):
    """
    Return ``polygons`` with those of more than ``TILE_VERTICES`` vertices as their tiles.

    Returns ``(parts, owner)`` as :func:`tiles` does; the tiles are cached per polygon
    geometry (a map's walls are tiled once, for the checker and the pieces alike).
    """
    polygons = object_array(polygons)
    counts = shapely.get_num_coordinates(polygons) if len(polygons) else np.zeros(0)
    big = np.flatnonzero(counts > TILE_VERTICES)
    if not big.size:
        return polygons, np.arange(len(polygons))
    cached = _tile_cache.get_or_build_many(
        wkb_keys(polygons[big]),
        lambda missing: [tiles(polygons[big[i]:big[i] + 1], TILE_VERTICES)[0] for i in missing])
    # Each polygon in its place, the large ones as their runs of tiles (no loop over all).
    sizes = np.ones(len(polygons), dtype=np.int64)
    sizes[big] = [len(t) for t in cached]
    first = np.cumsum(sizes) - sizes
    owner = np.repeat(np.arange(len(polygons), dtype=np.int64), sizes)
    parts = np.empty(int(sizes.sum()), dtype=object)
    small = np.ones(len(polygons), dtype=bool)
    small[big] = False
    parts[first[small]] = polygons[small]
    for k, mine in zip(big.tolist(), cached):
        parts[first[k]:first[k] + len(mine)] = object_array(mine)
    return parts, owner
