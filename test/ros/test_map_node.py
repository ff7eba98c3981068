"""
The node with maps in-process: the map topic, ~/load_map, ~/get_plan, a scene file's map.

Every plan is checked against the blocked cells as exact squares (shapely in the test),
never against the package's own polygons.
"""
import array
import pathlib

from cfs_planner.core.maps.grid import GridMap
import cfs_planner.ros.maps as ros_maps
from cfs_planner.ros.node import PlannerNode
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
from nav_msgs.srv import GetPlan, LoadMap
import numpy as np
import pytest
from ros_fixtures import crossing, LATCHED, points_of, pose_msg, square
import shapely

pytestmark = pytest.mark.ros

REPO = pathlib.Path(__file__).resolve().parents[2]
RES = 0.25
ORIGIN = (-2.0, -1.0)


def wall_grid(column=28, top=28, unknown=()):
    """60 x 40 cells of 0.25 m from (-2, -1): a wall one cell wide up to row ``top``."""
    data = np.zeros((40, 60), dtype=np.int8)
    data[:top, column:column + 2] = 100
    for row, col in unknown:
        data[row, col] = -1
    return data


def grid_msg(data, frame_id='map', resolution=RES, origin=ORIGIN, length=None):
    msg = OccupancyGrid()
    msg.header.frame_id = frame_id
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = data.shape
    msg.info.origin.position.x, msg.info.origin.position.y = origin
    msg.info.origin.orientation.w = 1.0
    flat = data.ravel()
    msg.data = array.array('b', flat[:length].tobytes() if length is not None else
                           flat.tobytes())
    return msg


def cells(data, resolution=RES, origin=ORIGIN, unknown_blocked=True):
    """Return the blocked cells as exact squares."""
    rows, cols = np.nonzero((data >= 65) | ((data == -1) & unknown_blocked))
    x0, y0 = origin
    return [shapely.box(x0 + c * resolution, y0 + r * resolution, x0 + (c + 1) * resolution,
                        y0 + (r + 1) * resolution) for r, c in zip(rows, cols)]


def map_harness(ros_harness, **parameters):
    h = ros_harness(PlannerNode, **{'robot_radius': 0.1, **parameters})
    pub = h.probe_node.create_publisher(OccupancyGrid, 'map', LATCHED)
    h.connect()
    h.wait_for(lambda: pub.get_subscription_count() > 0, 'the node on map')
    return h, pub


def test_a_map_from_the_topic_is_avoided_cell_by_cell_and_sets_the_region(ros_harness):
    h, pub = map_harness(ros_harness)
    data = wall_grid()
    pub.publish(grid_msg(data))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the map')
    assert h.planner.world.bounds.as_list() == [-2.0, -1.0, 13.0, 9.0]
    h.probe.send_start(-1.0, 0.0)   # outside the default bounds, inside the map
    h.probe.send_goal(12.0, 0.0)
    points, _, diag = h.next_plan(0, lambda p, d: len(p) > 0, 'the plan on the map')
    assert diag['status'] == 'ok'
    assert crossing(points, cells(data), radius=0.1, bounds=[-2, -1, 13, 9]) is None
    assert points[:, 1].max() > 6.0 - 1.0, 'around the top of the wall'


def test_a_new_map_replaces_the_layer_and_replans_and_polygons_stay(
        ros_harness, monkeypatch):
    conversions = []
    real = ros_maps.convert

    def counting(*args, **kwargs):
        conversions.append(args[0])
        return real(*args, **kwargs)
    monkeypatch.setattr(ros_maps, 'convert', counting)
    h, pub = map_harness(ros_harness)
    pub.publish(grid_msg(wall_grid()))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the first map')
    blocker = square(2.0, 6.0, 0.3)
    h.probe.send_obstacle(7, blocker)
    h.probe.send_start(-1.0, 0.0)
    h.probe.send_goal(12.0, 0.0)
    first, _, d1 = h.next_plan(0, lambda p, d: len(p) > 0, 'the first plan')
    held = h.planner.world.map_layer
    n = len(h.probe.paths)
    moved = wall_grid(column=40, top=36)      # a longer wall further right
    pub.publish(grid_msg(moved))
    points, _, d2 = h.next_plan(
        n, lambda p, d: len(p) > 0 and h.planner.world.map_layer is not held, 'the replan')
    assert crossing(points, cells(moved), radius=0.1) is None
    assert crossing(points, [blocker], radius=0.1) is None
    assert 7 in h.planner.world.obstacles, 'the topic obstacles stay'
    assert len(conversions) == 2
    # the same map again costs no conversion and no plan
    plans = h.planner.plan_count
    pub.publish(grid_msg(moved))
    h.probe.send_obstacle(8, square(12.5, 8.5, 0.1))   # a barrier after the map
    h.wait_for(lambda: 8 in h.planner.world.obstacles, 'the barrier')
    assert len(conversions) == 2
    h.wait_for(lambda: h.planner.world.planned, 'the plan for the barrier')
    assert h.planner.plan_count <= plans + 1


@pytest.mark.parametrize('change, words', [
    ({'frame_id': 'odom'}, 'frame_id'),
    ({'length': 100}, 'data has 100 values'),
    ({'resolution': 0.0}, 'resolution'),
    ({'resolution': float('nan')}, 'resolution'),
])
def test_a_bad_grid_is_refused_with_a_warning_and_the_map_held_stays(
        ros_harness, change, words):
    h, pub = map_harness(ros_harness)
    pub.publish(grid_msg(wall_grid()))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the first map')
    held = h.planner.world.map_layer
    pub.publish(grid_msg(wall_grid(column=10), **change))
    h.wait_for(lambda: h.planner.rejected.get('map'), 'the refusal')
    h.wait_for(lambda: h.probe.warnings('map: dropped a message'), 'the warning')
    text = ' '.join(h.probe.warnings('map: dropped a message'))
    assert words in text and 'the map already held stays' in text, text
    assert h.planner.world.map_layer is held


def test_unknown_cells_are_obstacles_unless_allow_unknown(ros_harness):
    # a column of unknown cells across the whole height: blocked, no path; allowed, a path
    unknown = [(row, 20) for row in range(40)]
    data = wall_grid(top=0, unknown=unknown)
    h, pub = map_harness(ros_harness)
    pub.publish(grid_msg(data))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the map')
    h.probe.send_start(-1.0, 0.0)
    h.probe.send_goal(12.0, 0.0)
    _, _, diag = h.next_plan(0, what='the plan across unknown cells')
    assert diag['status'] == 'no_path', diag
    n = len(h.probe.paths)
    from rclpy.parameter import Parameter
    assert h.planner.set_parameters([Parameter('allow_unknown', value=True)])[0].successful
    points, _, diag = h.next_plan(n, lambda p, d: len(p) > 0, 'the plan with unknown free')
    assert crossing(points, cells(data, unknown_blocked=False), radius=0.1) is None


def load_map(h, path):
    client = h.probe_node.create_client(LoadMap, '/cfs_planner/load_map')
    h.wait_for(client.service_is_ready, 'the load_map service')
    future = client.call_async(LoadMap.Request(map_url=str(path)))
    h.wait_for(future.done, 'the load_map answer')
    return future.result()


def test_load_map_loads_a_map_server_file_and_answers_with_its_codes(ros_harness, tmp_path):
    h, _ = map_harness(ros_harness)
    answer = load_map(h, REPO / 'maps' / 'tb3_sandbox.yaml')
    assert answer.result == LoadMap.Response.RESULT_SUCCESS
    held = h.planner.world.map_layer
    assert held is not None and (held.grid.width, held.grid.height) == \
        (answer.map.info.width, answer.map.info.height)
    assert answer.map.header.frame_id == 'map' and answer.map.info.resolution == \
        pytest.approx(0.05)
    assert h.planner.world.bounds.as_list() == held.grid.extent.as_list()
    assert load_map(h, tmp_path / 'none.yaml').result == \
        LoadMap.Response.RESULT_MAP_DOES_NOT_EXIST
    bad = tmp_path / 'bad.yaml'
    bad.write_text('image: tb3.pgm\nresolution: 0\norigin: [0, 0, 0]\n'
                   'occupied_thresh: 0.65\nfree_thresh: 0.2\nnegate: 0\n')
    assert load_map(h, bad).result == LoadMap.Response.RESULT_INVALID_MAP_METADATA
    bad.write_text('image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n'
                   'occupied_thresh: 0.65\nfree_thresh: 0.2\nnegate: 0\n')
    assert load_map(h, bad).result == LoadMap.Response.RESULT_INVALID_MAP_DATA
    assert h.planner.world.map_layer is held, 'a failed load keeps the map held'


def get_plan(h, start, goal):
    client = h.probe_node.create_client(GetPlan, '/cfs_planner/get_plan')
    h.wait_for(client.service_is_ready, 'the get_plan service')
    request = GetPlan.Request(goal=pose_msg(*goal))
    request.start = pose_msg(*start) if start is not None else PoseStamped()
    future = client.call_async(request)
    h.wait_for(future.done, 'the get_plan answer')
    return points_of(future.result().plan)


def test_get_plan_answers_on_what_the_node_holds_without_changing_its_plan(ros_harness):
    h, pub = map_harness(ros_harness)
    data = wall_grid()
    pub.publish(grid_msg(data))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the map')
    h.probe.send_start(-1.0, 0.0)
    h.probe.send_goal(1.0, 8.0)
    h.next_plan(0, lambda p, d: len(p) > 0, 'the node plan')
    n, plans = len(h.probe.paths), h.planner.plan_count
    points = get_plan(h, (0.0, 0.5), (12.0, 0.5))
    assert np.allclose(points[0], (0.0, 0.5)) and np.allclose(points[-1], (12.0, 0.5))
    assert crossing(points, cells(data), radius=0.1, bounds=[-2, -1, 13, 9]) is None
    points = get_plan(h, None, (12.0, 0.5))       # no start frame: the current pose
    assert np.allclose(points[0], (-1.0, 0.0))
    assert h.planner.world.goal == (1.0, 8.0)
    assert len(h.probe.paths) == n and h.planner.plan_count == plans
    before = len(h.probe.diagnostics)
    assert len(get_plan(h, None, (5.1, 1.0))) == 0, 'a goal in the wall: an empty Path'
    diag = h.wait_for(lambda: [d for d in h.probe.diagnostics[before:]
                               if d.status[0].name.endswith(': get_plan')], 'the diagnostic')
    assert diag[0].status[0].level == DiagnosticStatus.ERROR
    assert 'goal_in_collision' in diag[0].status[0].message
    assert len(h.probe.paths) == n


def test_a_scene_file_naming_a_map_is_a_static_map_at_start_up(ros_harness):
    scene = REPO / 'config' / 'scenes' / 'maps' / 'tb3_sandbox.yaml'
    h = ros_harness(PlannerNode, scene_file=str(scene), map_topic='')
    held = h.planner.world.map_layer
    assert held is not None and held.grid.source.endswith('tb3_sandbox.yaml')
    assert isinstance(held.grid, GridMap) and len(h.planner.world.static_obstacles) >= \
        len(held.polygons)
    assert h.planner.world.bounds == h.planner.world.settings.bounds


def map_segments(layer):
    """Every ring edge of a map layer's polygons, holes included (shapely, the test's way)."""
    out = 0
    for poly in layer.polygons:
        for part in getattr(poly, 'geoms', [poly]):
            out += sum(len(r.coords) - 1 for r in [part.exterior, *part.interiors])
    return out


def test_a_new_map_is_timed_from_its_arrival_and_its_outlines_are_sent_once(ros_harness):
    h, pub = map_harness(ros_harness)
    pub.publish(grid_msg(wall_grid()))
    h.wait_for(lambda: h.planner.world.map_layer is not None, 'the first map')
    h.probe.send_start(-1.0, 0.0)
    h.probe.send_goal(12.0, 0.0)
    _, _, d1 = h.next_plan(0, lambda p, d: len(p) > 0, 'the first plan')
    # the start and goal came after the map: the newest change is a goal, not a map
    assert 'map_conversion_ms' not in d1
    h.wait_for(lambda: h.probe.static_markers and h.probe.markers, 'the markers')
    outline = {m.ns: m for m in h.probe.static_markers[-1].markers}['static']
    assert len(outline.points) == 2 * map_segments(h.planner.world.map_layer)
    assert 'static' not in {m.ns for m in h.probe.markers[-1].markers}
    # a second plan on the same map: its markers, not the map's outlines again
    n, plans = len(h.probe.paths), len(h.probe.markers)
    h.probe.send_goal(12.0, 1.0)
    h.next_plan(n, lambda p, d: len(p) > 0, 'the plan for the new goal')
    h.wait_for(lambda: len(h.probe.markers) > plans, 'its markers')
    assert len(h.probe.static_markers) == 1
    # a changed map: timed from its arrival, conversion included, and drawn again
    n = len(h.probe.paths)
    moved = wall_grid(column=40, top=36)
    pub.publish(grid_msg(moved))
    _, _, d2 = h.next_plan(n, lambda p, d: len(p) > 0 and 'map_conversion_ms' in d,
                           'the plan on the changed map')
    conversion = float(d2['map_conversion_ms'])
    assert conversion > 0
    assert float(d2['change_to_publish_ms']) >= float(d2['planning_time_ms']) + conversion
    h.wait_for(lambda: len(h.probe.static_markers) == 2, 'the new outlines')
    outline = {m.ns: m for m in h.probe.static_markers[-1].markers}['static']
    assert len(outline.points) == 2 * map_segments(h.planner.world.map_layer)
