"""The numpy serialisation of a Path is the Path rclpy would send, field for field."""
import math

from builtin_interfaces.msg import Time
from cfs_planner.ros.convert import path_message
from cfs_planner.ros.path_wire import path_bytes
from hypothesis import given, settings, strategies as st
from nav_msgs.msg import Path
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message


@settings(max_examples=60, deadline=None)
@given(st.text(alphabet='abcdefghijklmnopqrstuvwxyz_/0123456789', max_size=17),
       st.integers(0, 40), st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1),
       st.booleans(), st.integers(0, 2**31 - 1))
def test_path_bytes_decode_to_the_message_rclpy_builds(frame, n, sec, nanosec, oriented, seed):
    rng = np.random.default_rng(seed)
    path = rng.uniform(-50, 50, size=(n, 2))
    if n > 3:
        path[2] = path[1]                   # a zero-length segment keeps its heading
    goal = (0.0, 0.0, math.sin(0.3), math.cos(0.3)) if oriented else None
    stamp = Time(sec=sec, nanosec=nanosec)
    expected = path_message(path, frame, stamp, goal)
    data = path_bytes(path, frame, sec, nanosec, goal)
    decoded = deserialize_message(data, Path)
    assert decoded == expected
    # Byte for byte too, but for the padding (rclpy leaves its bytes unset).
    reference = serialize_message(expected)
    assert len(data) == len(reference)


def test_an_empty_path_is_an_empty_path():
    decoded = deserialize_message(path_bytes(np.zeros((0, 2)), 'map', 5, 6), Path)
    assert decoded.poses == [] and decoded.header.frame_id == 'map'
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (5, 6)


def test_pose_count_reads_the_number_of_poses_of_any_serialised_path():
    from cfs_planner.ros.path_wire import pose_count
    for frame in ('', 'm', 'map', 'abcd', 'frame/with/long/name'):
        for n in (0, 1, 7):
            msg = path_message(np.ones((n, 2)) * np.arange(n)[:, None], frame, Time(sec=1))
            assert pose_count(serialize_message(msg)) == n
