"""
A nav_msgs/Path serialised with numpy, for publishing dense paths without per-pose Python.

rclpy builds and serialises a Path pose by pose in Python: about 40 us a pose, so a 60 m
route at a pose every 5 cm (1200 poses) cost the node tens of milliseconds per plan.
:func:`path_bytes` writes the same bytes (ROS 2's CDR, little endian; a test compares them
with rclpy's own serialisation) in a few vectorised steps, and rclpy publishes them as a
serialised message.
"""
import struct
from typing import Optional, Tuple

import numpy as np

Quat = Tuple[float, float, float, float]  # x, y, z, w
# The CDR encapsulation header: little-endian plain CDR.
_ENCAPSULATION = b'\x00\x01\x00\x00'
# A segment shorter than this keeps the heading of the one before it.
_DEGENERATE = 1e-12


def path_yaws(path: np.ndarray, goal_yaw: Optional[float] = None) -> np.ndarray:
    """
    Heading of each waypoint: the yaw of the segment ahead.

    A zero-length segment keeps the heading before it (0 before any); the last point takes
    ``goal_yaw`` or, when None, the heading of the last segment that has one.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    n = len(path)
    if n == 0:
        return np.zeros(0)
    d = np.diff(path, axis=0)
    real = np.hypot(d[:, 0], d[:, 1]) > _DEGENERATE
    heading = np.arctan2(d[:, 1], d[:, 0])
    last = np.maximum.accumulate(np.where(real, np.arange(n - 1), -1)) if n > 1 \
        else np.zeros(0, dtype=int)
    yaws = np.where(last >= 0, heading[np.maximum(last, 0)], 0.0)
    end = goal_yaw if goal_yaw is not None else (yaws[-1] if n > 1 else 0.0)
    return np.append(yaws, end)


def _string(text: str) -> bytes:
    raw = text.encode('utf-8') + b'\x00'
    return struct.pack('<I', len(raw)) + raw


def path_bytes(path: np.ndarray, frame_id: str, sec: int, nanosec: int,
               goal_orientation: Optional[Quat] = None) -> bytes:
    """
    Return the serialised nav_msgs/Path of ``path`` (M, 2), as the node publishes it.

    Every pose is stamped like the Path (``sec``, ``nanosec``, ``frame_id``), lies at z = 0
    and faces along the segment ahead (:func:`path_yaws`); the last one takes
    ``goal_orientation`` when given.
    """
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    n = len(path)
    head = struct.pack('<iI', int(sec), int(nanosec)) + _string(frame_id)
    out = bytearray(head)
    out += b'\x00' * (-len(out) % 4)
    out += struct.pack('<I', n)
    if n == 0:
        return _ENCAPSULATION + bytes(out)
    yaws = path_yaws(path)
    values = np.zeros((n, 7))
    values[:, 0:2] = path
    values[:, 5] = np.sin(0.5 * yaws)
    values[:, 6] = np.cos(0.5 * yaws)
    if goal_orientation is not None:
        values[-1, 3:7] = goal_orientation
    # Each pose: its header, padding to 8 bytes (alignment counts from the payload's
    # start), then 7 doubles. After the first pose every pose starts 8-aligned.
    first_pad = -(len(out) + len(head)) % 8
    out += head + b'\x00' * first_pad + values[0].tobytes()
    if n > 1:
        pad = -len(head) % 8
        record = len(head) + pad + 56
        rest = np.zeros((n - 1, record), dtype=np.uint8)
        rest[:, :len(head)] = np.frombuffer(head, dtype=np.uint8)
        rest[:, len(head) + pad:] = values[1:].view(np.uint8).reshape(n - 1, 56)
        out += rest.tobytes()
    return _ENCAPSULATION + bytes(out)


def pose_count(data: bytes) -> int:
    """Return the number of poses of a serialised nav_msgs/Path (read from its header)."""
    (length,) = struct.unpack_from('<I', data, 4 + 8)     # the frame_id's, with its NUL
    at = 8 + 4 + length
    at += -at % 4
    return struct.unpack_from('<I', data, 4 + at)[0]
