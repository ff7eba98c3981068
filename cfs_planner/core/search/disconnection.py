"""
The proof that no path joins start and goal, when the search finds none.

The search keeps a margin beyond the radius, so its failure alone proves nothing; this
test decides on a free space that contains the true one.
"""
from cfs_planner.core.geometry.offset import MAX_QUAD_SEGS
from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.geometry.region import box_minus_union
import numpy as np
import shapely


def provably_disconnected(scene) -> bool:
    """
    Tell whether no path can join start and goal (a proof, not a search).

    True when they lie in different parts of a free space that contains the true one. That
    free space is the bounds shrunk by the robot radius minus the obstacles grown by
    it with inscribed round corners (GEOS puts the arc vertices on the true circle, so the
    grown polygons lie inside the true ones), grown by a float tolerance. A True answer is
    a proof; a False one only says that the search may still find a way.
    """
    b = scene.bounds
    r = float(scene.robot_radius)
    eps = 1e-9 * max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
    if b.min_x + r > b.max_x - r or b.min_y + r > b.max_y - r:
        return True
    box = shapely.box(b.min_x + r - eps, b.min_y + r - eps, b.max_x - r + eps,
                      b.max_y - r + eps)
    polys = object_array(ob.polygon for ob in scene.obstacles)
    if len(polys) == 0:
        return False
    grown = shapely.buffer(polys, r, quad_segs=MAX_QUAD_SEGS) if r > 0 else polys
    grown = shapely.buffer(grown, -eps, join_style='mitre', mitre_limit=10.0)
    free = box_minus_union(box, grown[~shapely.is_empty(grown)])
    parts = shapely.get_parts(free)
    if len(parts) == 0:
        return True
    ends = shapely.points([scene.start, scene.goal])
    inside = [np.flatnonzero(shapely.covers(parts, p)) for p in ends]
    if inside[0].size == 0 or inside[1].size == 0:
        return False   # an end on the boundary of a part (float noise): no proof
    return not np.intersect1d(inside[0], inside[1]).size
