"""
A visualization_msgs/MarkerArray serialised with numpy, for outlines of thousands of points.

rclpy builds a geometry_msgs/Point per vertex and serialises them one by one in Python: a
map's obstacle outlines and convex pieces (some 15,000 points on Nav2's depot) took the
node about 0.1 s per plan. :func:`marker_array_bytes` writes the same bytes (ROS 2's CDR,
little endian; a test compares them with rclpy's own serialisation) from a list of
:class:`MarkerSpec`, the points as one array each, and rclpy publishes them as a
serialised message, as the Path is (:mod:`cfs_planner.ros.path_wire`).
"""
from dataclasses import dataclass, field
import struct
from typing import Sequence, Tuple

import numpy as np

# visualization_msgs/Marker's actions (the message's constants).
ADD, DELETE, DELETEALL = 0, 2, 3
# The CDR encapsulation header: little-endian plain CDR.
_ENCAPSULATION = b'\x00\x01\x00\x00'
_NO_POINTS = np.zeros((0, 3))


@dataclass(frozen=True)
class MarkerSpec:
    """One Marker's fields that the node sets (everything else is the message's default)."""

    ns: str = ''
    marker_id: int = 0
    kind: int = 0                      # Marker.type
    action: int = ADD
    position: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    points: np.ndarray = field(default_factory=lambda: _NO_POINTS)   # (N, 3)


class _Writer:
    """CDR fields appended to a buffer; alignment counts from the payload's start."""

    def __init__(self):
        self.buf = bytearray()

    def align(self, size: int) -> None:
        self.buf += b'\x00' * (-len(self.buf) % size)

    def pack(self, size: int, fmt: str, *values) -> None:
        self.align(size)
        self.buf += struct.pack('<' + fmt, *values)

    def string(self, text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        self.pack(4, 'I', len(raw))
        self.buf += raw

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.pack(4, 'iI', int(sec), int(nanosec))
        self.string(frame_id)


def _marker(w: _Writer, m: MarkerSpec, frame_id: str, sec: int, nanosec: int) -> None:
    w.header(sec, nanosec, frame_id)
    w.string(m.ns)
    w.pack(4, 'iii', int(m.marker_id), int(m.kind), int(m.action))
    w.pack(8, '7d', *m.position, *m.orientation)               # pose
    w.pack(8, '3d', *m.scale)
    w.pack(4, '4f', *m.color)
    w.pack(4, 'iI', 0, 0)                                      # lifetime: for ever
    w.buf += b'\x00'                                           # frame_locked
    points = np.ascontiguousarray(m.points, dtype='<f8').reshape(-1, 3)
    w.pack(4, 'I', len(points))
    if len(points):
        w.align(8)
        w.buf += points.tobytes()
    w.pack(4, 'I', 0)                                          # colors
    w.string('')                                               # texture_resource
    w.header(0, 0, '')                                         # texture: header,
    w.string('')                                               # format,
    w.pack(4, 'I', 0)                                          # data
    w.pack(4, 'I', 0)                                          # uv_coordinates
    w.string('')                                               # text
    w.string('')                                               # mesh_resource
    w.string('')                                               # mesh_file: filename,
    w.pack(4, 'I', 0)                                          # data
    w.buf += b'\x00'                                           # mesh_use_embedded_materials


def marker_array_bytes(markers: Sequence[MarkerSpec], frame_id: str, sec: int,
                       nanosec: int) -> bytes:
    """Return the serialised MarkerArray of ``markers``, stamped (sec, nanosec) in frame_id."""
    w = _Writer()
    w.pack(4, 'I', len(markers))
    for m in markers:
        _marker(w, m, frame_id, sec, nanosec)
    return _ENCAPSULATION + bytes(w.buf)
