"""Boolean regions: a box minus the union of many polygons, fast for fields of obstacles."""
from cfs_planner.core.geometry.polygon import object_array
import numpy as np
import shapely


def box_minus_union(box, grown):
    """
    Return ``box`` minus the union of the ``grown`` polygons (a shapely geometry).

    Only groups of grown polygons that touch each other or the box boundary go through
    boolean overlay; an isolated polygon strictly inside the box becomes a hole directly
    (the common case in a field of separate obstacles, and much faster).
    """
    grown = object_array(grown)
    if len(grown) == 0:
        return box
    tree = shapely.STRtree(grown)
    a, b = tree.query(grown, predicate='intersects')
    n = len(grown)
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
    alone = np.bincount(a, minlength=n) == 1  # intersects only itself
    holes_ok = simple & alone
    rest = grown[~holes_ok]
    free = box.difference(shapely.union_all(rest)) if len(rest) else box
    if not holes_ok.any():
        return free
    holes = grown[holes_ok]
    parts = list(shapely.get_parts(free))
    if not parts:
        return free
    if len(parts) == 1:
        owner = np.zeros(len(holes), dtype=np.int64)
    else:
        probe = shapely.get_point(shapely.get_exterior_ring(holes), 0)
        h_idx, p_idx = shapely.STRtree(object_array(parts)).query(probe,
                                                                  predicate='intersects')
        owner = np.full(len(holes), -1, dtype=np.int64)
        owner[h_idx] = p_idx
        if np.any(owner < 0):  # a hole outside every part: should not happen; be exact
            return box.difference(shapely.union_all(grown))
    exteriors = shapely.get_exterior_ring(holes)
    out = []
    for k, part in enumerate(parts):
        mine = exteriors[owner == k]
        if len(mine) == 0:
            out.append(part)
            continue
        rings = [part.exterior] + list(part.interiors) + list(mine)
        out.append(shapely.polygons(rings[0], holes=object_array(rings[1:])))
    return out[0] if len(out) == 1 else shapely.MultiPolygon(out)
