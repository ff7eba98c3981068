"""The planner node's parameters in-process: typing, validation done once, the node's clock."""
import pathlib
import time

from builtin_interfaces.msg import Time
from cfs_planner.ros.node import PlannerNode
import cfs_planner.ros.parameters as ros_parameters
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

pytestmark = pytest.mark.ros

REPO = pathlib.Path(__file__).resolve().parents[2]


def test_integers_for_doubles_at_start_up_are_stored_as_doubles(ros_harness):
    # What `-p robot_radius:=1` and `robot_radius: 1` in a params file give the node.
    h = ros_harness(PlannerNode, robot_radius=1, bounds=[0, 0, 12, 8], plan_quiet_period=0)
    node = h.planner
    for name, kind in (('robot_radius', Parameter.Type.DOUBLE),
                       ('bounds', Parameter.Type.DOUBLE_ARRAY),
                       ('plan_quiet_period', Parameter.Type.DOUBLE)):
        assert node.get_parameter(name).type_ == kind, name
        assert node.describe_parameter(name).type == kind.value, name
    assert node.get_parameter('robot_radius').value == 1.0
    assert node.world.settings.robot_radius == 1.0
    assert node.world.settings.bounds.as_list() == [0.0, 0.0, 12.0, 8.0]


@pytest.mark.parametrize('name, value, words', [
    ('robot_radius', 'wide', 'robot_radius: expected a number'),
    ('robot_radius', -1, 'robot_radius'),
    ('robot_radius', True, 'robot_radius'),
    ('bounds', ['a', 'b', 'c', 'd'], 'bounds'),
    ('weight_length', 2e6, 'weight_length'),
])
def test_a_value_of_the_wrong_type_or_range_is_refused_naming_the_parameter(
        ros_harness, name, value, words):
    h = ros_harness(PlannerNode)
    node = h.planner
    old = node.get_parameter(name).value
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and words in result.reason, result.reason
    assert node.get_parameter(name).value == old
    assert node.get_parameter(name).type_ in (Parameter.Type.DOUBLE,
                                              Parameter.Type.DOUBLE_ARRAY)


def test_a_bad_start_up_value_stops_the_node_naming_the_parameter(ros_harness):
    with pytest.raises(ValueError, match='robot_radius'):
        ros_harness(PlannerNode, robot_radius='wide')


def test_the_scene_file_is_read_once_per_change_that_names_it(
        ros_harness, tmp_path, monkeypatch):
    scene = tmp_path / 'room.yaml'
    scene.write_text('bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}\n'
                     'obstacles:\n  - {id: 1, points: [[4, 2], [6, 2], [6, 4], [4, 4]]}\n')
    reads = []
    real = ros_parameters.load_scene_file

    def counting(path, **kwargs):
        reads.append(path)
        return real(path, **kwargs)
    monkeypatch.setattr(ros_parameters, 'load_scene_file', counting)
    h = ros_harness(PlannerNode, scene_file=str(scene))
    assert len(reads) == 1
    assert h.planner.set_parameters([Parameter('num_waypoints', value=10)])[0].successful
    assert len(reads) == 1, 'a change that does not name scene_file keeps what was read'
    assert h.planner.world.settings.config.num_waypoints == 10
    assert [ob.id for ob in h.planner.world.static_obstacles] == [1]
    scene.write_text('bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}\nobstacles: []\n')
    assert h.planner.set_parameters([Parameter('scene_file', value=str(scene))])[0].successful
    assert len(reads) == 2, 'validated once, and the apply callback applies that'
    assert h.planner.world.static_obstacles == ()


def test_the_node_never_reads_rclpy_private_parameter_state():
    for path in (REPO / 'cfs_planner').rglob('*.py'):
        assert '_parameter_overrides' not in path.read_text(), path


def test_bursts_coalesce_on_the_node_clock_under_use_sim_time(ros_harness):
    # A quiet period of 5 s of simulated time, and a simulated clock that stands still
    # until the test moves it: the plan comes when the clock has moved past it.
    h = ros_harness(PlannerNode, use_sim_time=True, plan_quiet_period=5.0,
                    plan_max_delay=60.0)
    clock = h.probe_node.create_publisher(Clock, '/clock', 10)
    h.connect()
    h.wait_for(lambda: clock.get_subscription_count() > 0, 'the node on /clock')
    clock.publish(Clock(clock=Time(sec=100)))
    h.wait_for(lambda: h.planner.get_clock().now().nanoseconds >= 100 * 10 ** 9,
               'the node clock at 100 s')
    h.probe.send_start(1.0, 3.0)
    h.probe.send_goal(9.0, 3.0)
    h.wait_for(lambda: h.planner.world.goal == (9.0, 3.0), 'the goal')
    time.sleep(0.3)   # wall time passes, simulated time does not: nothing is due
    assert h.planner.plan_count == 0 and not h.planner.world.planned
    clock.publish(Clock(clock=Time(sec=106)))
    points, _, diag = h.next_plan(0, lambda p, d: len(p) > 0,
                                  'the plan once 5 s of simulated time have passed',
                                  timeout=15)
    assert diag['status'] == 'ok' and h.planner.world.planned


def test_the_shipped_params_file_lists_every_parameter_with_its_default():
    import yaml
    listed = yaml.safe_load((REPO / 'config' / 'planner.yaml').read_text())
    values = listed['cfs_planner']['ros__parameters']
    assert set(values) == set(ros_parameters.PARAMETERS)
    for name, spec in ros_parameters.PARAMETERS.items():
        assert values[name] == spec[0], name
