"""
The node's markers without DDS: what each of the two MarkerArrays holds, and when.

The static one goes out when the static layers change, the plan's after every plan.

Outlines are checked against edges the test takes from shapely's rings itself; the
messages are decoded with rclpy.
"""
from cfs_planner.core.obstacles.model import assemble
from cfs_planner.core.scene import Obstacle
from cfs_planner.ros.markers import MarkerOutput, outline_edges, piece_edges
from cfs_planner.ros.planning import run_plan
import numpy as np
from rclpy.serialization import deserialize_message
import shapely
from test_world import box, world
from visualization_msgs.msg import Marker, MarkerArray


class Sent:
    """A publisher that keeps what it is given, decoded."""

    def __init__(self):
        self.messages = []

    def publish(self, data):
        self.messages.append(deserialize_message(data, MarkerArray))


def segment_set(points):
    """Turn the points of a LINE_LIST into a set of undirected segments (rounded)."""
    xy = np.round(np.array([(p.x, p.y) for p in points]), 9).reshape(-1, 2, 2)
    return {tuple(sorted(map(tuple, seg))) for seg in xy.tolist()}


def ring_segments(polygons):
    """Every edge of every ring (holes too) of shapely ``polygons``, the test's own way."""
    out = set()
    for poly in polygons:
        for part in getattr(poly, 'geoms', [poly]):
            for ring in [part.exterior, *part.interiors]:
                c = np.round(np.asarray(ring.coords), 9).tolist()
                out |= {tuple(sorted((tuple(a), tuple(b)))) for a, b in zip(c[:-1], c[1:])}
    return out


def by_ns(msg):
    return {m.ns: m for m in msg.markers if m.action != Marker.DELETEALL}


def planned(w):
    snap = w.snapshot()
    return snap, run_plan(snap)


def scene_world(**settings):
    w = world(**settings)
    w.set_layer('fixed', (box(900, 4.0, 2.0, 5.0, 4.0),))
    w.put_obstacle(box(1, 7.0, 0.5, 7.5, 1.5))
    w.set_start((1.0, 3.0))
    w.set_goal((9.0, 3.0))
    return w


def test_outlines_take_every_ring_holes_included():
    ring = shapely.box(0, 0, 4, 4).difference(shapely.box(1, 1, 3, 3))
    two = shapely.MultiPolygon([shapely.box(5, 0, 6, 1), shapely.box(7, 0, 8, 1)])
    edges = outline_edges([Obstacle(1, ring), Obstacle(2, two)])
    assert len(edges) == 2 * (4 + 4 + 4 + 4)
    got = {tuple(sorted(map(tuple, e))) for e in np.round(edges, 9).reshape(-1, 2, 2).tolist()}
    assert got == ring_segments([ring, two])


def test_piece_edges_draw_the_kept_pieces_and_circles_only():
    triangle = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    model = assemble('polygon', [triangle, np.array([[5.0, 5.0], [6.0, 5.0], [6.0, 6.0]]),
                                 np.array([[1.0, 2.0]])], [0.0, 0.0, 0.5], [1, 2, 3])
    pieces, circles = piece_edges(model, np.array([True, False, True]))
    assert {tuple(sorted(map(tuple, s))) for s in pieces.reshape(-1, 2, 2).tolist()} == {
        ((0.0, 0.0), (1.0, 0.0)), ((0.0, 1.0), (1.0, 0.0)), ((0.0, 0.0), (0.0, 1.0))}
    assert len(circles) == 2 * 16
    assert np.allclose(np.hypot(circles[:, 0] - 1.0, circles[:, 1] - 2.0), 0.5)
    none, no_circles = piece_edges(model, np.zeros(3, dtype=bool))
    assert len(none) == 0 and len(no_circles) == 0


def test_the_plan_markers_hold_the_topic_obstacles_and_the_static_ones_the_rest():
    w = scene_world()
    plan_pub, static_pub = Sent(), Sent()
    out = MarkerOutput(plan_pub, static_pub)
    snap, outcome = planned(w)
    assert outcome.ok
    assert out.publish(snap, outcome, 7, 8) is None
    (plan,), (static,) = plan_pub.messages, static_pub.messages
    assert plan.markers[0].action == Marker.DELETEALL
    assert static.markers[0].action == Marker.DELETEALL
    p, s = by_ns(plan), by_ns(static)
    assert set(p) == {'obstacles', 'pieces', 'path', 'start', 'goal'}
    assert set(s) == {'static', 'static_pieces'}
    fixed, topic = shapely.box(4.0, 2.0, 5.0, 4.0), shapely.box(7.0, 0.5, 7.5, 1.5)
    assert segment_set(p['obstacles'].points) == ring_segments([topic])
    assert segment_set(s['static'].points) == ring_segments([fixed])
    # a box is its own convex piece: the pieces of each array are its own obstacles'
    assert segment_set(p['pieces'].points) == ring_segments([topic])
    assert segment_set(s['static_pieces'].points) == ring_segments([fixed])
    path = np.array([(q.x, q.y) for q in p['path'].points])
    assert p['path'].type == Marker.LINE_STRIP and np.allclose(path, outcome.path)
    assert (p['goal'].pose.position.x, p['goal'].pose.position.y) == (9.0, 3.0)
    assert all((m.header.frame_id, m.header.stamp.sec, m.header.stamp.nanosec) == ('map', 7, 8)
               for m in plan.markers + static.markers)


def test_the_static_markers_go_out_when_the_static_layers_change_only():
    w = scene_world()
    plan_pub, static_pub = Sent(), Sent()
    out = MarkerOutput(plan_pub, static_pub)
    out.publish(*planned(w), 1, 0)
    w.set_goal((9.0, 2.5))
    w.put_obstacle(box(2, 7.0, 4.0, 7.5, 5.0))
    out.publish(*planned(w), 2, 0)
    assert len(plan_pub.messages) == 2 and len(static_pub.messages) == 1
    assert len(by_ns(plan_pub.messages[-1])['obstacles'].points) == 2 * 8, 'both topic boxes'
    w.set_layer('fixed', (box(900, 4.0, 2.0, 5.0, 3.0),))
    out.publish(*planned(w), 3, 0)
    assert len(static_pub.messages) == 2
    assert segment_set(by_ns(static_pub.messages[-1])['static'].points) == ring_segments(
        [shapely.box(4.0, 2.0, 5.0, 3.0)])
    out.publish(*planned(w), 4, 0)
    assert len(static_pub.messages) == 2
    out.forget()                           # markers were turned off, then on
    out.publish(*planned(w), 5, 0)
    assert len(static_pub.messages) == 3 and len(plan_pub.messages) == 5


def test_the_circle_model_draws_static_circles():
    w = scene_world(obstacle_model='circle')
    static_pub = Sent()
    MarkerOutput(Sent(), static_pub).publish(*planned(w), 1, 0)
    s = by_ns(static_pub.messages[0])
    assert set(s) == {'static', 'static_circles'}
    centre = np.array([(q.x, q.y) for q in s['static_circles'].points]).mean(axis=0)
    assert shapely.box(4.0, 2.0, 5.0, 4.0).contains(shapely.Point(centre)), 'around the box'
