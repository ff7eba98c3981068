"""The tests' way into the global search: as the global initialisation runs it, and its roadmap."""
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.scene import make_obstacle
from cfs_planner.core.search.astar import shortest_polyline
from cfs_planner.core.search.margins import search_excess, search_margin
from cfs_planner.core.search.roadmap import roadmap_for
import numpy as np
from path_oracle import assert_path_free
import pytest

CFG = PlannerConfig()


def length(path) -> float:
    """Return the length of a polyline (M, 2)."""
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def assert_same_way(scene, found, reference):
    """
    Assert that ``found`` (a path or None) is what ``reference`` says, and free.

    ``reference`` is a path, its length, or None for no path: both or neither are None,
    and a found path is as long (to 1e-9) and passes the independent check.
    """
    assert (found is None) == (reference is None)
    if found is not None:
        want = reference if isinstance(reference, float) else length(reference)
        assert length(found) == pytest.approx(want, rel=1e-9, abs=1e-9)
        assert_path_free(scene, found)


def search(scene):
    """Run the search as the global initialisation does (its arc excess)."""
    return shortest_polyline(scene, CFG, CollisionChecker(scene),
                             max_excess=search_excess(scene, CFG))


def search_roadmap(scene):
    """Return the (cached) roadmap :func:`search` uses for ``scene``."""
    return roadmap_for(scene, scene.robot_radius + search_margin(CFG), search_excess(scene, CFG))


def free_points(scene, rng, count):
    """Return ``count`` points drawn uniformly in the bounds where the robot is free."""
    checker = CollisionChecker(scene)
    b, out = scene.bounds, []
    while len(out) < count:
        p = (rng.uniform(b.min_x, b.max_x), rng.uniform(b.min_y, b.max_y))
        if checker.point_is_free(p):
            out.append(p)
    return out


def pairs_of(scene, rng, count):
    """Return ``count`` (start, goal) pairs of :func:`free_points`."""
    pts = free_points(scene, rng, 2 * count)
    return list(zip(pts[::2], pts[1::2]))


def random_boxes(rng, count, x_high, size_high):
    """Return ``count`` boxes at random in [1, x_high] x [1, 8], sides up to ``size_high``."""
    boxes = []
    for k in range(count):
        x, y = rng.uniform(1, x_high), rng.uniform(1, 8)
        w, h = rng.uniform(0.3, size_high), rng.uniform(0.3, size_high)
        boxes.append(make_obstacle(k + 1, [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]))
    return boxes
