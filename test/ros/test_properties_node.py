"""
Property-based tests of the planner node: random scenes, random message sequences.

Hypothesis draws a scene (bounds, obstacles, start, goal) and a sequence of messages
(obstacle adds, replacements, removals, bad polygons, start poses, odometry, goals). The
test keeps its own model of what the node should hold. After each message has been
processed (the node holds what the model says, has planned since the last change, and the
probe has received every Path the node published), the latest published plan must be
empty or free of every obstacle held at that time, checked with shapely on the polygons
the test sent; and the node must still answer ~/replan.
"""
import threading

from cfs_planner.ros.node import PlannerNode
from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_fixtures import crossing, points_of

pytestmark = pytest.mark.ros

NAN = float('nan')
# A step is handled in well under a second; a stuck node fails fast (hypothesis replays).
STEP_TIMEOUT = 10.0


def valid_region(points):
    """Return the region the test expects for raw vertices (shapely's make_valid)."""
    import shapely
    geom = shapely.make_valid(shapely.Polygon(points))
    parts = [g for g in shapely.get_parts(geom) if g.geom_type == 'Polygon' and g.area > 0]
    return shapely.union_all(parts) if parts else None


@st.composite
def polygons(draw, width, height):
    """Draw raw vertices: boxes, triangles, slivers and bow-ties, partly outside at times."""
    kind = draw(st.sampled_from(['box', 'box', 'triangle', 'sliver', 'bowtie']))
    cx = draw(st.floats(-0.5, width + 0.5))
    cy = draw(st.floats(-0.5, height + 0.5))
    w = draw(st.floats(0.1, 0.4 * width))
    h = draw(st.floats(0.1, 0.4 * height))
    if kind == 'box':
        pts = [(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2), (cx + w / 2, cy + h / 2),
               (cx - w / 2, cy + h / 2)]
    elif kind == 'triangle':
        pts = [(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2), (cx, cy + h / 2)]
    elif kind == 'sliver':   # long and thin
        pts = [(cx - w, cy), (cx + w, cy + 0.02), (cx + w, cy + 0.05)]
    else:
        pts = [(cx - w / 2, cy - h / 2), (cx + w / 2, cy + h / 2), (cx + w / 2, cy - h / 2),
               (cx - w / 2, cy + h / 2)]
    if draw(st.booleans()):
        pts = pts[::-1]
    # Point32 carries float32: send values that survive it exactly, so the test's
    # polygons are the node's polygons to the last bit.
    return [(float(np.float32(round(x, 3))), float(np.float32(round(y, 3)))) for x, y in pts]


@st.composite
def episodes(draw):
    """Draw a scene and a message sequence."""
    width = draw(st.sampled_from([6.0, 10.0, 12.0]))
    height = draw(st.sampled_from([4.0, 6.0]))
    point = st.tuples(st.floats(0.0, width), st.floats(0.0, height)).map(
        lambda p: (round(p[0], 3), round(p[1], 3)))
    ids = st.integers(1, 6)
    initial = draw(st.dictionaries(ids, polygons(width, height), max_size=4))
    start, goal = draw(point), draw(point)
    step = st.one_of(
        st.tuples(st.just('add'), ids, polygons(width, height)),
        st.tuples(st.just('add'), ids, polygons(width, height)),
        st.tuples(st.just('remove'), st.integers(1, 8)),
        st.tuples(st.just('bad'), ids, st.sampled_from(['nan', 'two', 'line'])),
        st.tuples(st.just('start'), point),
        st.tuples(st.just('odom'), point),
        st.tuples(st.just('goal'), point),
    )
    steps = draw(st.lists(step, min_size=1, max_size=7))
    return [0.0, 0.0, width, height], initial, start, goal, steps


class Watch:
    """Instrument a node: plans in progress and Paths published (test-side, no node change)."""

    def __init__(self, node):
        self.node = node
        self.busy = 0
        self.published = 0
        self.lock = threading.Lock()
        real_plan = node._plan_and_publish
        real_publish = node._path_pub.publish

        def plan_and_publish(trigger):
            with self.lock:
                self.busy += 1
            try:
                return real_plan(trigger)
            finally:
                with self.lock:
                    self.busy -= 1

        def publish(msg):
            real_publish(msg)
            with self.lock:
                self.published += 1

        node._plan_and_publish = plan_and_publish
        node._path_pub.publish = publish

    def idle(self, probe) -> bool:
        node = self.node
        with self.lock:
            return (self.busy == 0 and node.world.planned
                    and len(probe.paths) == self.published)


BAD = {'nan': [(1.0, 1.0), (NAN, 2.0), (2.0, 1.0)], 'two': [(1.0, 1.0), (2.0, 2.0)],
       'line': [(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]}


def test_the_latest_plan_is_always_empty_or_free_of_the_obstacles_held(ros_harness):
    h = ros_harness(PlannerNode)
    h.connect()
    node, probe = h.planner, h.probe
    watch = Watch(node)

    def settle(model, start, goal, rejected):
        expected = {oid: valid_region(pts) for oid, pts in model.items()}

        def holds():
            held = dict(node.world.obstacles)
            return (set(held) == set(expected) and node.world.start == start
                    and node.world.goal == goal and sum(node.rejected.values()) >= rejected
                    and all(held[oid].polygon.hausdorff_distance(region) < 1e-9
                            for oid, region in expected.items()))
        try:
            h.wait_for(holds, 'the node to take the step', timeout=STEP_TIMEOUT)
            h.wait_for(lambda: watch.idle(probe), 'the node to plan and publish',
                       timeout=STEP_TIMEOUT)
        except AssertionError as err:
            raise AssertionError(
                f'{err}: holds {sorted(node.world.obstacles)} (expected {sorted(expected)}), '
                f'start {node.world.start} ({start}), goal {node.world.goal} ({goal}), rejected '
                f'{node.rejected} (>= {rejected}), busy {watch.busy}, version '
                f'{node.world.version} (planned: {node.world.planned}), paths {len(probe.paths)}/'
                f'{watch.published}') from None

    def check(model, bounds):
        latest = points_of(probe.paths[-1]) if probe.paths else np.zeros((0, 2))
        if len(latest):
            regions = [valid_region(pts) for pts in model.values()]
            problem = crossing(latest, regions, bounds=bounds)
            assert problem is None, problem

    @settings(max_examples=20, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(episodes())
    def episode(data):
        bounds, initial, start, goal, steps = data
        assert h.call(probe.clear).success
        result = node.set_parameters([Parameter('bounds', value=bounds)])[0]
        assert result.successful, result.reason
        model = {}
        rejected = sum(node.rejected.values())
        for oid, pts in initial.items():
            if valid_region(pts) is None:
                continue
            probe.send_obstacle(oid, pts)
            model[oid] = pts
        probe.send_start(*start)
        probe.send_goal(*goal)
        settle(model, start, goal, rejected)
        check(model, bounds)
        for action in steps:
            kind = action[0]
            if kind == 'add' and valid_region(action[2]) is not None:
                probe.send_obstacle(action[1], action[2])
                model[action[1]] = action[2]
            elif kind == 'remove':
                probe.send_obstacle(action[1], [])
                model.pop(action[1], None)
            elif kind == 'bad':
                probe.send_obstacle(action[1], BAD[action[2]])
                rejected += 1
            elif kind in ('start', 'odom') and action[1] != start:
                # (a pose equal to the current one could be handled after the next pose
                # on another topic, and the test could not tell when it was processed)
                (probe.send_start if kind == 'start' else probe.send_odom)(*action[1])
                start = action[1]
            elif kind == 'goal':
                probe.send_goal(*action[1])
                goal = action[1]
            settle(model, start, goal, rejected)
            check(model, bounds)
        response = h.call(probe.replan)   # alive, and its plan obeys the rule too
        assert response.message
        h.wait_for(lambda: watch.idle(probe), 'the replan to arrive')
        check(model, bounds)

    episode()
