"""The tests' way into the global search: as the global initialisation runs it, and its roadmap."""
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.search.astar import shortest_polyline
from cfs_planner.core.search.margins import search_excess, search_margin
from cfs_planner.core.search.roadmap import roadmap_for
import numpy as np

CFG = PlannerConfig()


def length(path) -> float:
    """Return the length of a polyline (M, 2)."""
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def search(scene):
    """Run the search as the global initialisation does (its arc excess)."""
    return shortest_polyline(scene, CFG, CollisionChecker(scene),
                             max_excess=search_excess(scene, CFG))


def search_roadmap(scene):
    """Return the (cached) roadmap :func:`search` uses for ``scene``."""
    return roadmap_for(scene, scene.robot_radius + search_margin(CFG), search_excess(scene, CFG))
