"""
The node's RViz markers (visualization_msgs/MarkerArray), built from core values.

DELETEALL first, then one LINE_LIST per group of outlines (static obstacles, topic
obstacles, convex pieces or circles of the obstacle model), the path, the start and the
goal, so ten thousand obstacles stay a handful of markers.
"""
from typing import Optional, Sequence

from builtin_interfaces.msg import Duration
from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.ros.convert import IDENTITY, Quat
from geometry_msgs.msg import Point, Quaternion
import numpy as np
from visualization_msgs.msg import Marker, MarkerArray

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


def plan_markers(snap, scene, path, stamp):
    """
    Return the markers of a plan made from ``snap``, and a warning or None.

    The convex pieces (or circles) come from the core's obstacle model of ``scene``; when
    it cannot be built the outlines and the path are drawn without them.
    """
    model, warning = None, None
    if scene is not None:
        try:
            model = build_obstacle_model(scene, snap.settings.config)
        except ValueError as err:
            warning = f'markers: no convex pieces: {err}'
    return marker_array(snap.settings.frame_id, stamp, snap.static, snap.dynamic, model, path,
                        snap.start, snap.goal, snap.goal_orientation), warning
