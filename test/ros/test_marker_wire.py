"""The numpy serialisation of a MarkerArray is the one rclpy would send, field for field."""
from cfs_planner.ros.marker_wire import DELETEALL, marker_array_bytes, MarkerSpec
from geometry_msgs.msg import Point
from hypothesis import given, settings, strategies as st
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

TEXT = st.text(alphabet='abcdefghijklmnopqrstuvwxyz_/0123456789', max_size=13)
FLOAT = st.floats(-1e6, 1e6, allow_nan=False)
UNIT = st.floats(0.0, 1.0, width=32)      # colours are float32 in the message


def message(specs, frame_id, sec, nanosec):
    """Build the MarkerArray of ``specs`` field by field, as rclpy users do."""
    out = MarkerArray()
    for s in specs:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
        m.ns, m.id, m.type, m.action = s.ns, s.marker_id, s.kind, s.action
        m.pose.position.x, m.pose.position.y, m.pose.position.z = s.position
        q = m.pose.orientation
        q.x, q.y, q.z, q.w = s.orientation
        m.scale.x, m.scale.y, m.scale.z = s.scale
        m.color.r, m.color.g, m.color.b, m.color.a = s.color
        m.points = [Point(x=x, y=y, z=z) for x, y, z in np.asarray(s.points).tolist()]
        out.markers.append(m)
    return out


@st.composite
def specs(draw):
    n = draw(st.integers(0, 60))
    points = np.asarray(draw(st.lists(st.tuples(FLOAT, FLOAT, FLOAT), min_size=n,
                                      max_size=n)), dtype=float).reshape(-1, 3)
    return MarkerSpec(draw(TEXT), draw(st.integers(-2**31, 2**31 - 1)),
                      draw(st.sampled_from([0, 2, 4, 5])), draw(st.sampled_from([0, 2, 3])),
                      draw(st.tuples(FLOAT, FLOAT, FLOAT)),
                      draw(st.tuples(FLOAT, FLOAT, FLOAT, FLOAT)),
                      draw(st.tuples(FLOAT, FLOAT, FLOAT)),
                      draw(st.tuples(UNIT, UNIT, UNIT, UNIT)), points)


@settings(max_examples=60, deadline=None)
@given(st.lists(specs(), max_size=5), TEXT, st.integers(-2**31, 2**31 - 1),
       st.integers(0, 2**32 - 1))
def test_marker_array_bytes_decode_to_the_message_rclpy_builds(markers, frame, sec, nanosec):
    expected = message(markers, frame, sec, nanosec)
    data = marker_array_bytes(markers, frame, sec, nanosec)
    assert deserialize_message(data, MarkerArray) == expected
    # Byte for byte too, but for the padding (rclpy leaves its bytes unset).
    assert len(data) == len(serialize_message(expected))


def test_a_deleteall_marker_carries_only_its_header():
    data = marker_array_bytes([MarkerSpec(action=DELETEALL)], 'map', 3, 4)
    (m,) = deserialize_message(data, MarkerArray).markers
    assert m.action == Marker.DELETEALL and m.points == [] and m.ns == ''
    assert (m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == ('map', 3, 4)
