"""
The exact Euclidean shortest path among the polygons: extremitypathfinder's visibility graph.

The lower bound on length that the benchmark's ratios use.
"""
import time
from typing import Optional

from cfs_planner.benchmark.baselines import inner_box, Method, MethodResult
from cfs_planner.benchmark.slsqp import grown_pieces
from cfs_planner.core.collision import CollisionChecker
import numpy as np
import shapely
from shapely.geometry import Point, Polygon


# Shrink of the free space for the library's second try on degenerate (touching) geometry.
SHRINK = 1e-7


def circumscribed_free_space(scene, sides: int = 32):
    """
    Return the free space, each disc-grown obstacle replaced by a circumscribing polygon.

    For radius 0 this is exact. For a disc robot the grown pieces (:func:`grown_pieces`)
    have edges tangent to the exact rounded obstacle, so a path around them is safe and
    at most a factor ``1 / cos(pi / sides)`` (0.5 % of the radius per corner at 32) longer
    than optimal.
    """
    box = shapely.box(*inner_box(scene))
    if not scene.obstacles:
        return box
    r = float(scene.robot_radius)
    polys = [Polygon(p) for ob in scene.obstacles for p in grown_pieces(ob.polygon, r, sides)]
    return box.difference(shapely.union_all(polys))


class ExactVisibility(Method):
    """The exact Euclidean shortest path: extremitypathfinder's visibility graph."""

    name = 'exact_vg'
    label = 'exact visibility graph (extremitypathfinder)'
    requires = ('extremitypathfinder',)

    def __init__(self, max_vertices: Optional[int] = 1500, sides: int = 32):
        self.max_vertices = max_vertices
        self.sides = sides

    def run(self, scene) -> MethodResult:
        """Build the free space, store and prepare the map, query start -> goal (all timed)."""
        t0 = time.perf_counter()
        checker = CollisionChecker(scene)
        for what, p in (('start', scene.start), ('goal', scene.goal)):
            problem = checker.point_collision(p)
            if problem:
                return MethodResult(False, None, f'{what} not free: {problem}')
        free = circumscribed_free_space(scene, self.sides)
        part = None
        for g in getattr(free, 'geoms', [free]):
            if isinstance(g, Polygon) and g.covers(Point(scene.start)):
                part = g
                break
        if part is None or not part.covers(Point(scene.goal)):
            return MethodResult(False, None, 'no path: start and goal are not connected',
                                extra={'geometry_s': time.perf_counter() - t0})
        # the library wants no repeated or collinear vertices: simplify by 0 drops them
        part = shapely.orient_polygons(shapely.simplify(part, 0.0))
        vertices = _vertex_count(part)
        t1 = time.perf_counter()
        if self.max_vertices and vertices > self.max_vertices:
            return MethodResult(False, None, f'skipped: {vertices} vertices exceed the cap of '
                                f'{self.max_vertices} (its preparation grows about as n^1.9)',
                                timed_out=True, extra={'geometry_s': t1 - t0,
                                                       'vertices': vertices, 'skipped': True})
        retried = None
        try:
            env, t2, path, length = _store_and_query(part, scene)
        except Exception as exc:  # noqa: BLE001 - a library failure is a result, not a crash
            # Touching obstacles leave pinch points and zero-width slits that the library's
            # visibility test cannot handle: retry once on the free space shrunk by a hair.
            shrunk = _component(part.buffer(-SHRINK, join_style='mitre'), scene)
            if shrunk is None:
                return MethodResult(False, None, f'library error: {type(exc).__name__}: {exc}',
                                    extra={'geometry_s': t1 - t0, 'vertices': vertices})
            retried = f'{type(exc).__name__}: {exc}'
            try:
                env, t2, path, length = _store_and_query(shrunk, scene)
            except Exception as exc2:  # noqa: BLE001
                return MethodResult(False, None,
                                    f'library error: {type(exc2).__name__}: {exc2} (after '
                                    f'retrying on the free space shrunk by {SHRINK:g})',
                                    extra={'geometry_s': t1 - t0, 'vertices': vertices})
        t3 = time.perf_counter()
        extra = {'geometry_s': t1 - t0, 'prepare_s': t2 - t1, 'query_s': t3 - t2,
                 'vertices': vertices}
        if retried:
            extra['retried_after'] = retried
        if not path or length is None:
            return MethodResult(False, None, 'no path found', extra=extra)
        extra['length'] = float(length)
        return MethodResult(True, np.asarray(path, dtype=float), 'ok', extra=extra)


def _vertex_count(polygon) -> int:
    return int(len(polygon.exterior.coords) - 1
               + sum(len(h.coords) - 1 for h in polygon.interiors))


def _component(geometry, scene) -> Optional[Polygon]:
    """Return the polygon of ``geometry`` that holds start and goal (within 1e-6), or None."""
    start, goal = Point(scene.start), Point(scene.goal)
    for g in getattr(geometry, 'geoms', [geometry]):
        if (isinstance(g, Polygon) and g.distance(start) <= 1e-6
                and g.distance(goal) <= 1e-6):
            return shapely.orient_polygons(shapely.simplify(g, 0.0))
    return None


def _store_and_query(part, scene):
    from extremitypathfinder import PolygonEnvironment
    boundary = np.asarray(part.exterior.coords)[:-1]
    holes = [np.asarray(h.coords)[:-1] for h in part.interiors]
    env = PolygonEnvironment()
    env.store(boundary, holes, validate=False)      # store() also prepares the graph
    t2 = time.perf_counter()
    path, length = env.find_shortest_path(scene.start, scene.goal, verify=False)
    return env, t2, path, length
