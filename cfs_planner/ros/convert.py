"""
Messages to core values and back: the node's conversions, with no planning in them.

Inputs are checked here (finite numbers, sane magnitudes, usable quaternions) and refused
with :class:`~cfs_planner.core.scene.SceneError` naming the field and the problem; the
Path is built from core values only (markers and diagnostics have modules of their own).
"""
import math
from typing import Iterable, Optional, Tuple

from cfs_planner.core.scene import MAX_COORDINATE, SceneError
from cfs_planner.ros.path_wire import path_yaws
from geometry_msgs.msg import PoseStamped, Quaternion
from nav_msgs.msg import Path
import numpy as np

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


def check_frame(header, frame_id: str) -> None:
    """Raise SceneError when ``header`` names a frame other than ``frame_id`` (no TF)."""
    frame = header.frame_id.lstrip('/')
    if frame and frame != frame_id:
        raise SceneError(f'frame_id {header.frame_id!r} is not the planning frame '
                         f'{frame_id!r} (no TF lookup is done)')


def pose_xy(header, pose, frame_id: str, bounds, what: str) -> Tuple[float, float]:
    """Return ``(x, y)`` of a pose in ``frame_id`` inside ``bounds``; else raise SceneError."""
    check_frame(header, frame_id)
    xy = position_xy(pose.position, f'{what} position')
    quaternion(pose.orientation, f'{what} orientation')
    if not bounds.contains(xy):
        raise SceneError(f'[{xy[0]:g}, {xy[1]:g}] lies outside the bounds {bounds.as_list()}')
    return xy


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


def goal_orientation(q) -> Tuple[Quat, str, str]:
    """
    Return a goal's unit orientation, and a note for the log and its level ('' for none).

    A zero quaternion (no orientation) is taken as the identity (a warning); a non-unit one
    is normalised (info). Non-finite components raise SceneError, as :func:`quaternion`.
    """
    unit, normalised = quaternion(q)
    if unit is None:
        return IDENTITY, ('zero quaternion (no orientation); the goal keeps the identity '
                          'orientation'), 'warning'
    if normalised:
        return unit, 'orientation quaternion was not unit length; normalised it', 'info'
    return unit, '', ''


def yaw_of(q: Quat) -> float:
    """Yaw (rotation about z) of a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Return a geometry_msgs Quaternion rotating by ``yaw`` about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def path_message(path: np.ndarray, frame_id: str, stamp,
                 goal_orientation: Optional[Quat] = None) -> Path:
    """
    Build a nav_msgs/Path with one pose per waypoint, oriented along the path.

    An empty ``path`` gives an empty Path (the "do not follow anything" message). The node
    publishes the same Path serialised by :func:`cfs_planner.ros.path_wire.path_bytes`;
    this form serves the services and the tests.
    """
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    yaws = path_yaws(path).tolist()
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
