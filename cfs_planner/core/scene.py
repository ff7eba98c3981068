"""
The planning problem: a closed rectangle, polygon obstacles, a start, a goal, a disc robot.

Every :class:`Scene` is valid once built: bad numbers and bad polygons raise
:class:`SceneError` with a message that names the obstacle (or field) and the problem.
No ROS here; the node, the command line and the scene files all build scenes through
:func:`make_obstacle` and :class:`Scene`.
"""
from dataclasses import dataclass, field, replace
import math
from typing import Iterable, Optional, Sequence, Tuple, Union

from cfs_planner.core.cache import bounded_cache
from cfs_planner.core.shapely_calls import area as _area, bounds as _bounds, \
    is_valid as _is_valid, normalize as _normalize, polygons as _polygons_of
import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.validation import explain_validity

# Coordinates beyond this magnitude (metres) are refused: squares of them would overflow
# the solver's arithmetic long before any real map is that large.
MAX_COORDINATE = 1e6

Point = Tuple[float, float]
Geometry = Union[Polygon, MultiPolygon]

# Up to this many polygons' bounds, their area noise is computed in Python (_area_noise).
FEW_BOUNDS = 32

# Obstacle tuples that passed a scene's checks (BoundedCache.check_once: by identity): a
# map's later plans pass the same tuple, and checking its obstacles again took 5 of the 8 us
# of a warehouse scene (108 obstacles). An Obstacle is frozen and holds an int id and an
# immutable shapely geometry: the tuple still passes.
_checked_obstacles = bounded_cache('checked obstacle tuples', 8)


class SceneError(ValueError):
    """A scene, obstacle or pose that cannot be planned on; the message says which and why."""


def _finite_point(value, what: str) -> Point:
    if type(value) is tuple and len(value) == 2:
        x, y = value
        # Two floats in range (False for NaN) are the answer as they are, in a tenth of the
        # time of the general path (a plan's start and goal).
        if type(x) is float and type(y) is float \
                and abs(x) <= MAX_COORDINATE and abs(y) <= MAX_COORDINATE:
            return value
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise SceneError(f'{what}: expected two numbers [x, y], got {value!r}') from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise SceneError(f'{what}: coordinates must be finite, got [{x}, {y}]')
    if abs(x) > MAX_COORDINATE or abs(y) > MAX_COORDINATE:
        raise SceneError(f'{what}: coordinates beyond ±{MAX_COORDINATE:g} are not supported, '
                         f'got [{x:g}, {y:g}]')
    return (x, y)


@dataclass(frozen=True)
class Bounds:
    """The closed rectangle the robot stays in (the seed's assumption 2)."""

    min_x: float
    min_y: float
    max_x: float
    max_y: float

    def __post_init__(self):
        lo = _finite_point((self.min_x, self.min_y), 'bounds min')
        hi = _finite_point((self.max_x, self.max_y), 'bounds max')
        if not (lo[0] < hi[0] and lo[1] < hi[1]):
            raise SceneError(f'bounds: min must be below max on both axes, got min '
                             f'[{lo[0]:g}, {lo[1]:g}] and max [{hi[0]:g}, {hi[1]:g}]')
        object.__setattr__(self, 'min_x', lo[0])
        object.__setattr__(self, 'min_y', lo[1])
        object.__setattr__(self, 'max_x', hi[0])
        object.__setattr__(self, 'max_y', hi[1])

    def as_list(self):
        """``[min_x, min_y, max_x, max_y]``, the node's parameter form."""
        return [self.min_x, self.min_y, self.max_x, self.max_y]

    def contains(self, point: Sequence[float]) -> bool:
        """Tell whether the point lies in the closed rectangle."""
        return (self.min_x <= point[0] <= self.max_x) and (self.min_y <= point[1] <= self.max_y)

    @property
    def polygon(self) -> Polygon:
        """Return the rectangle as a shapely polygon."""
        return shapely.box(self.min_x, self.min_y, self.max_x, self.max_y)


@dataclass(frozen=True)
class Obstacle:
    """
    One obstacle: an id and a valid polygonal region of positive area.

    Build it with :func:`make_obstacle`, which accepts raw vertex lists.
    ``repaired`` is True when a self-intersecting ring was made valid.
    """

    id: int  # noqa: A003 (the message field is called id too)
    polygon: Geometry
    repaired: bool = False

    def __post_init__(self):
        if not isinstance(self.polygon, (Polygon, MultiPolygon)):
            raise SceneError(f'obstacle {self.id}: expected a polygon, '
                             f'got {type(self.polygon).__name__}')
        if self.polygon.is_empty or not self.polygon.is_valid or self.polygon.area <= 0:
            raise SceneError(f'obstacle {self.id}: polygon must be valid with positive area')

    @classmethod
    def of_valid(cls, oid: int, polygon: Geometry) -> 'Obstacle':
        """Return an Obstacle of a polygon already found valid, non-empty, of positive area."""
        # The checks of __post_init__ again would cost more than the rest of reading a
        # small scene file's obstacles (see try_make_obstacles).
        ob = object.__new__(cls)
        object.__setattr__(ob, 'id', oid)
        object.__setattr__(ob, 'polygon', polygon)
        object.__setattr__(ob, 'repaired', False)
        return ob

    def rings(self):
        """Return the exterior rings as (k, 2) arrays without the closing point."""
        parts = self.polygon.geoms if isinstance(self.polygon, MultiPolygon) else [self.polygon]
        return [np.asarray(p.exterior.coords)[:-1] for p in parts]


def _area_noise(bounds):
    """
    Return the area noise of polygons with these bounds (4,) or (K, 4).

    An area this small next to the polygon's extent is rounding noise of collinear points.
    """
    if type(bounds) is np.ndarray and bounds.ndim == 2 and len(bounds) <= FEW_BOUNDS:
        # A few polygons' bounds (a scene file's obstacles), in Python floats: the same
        # differences, larger one, floor and square as the numpy form below (bounds of
        # polygons are finite, each difference >= +0).
        noise = []
        for x0, y0, x1, y1 in bounds.tolist():
            w, h = x1 - x0, y1 - y0
            if not (w >= 0.0 and h >= 0.0):     # NaN (an empty polygon's): the numpy form
                break
            e = w if w >= h else h
            e = e if e > 1e-300 else 1e-300
            noise.append(1e-12 * (e * e))
        else:
            return np.array(noise)
    b = np.asarray(bounds, dtype=float)
    extent = np.maximum(np.maximum(b[..., 2] - b[..., 0], b[..., 3] - b[..., 1]), 1e-300)
    return 1e-12 * extent ** 2


def _distinct(pts: list) -> list:
    """Return the points without repeated consecutive ones and without the closing point."""
    distinct = []
    for p in pts:
        if not distinct or p != distinct[-1]:
            distinct.append(p)
    if len(distinct) > 1 and distinct[0] == distinct[-1]:
        distinct.pop()
    return distinct


def try_make_obstacles(items) -> list:
    """
    Return :func:`make_obstacle` of many ``(id, points)`` at once, or None for some.

    ``points`` are lists of ``(float, float)``. Each result is the Obstacle that
    :func:`make_obstacle` returns for the item (without ``repair``), or None where it would
    raise or repair: the caller asks it then, for its message. One vectorised validity and
    area test of all the polygons instead of several GEOS calls per obstacle (half of a
    small scene file's reading).
    """
    out = [None] * len(items)
    keep, rings = [], []
    ends = [0]            # where each closed ring begins in the coordinates, and the end
    for k, (oid, points) in enumerate(items):
        if type(oid) is not int:
            continue
        distinct = _distinct(points)
        if len(distinct) >= 3 and len(set(distinct)) >= 3:
            keep.append(k)
            rings.append(distinct)
            ends.append(ends[-1] + len(distinct) + 1)
    if not keep:
        return out
    # The rings closed, as one coordinate array and its offsets: one shapely call makes all
    # the polygons (the same coordinates as linearrings and polygons, in a third of the time).
    xy = np.array([p for r in rings for p in r + r[:1]], dtype=float).reshape(-1, 2)
    if not np.abs(xy).max() <= MAX_COORDINATE:      # also False for NaN
        return out
    polys = _polygons_of(xy, np.array(ends, dtype=np.int64), np.arange(len(rings) + 1))
    noise = _area_noise(_bounds(polys))
    area = _area(polys)
    ok = _is_valid(polys) & (area > noise) & (area < math.inf)
    # A valid polygon lies in its convex hull: the hull's area (make_obstacle's test) is
    # above the noise where the polygon's is well above; it is computed for the rest only.
    near = ok & (area <= 2.0 * noise)
    if near.any():
        ok[near] = shapely.area(shapely.convex_hull(polys[near])) > noise[near]
    if not ok.all():
        keep, polys = [keep[i] for i in np.flatnonzero(ok).tolist()], polys[ok]
    for k, poly in zip(keep, _normalize(polys).tolist()):
        out[k] = Obstacle.of_valid(items[k][0], poly)   # valid, area > noise >= 0
    return out


def make_obstacle(obstacle_id, points: Iterable, repair: bool = False) -> Obstacle:
    """
    Validate raw vertices (either orientation, closed or open ring) into an Obstacle.

    Raises SceneError for fewer than 3 distinct vertices, non-finite or huge coordinates,
    zero area and, unless ``repair`` is set, self-intersection. With ``repair`` a
    self-intersecting ring is made valid with shapely's ``make_valid`` (its polygonal parts).
    """
    try:
        oid = int(obstacle_id)
    except (TypeError, ValueError):
        raise SceneError(f'obstacle id must be an integer, got {obstacle_id!r}') from None
    name = f'obstacle {oid}'
    try:
        raw = list(points)
    except TypeError:
        raise SceneError(f'{name}: points must be a list of [x, y] pairs') from None
    pts = [_finite_point(p, f'{name} vertex {i}') for i, p in enumerate(raw)]
    distinct = _distinct(pts)
    if len(set(distinct)) < 3:
        raise SceneError(f'{name}: needs at least 3 distinct vertices, got {len(set(distinct))}')
    poly = Polygon(distinct)
    if poly.convex_hull.area <= _area_noise(poly.bounds):
        raise SceneError(f'{name}: polygon has zero area (its vertices are collinear)')
    repaired = False
    if not poly.is_valid:
        if not repair:
            raise SceneError(f'{name}: polygon is not simple ({explain_validity(poly)})')
        fixed = shapely.make_valid(poly)
        parts = [g for g in getattr(fixed, 'geoms', [fixed])
                 if isinstance(g, (Polygon, MultiPolygon)) and g.area > 0]
        if not parts:
            raise SceneError(f'{name}: polygon has zero area after repair')
        poly = shapely.union_all(parts)
        repaired = True
    if poly.area <= _area_noise(poly.bounds) or not math.isfinite(poly.area):
        raise SceneError(f'{name}: polygon has zero area (its parts cancel out)')
    return Obstacle(oid, shapely.normalize(poly), repaired)


def _check_obstacles(obstacles: tuple) -> None:
    """Raise SceneError unless every item is an Obstacle and no id appears twice."""
    seen = set()
    for ob in obstacles:
        if not isinstance(ob, Obstacle):
            raise SceneError(f'obstacles: expected Obstacle, got {type(ob).__name__}')
        if ob.id in seen:
            raise SceneError(f'obstacle {ob.id}: id appears more than once')
        seen.add(ob.id)


@dataclass(frozen=True)
class Scene:
    """A planning problem. Construction validates it (raises SceneError)."""

    bounds: Bounds
    start: Point
    goal: Point
    obstacles: Tuple[Obstacle, ...] = ()
    robot_radius: float = 0.0
    frame_id: str = 'map'
    name: Optional[str] = field(default=None, compare=False)

    def __post_init__(self):
        if not isinstance(self.bounds, Bounds):
            raise SceneError('bounds: expected a Bounds')
        start = _finite_point(self.start, 'start')
        goal = _finite_point(self.goal, 'goal')
        for what, p in (('start', start), ('goal', goal)):
            if not self.bounds.contains(p):
                raise SceneError(f'{what}: [{p[0]:g}, {p[1]:g}] lies outside the bounds '
                                 f'{self.bounds.as_list()}')
        try:
            radius = float(self.robot_radius)
        except (TypeError, ValueError):
            raise SceneError(
                f'robot_radius: expected a number, got {self.robot_radius!r}') from None
        if not math.isfinite(radius) or radius < 0:
            raise SceneError(f'robot_radius: must be a finite number >= 0, got {radius}')
        obstacles = tuple(self.obstacles)
        _checked_obstacles.check_once(obstacles, _check_obstacles)
        object.__setattr__(self, 'start', start)
        object.__setattr__(self, 'goal', goal)
        object.__setattr__(self, 'robot_radius', radius)
        object.__setattr__(self, 'obstacles', obstacles)

    def replace(self, **changes) -> 'Scene':
        """Return a validated copy with some fields changed."""
        return replace(self, **changes)
