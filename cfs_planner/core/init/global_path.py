"""The global initialisation: the search's shortest polyline, fitted to the waypoints."""
from typing import Optional

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.init.resample import reduce_corners, resample_keep_corners
from cfs_planner.core.search.astar import shortest_polyline
from cfs_planner.core.search.margins import search_excess
import numpy as np


def global_init(scene, num_waypoints: int, config=None,
                checker: Optional[CollisionChecker] = None) -> Optional[np.ndarray]:
    """
    Return the global initial path (start, interior points, goal), or None.

    None means no path exists at the search inflation (start and goal lie in different
    free components, or the start or goal is not free). The result has
    ``num_waypoints + 2`` rows unless the shortest polyline has more corners than
    ``num_waypoints`` and dropping them (flattest first, see :func:`reduce_corners`) would
    collide: then the corners that must stay are kept and the path is longer (see
    :func:`resample_keep_corners`). Its segments keep ``robot_radius + search_margin``
    from every obstacle, except legs to a start or goal that is itself closer than that
    (those are checked exactly, as are the segments that replace dropped corners).
    """
    if checker is None:
        checker = CollisionChecker(scene)
    poly = shortest_polyline(scene, config, checker, max_excess=search_excess(scene, config))
    if poly is None:
        return None
    return resample_keep_corners(reduce_corners(poly, num_waypoints, checker), num_waypoints)
