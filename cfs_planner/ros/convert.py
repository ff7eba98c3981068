"""
Messages to core values and back: the node's conversions, with no planning in them.

Inputs are checked here (finite numbers, sane magnitudes, usable quaternions) and refused
with :class:`~cfs_planner.core.scene.SceneError` naming the field and the problem; outputs
(Path, MarkerArray, DiagnosticArray) are built from core values only.
"""
import math
from typing import Dict, Iterable, Optional, Sequence, Tuple

from builtin_interfaces.msg import Duration
from cfs_planner.core.scene import MAX_COORDINATE, SceneError
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from nav_msgs.msg import Path
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

# A quaternion whose norm differs from 1 by more than this is normalised (and reported).
QUATERNION_TOLERANCE = 1e-3
# Below this norm a quaternion carries no orientation at all.
QUATERNION_ZERO = 1e-9

Quat = Tuple[float, float, float, float]  # x, y, z, w
IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)


def _number(value, what: str) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise SceneError(f'{what}: must be finite, got {v}')
    if abs(v) > MAX_COORDINATE:
        raise SceneError(f'{what}: beyond ±{MAX_COORDINATE:g} is not supported, got {v:g}')
    return v


def position_xy(position, what: str = 'position') -> Tuple[float, float]:
    """Return ``(x, y)`` of a geometry_msgs Point; z is ignored (the planner is planar)."""
    return (_number(position.x, f'{what}.x'), _number(position.y, f'{what}.y'))


def polygon_points(points: Iterable) -> list:
    """
    Return the vertices of a geometry_msgs Polygon as ``[(x, y), ...]`` (unchecked).

    The core's :func:`~cfs_planner.core.scene.make_obstacle` does the checking, so its
    messages (naming the obstacle and vertex) reach the log unchanged.
    """
    return [(float(p.x), float(p.y)) for p in points]


def quaternion(q, what: str = 'orientation') -> Tuple[Optional[Quat], bool]:
    """
    Check a geometry_msgs Quaternion.

    Returns ``(unit quaternion, was_normalised)``; ``(None, False)`` for a zero
    quaternion (no orientation given). Raises SceneError for non-finite components.
    """
    values = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in values):
        raise SceneError(f'{what}: quaternion must be finite, got {list(values)}')
    norm = math.sqrt(sum(v * v for v in values))
    if norm < QUATERNION_ZERO:
        return None, False
    unit = tuple(v / norm for v in values)
    return unit, abs(norm - 1.0) > QUATERNION_TOLERANCE


def yaw_of(q: Quat) -> float:
    """Yaw (rotation about z) of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Return a geometry_msgs Quaternion rotating by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def path_yaws(path: np.ndarray, goal_yaw: Optional[float] = None) -> list:
    """
    Heading of each waypoint: the yaw of the segment ahead.

    A zero-length segment keeps the heading before it; the last point takes ``goal_yaw``
    (the goal's orientation) or, when None, the heading of the last segment.
    """
    n = len(path)
    yaws = []
    previous = 0.0
    for i in range(n - 1):
        d = path[i + 1] - path[i]
        if np.hypot(d[0], d[1]) > 1e-12:
            previous = math.atan2(d[1], d[0])
        yaws.append(previous)
    if n:
        if goal_yaw is None:
            # the first non-degenerate heading when every segment is degenerate
            goal_yaw = previous
        yaws.append(goal_yaw)
    return yaws


def path_message(path: np.ndarray, frame_id: str, stamp,
                 goal_orientation: Optional[Quat] = None) -> Path:
    """
    Build a nav_msgs/Path with one pose per waypoint, oriented along the path.

    An empty ``path`` gives an empty Path (the "do not follow anything" message).
    """
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    yaws = path_yaws(path)
    for i, (p, yaw) in enumerate(zip(path, yaws)):
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x = float(p[0])
        pose.pose.position.y = float(p[1])
        if i == len(path) - 1 and goal_orientation is not None:
            x, y, z, w = goal_orientation
            pose.pose.orientation = Quaternion(x=x, y=y, z=z, w=w)
        else:
            pose.pose.orientation = quaternion_from_yaw(yaw)
        msg.poses.append(pose)
    return msg


def path_points(msg: Path) -> np.ndarray:
    """Return the (M, 2) waypoints of a nav_msgs/Path (scenario publisher, tests)."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses],
                    dtype=float).reshape(-1, 2)


def diagnostic_array(name: str, level: bytes, message: str, values: Dict[str, object],
                     stamp, hardware_id: str = '') -> DiagnosticArray:
    """Wrap one DiagnosticStatus (``level`` e.g. DiagnosticStatus.OK) in an array."""
    status = DiagnosticStatus()
    status.level = level
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [status]
    return msg


def diagnostic_values(msg: DiagnosticArray) -> Dict[str, str]:
    """Return the key values of the first status of a DiagnosticArray as a dict."""
    return {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}


# Marker colours (r, g, b, a).
_COLOURS = {
    'static': (0.35, 0.35, 0.35, 1.0),
    'obstacles': (0.85, 0.15, 0.15, 1.0),
    'pieces': (1.0, 0.6, 0.0, 0.8),
    'circles': (1.0, 0.6, 0.0, 0.35),
    'path': (0.1, 0.7, 0.2, 1.0),
    'start': (0.1, 0.3, 0.9, 1.0),
    'goal': (0.9, 0.7, 0.0, 1.0),
}
_LINE_WIDTH = 0.04


def _marker(ns: str, marker_id: int, kind: int, frame_id: str, stamp) -> Marker:
    m = Marker()
    m.header.frame_id = frame_id
    m.header.stamp = stamp
    m.ns = ns
    m.id = marker_id
    m.type = kind
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    r, g, b, a = _COLOURS[ns]
    m.color.r, m.color.g, m.color.b, m.color.a = r, g, b, a
    m.lifetime = Duration()
    return m


def _edges(rings) -> np.ndarray:
    """Return the (2E, 2) endpoints of every edge of closed ``rings`` (LINE_LIST order)."""
    pieces = []
    for ring in rings:
        ring = np.asarray(ring, dtype=float).reshape(-1, 2)
        if len(ring) >= 2:
            nxt = np.roll(ring, -1, axis=0)
            pieces.append(np.stack([ring, nxt], axis=1).reshape(-1, 2))
    return np.vstack(pieces) if pieces else np.zeros((0, 2))


def _line_list(ns: str, points: np.ndarray, frame_id: str, stamp, z: float) -> Marker:
    m = _marker(ns, 0, Marker.LINE_LIST, frame_id, stamp)
    m.scale.x = _LINE_WIDTH
    m.points = [Point(x=x, y=y, z=z) for x, y in points.tolist()]
    return m


def _circle(centre, radius: float, sides: int = 16) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    return np.column_stack([centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)])


def marker_array(frame_id: str, stamp, static_obstacles: Sequence = (),
                 obstacles: Sequence = (), model=None, path: Optional[np.ndarray] = None,
                 start: Optional[Sequence[float]] = None,
                 goal: Optional[Sequence[float]] = None,
                 goal_orientation: Optional[Quat] = None) -> MarkerArray:
    """
    Build the RViz markers: DELETEALL, obstacles, pieces or circles, path, start, goal.

    ``static_obstacles`` and ``obstacles`` are core Obstacles (grey and red outlines);
    ``model`` an :class:`~cfs_planner.core.obstacles.model.ObstacleModel` (convex pieces, or the
    circle model's circles, as orange outlines). Each group of outlines is ONE LINE_LIST
    marker, so ten thousand obstacles stay a handful of markers.
    """
    out = MarkerArray()
    clear = Marker()
    clear.header.frame_id = frame_id
    clear.header.stamp = stamp
    clear.action = Marker.DELETEALL
    out.markers.append(clear)
    for ns, group in (('static', static_obstacles), ('obstacles', obstacles)):
        edges = _edges(ring for ob in group for ring in ob.rings())
        if len(edges):
            out.markers.append(_line_list(ns, edges, frame_id, stamp, 0.0))
    if model is not None and model.num_pieces:
        pieces, circles = [], []
        for p in range(model.num_pieces):
            ring = model.piece(p)
            radius = float(model.radii[p])
            if len(ring) == 1 and radius > 0:
                circles.append(_circle(ring[0], radius))
            elif len(ring) >= 2:
                pieces.append(ring)
        for ns, rings in (('pieces', pieces), ('circles', circles)):
            if rings:
                out.markers.append(_line_list(ns, _edges(rings), frame_id, stamp, 0.01))
    if path is not None and len(path):
        m = _marker('path', 0, Marker.LINE_STRIP, frame_id, stamp)
        m.scale.x = _LINE_WIDTH * 1.5
        m.points = [Point(x=float(x), y=float(y), z=0.02) for x, y in np.asarray(path)]
        out.markers.append(m)
    if start is not None:
        m = _marker('start', 0, Marker.SPHERE, frame_id, stamp)
        m.pose.position.x, m.pose.position.y = float(start[0]), float(start[1])
        m.scale.x = m.scale.y = m.scale.z = 0.2
        out.markers.append(m)
    if goal is not None:
        m = _marker('goal', 0, Marker.ARROW, frame_id, stamp)
        m.pose.position.x, m.pose.position.y = float(goal[0]), float(goal[1])
        x, y, z, w = goal_orientation or IDENTITY
        m.pose.orientation = Quaternion(x=x, y=y, z=z, w=w)
        m.scale.x, m.scale.y, m.scale.z = 0.4, 0.08, 0.08
        out.markers.append(m)
    return out
