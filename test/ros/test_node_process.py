"""The installed executables as separate processes, over DDS (what `ros2 run` would start)."""
import os
import pathlib
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
from cfs_planner.core.maps.grid import GridMap
from cfs_planner.core.maps.map_file import load_map
from cfs_planner.core.scene_file import load_scene
from cfs_planner.ros.plan_check import CellCheck
import numpy as np
import pytest
import ros_fixtures
from ros_fixtures import crossing
import shapely

pytestmark = pytest.mark.ros

REPO = pathlib.Path(__file__).resolve().parents[2]


def installed(name):
    """Return the installed executable ``name``; fail (not skip) when not installed."""
    if 'AMENT_PREFIX_PATH' not in os.environ:
        pytest.fail('AMENT_PREFIX_PATH is not set: run the suite with `make test`, which '
                    'builds the package with colcon and sources install/setup.bash')
    try:
        prefix = pathlib.Path(get_package_prefix('cfs_planner')).resolve()
    except PackageNotFoundError:
        pytest.fail('cfs_planner is not on AMENT_PREFIX_PATH: run the suite with `make test`')
    assert prefix == (REPO / 'install').resolve(), \
        f"cfs_planner resolves to {prefix}, not this checkout's install/: run `make test`"
    exe = prefix / 'lib' / 'cfs_planner' / name
    assert exe.is_file() and os.access(exe, os.X_OK), f'{exe} is not an executable'
    return str(exe)


def test_installed_planner_node_plans_over_dds_and_exits_cleanly_on_sigint(
        ros_harness, tmp_path):
    exe = installed('planner_node')
    log = open(tmp_path / 'planner_node.log', 'w+')
    # Integers for doubles, from a params file and from -p, as users write them.
    params = tmp_path / 'params.yaml'
    params.write_text('cfs_planner:\n  ros__parameters:\n    bounds: [0, 0, 10, 6]\n'
                      '    time_budget: 0\n')
    process = subprocess.Popen(
        [exe, '--ros-args', '--params-file', str(params), '-p', 'robot_radius:=0',
         '-p', 'plan_quiet_period:=0.02', '-p', 'plan_max_delay:=0.3'],
        stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ))  # the test's domain
    try:
        h = ros_harness()  # a probe only: the planner is the other process
        h.connect()
        seed = ros_fixtures.SEED_SCENE
        scene = load_scene(seed)
        for ob in scene.obstacles:
            h.probe.send_obstacle(ob.id, ob.rings()[0])
        h.probe.send_start(*scene.start)
        h.probe.send_goal(*scene.goal)
        points, msg, diag = h.next_plan(
            0, lambda p, d: len(p) > 0 and d['obstacle_count'] == '4', 'a plan from the process')
        assert msg.header.frame_id == 'map' and diag['status'] == 'ok'
        assert np.allclose(points[0], scene.start) and np.allclose(points[-1], scene.goal)
        assert crossing(points, [ob.polygon for ob in scene.obstacles],
                        bounds=scene.bounds.as_list()) is None
        response = h.call(h.probe.replan)
        assert response.success, response.message
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            code = 'none (killed 15 s after SIGINT)'
        log.seek(0)
        output = log.read()
        log.close()
    assert code == 0, f'planner_node exited with {code} after SIGINT:\n{output}'
    assert 'plan ok' in output and 'Traceback' not in output, output


def test_scenario_publisher_help_and_a_bad_scene_file(tmp_path):
    exe = installed('scenario_publisher')
    done = subprocess.run([exe, '--help'], capture_output=True, text=True, timeout=30)
    assert done.returncode == 0 and '--scene' in done.stdout and '--out' in done.stdout
    for option in ('--map-topic', '--prefix', '--side', '--planner'):
        assert option in done.stdout, done.stdout
    bad = tmp_path / 'bad.yaml'
    bad.write_text('bounds: {min: [0, 0], max: [10, 6]}\nstart: [0, 0]\n')
    done = subprocess.run([exe, '--scene', str(bad)], capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == 2
    assert 'bad.yaml' in done.stderr and 'goal' in done.stderr, done.stderr


def test_scenario_publisher_without_a_planner_exits_with_a_clear_message(tmp_path):
    exe = installed('scenario_publisher')
    env = dict(os.environ,
               ROS_DOMAIN_ID=str(ros_fixtures.other_domain_id(os.environ['ROS_DOMAIN_ID'])))
    done = subprocess.run([exe, '--timeout', '1', '--out', str(tmp_path)],
                          capture_output=True, text=True, timeout=30, env=env)
    assert done.returncode == 1
    assert 'no planner_node' in done.stderr, done.stderr


def test_the_other_domain_of_a_test_is_valid_for_every_valid_domain():
    for domain in range(233):
        other = ros_fixtures.other_domain_id(domain)
        assert 0 <= other <= 232 and other != domain


@pytest.mark.parametrize('name', ['planner_node', 'scenario_publisher'])
@pytest.mark.parametrize('domain', ['233', '1000', 'abc', '-1', '1.5'])
def test_an_invalid_ros_domain_id_gets_one_clear_line_and_exit_2(name, domain):
    exe = installed(name)
    done = subprocess.run([exe], capture_output=True, text=True, timeout=30,
                          env=dict(os.environ, ROS_DOMAIN_ID=domain))
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and f"ROS_DOMAIN_ID='{domain}'" in lines[0], done.stderr
    assert '0..232' in lines[0] and 'Calculated port' not in done.stderr


def printed_plans(stdout, scenario, cwd):
    """Return the plans the publisher reported in ``scenario`` (from its files), its squares."""
    part = stdout.split(f'[scenario_publisher] scenario: {scenario},')[1]
    part = part.split('[scenario_publisher] scenario: ')[0]
    plans = []
    for line in part.splitlines():
        if '  points: from (' in line:
            ends = [[float(v) for v in xy.split(',')]
                    for xy in line.split('from (')[1].split('), all ')[0].split(') to (')]
            count, name = line.split(', all ')[1].split(' in ')
            points = np.loadtxt(cwd / name, delimiter=',', skiprows=1, ndmin=2)
            assert len(points) == int(count) and np.allclose(points[[0, -1]], ends, atol=6e-4)
            plans.append(points)
    squares = [tuple(float(v) for v in line.split(' square at (')[1].split(')')[0].split(','))
               for line in part.splitlines() if ' square at (' in line]
    return plans, squares


def exact_cells(grid):
    """Return the depot's blocked cells as exact squares, straight from the values."""
    rows, cols = np.nonzero((grid.data >= 65) | (grid.data == -1))
    (ox, oy), res = grid.origin, grid.resolution
    return shapely.box(ox + cols * res, oy + rows * res, ox + (cols + 1) * res,
                       oy + (rows + 1) * res)


def test_the_demo_runs_both_installed_executables_and_succeeds(tmp_path):
    installed('planner_node')
    # The demo picks a fresh domain of its own: a user's ROS_DOMAIN_ID, even a bad one, does
    # not matter to it.
    done = subprocess.run([sys.executable, '-m', 'cfs_planner.ros.demo'], capture_output=True,
                          text=True, timeout=90, cwd=tmp_path,
                          env=dict(os.environ, ROS_DOMAIN_ID='250'))
    assert done.returncode == 0, done.stdout + done.stderr
    out = done.stdout
    assert out.count("replan starts at the robot's pose and avoids the new obstacle: yes") == 2
    assert out.count('planner_node exited with 0') == 2
    for name in ('scenario_plan', 'scenario_replan', 'scenario_map_plan',
                 'scenario_map_replan'):
        assert (tmp_path / 'out' / f'{name}.png').stat().st_size > 0, name
    # The map scenario's two plans, from the files it names, checked on the depot's exact cells.
    assert 'sent the map on map (nav_msgs/OccupancyGrid' in out
    (plan, replan), [(cx, cy)] = printed_plans(out, 'demo_depot', tmp_path)
    scene = load_scene(REPO / 'config' / 'scenes' / 'maps' / 'demo_depot.yaml')
    assert np.allclose(plan[0], scene.start) and np.allclose(plan[-1], scene.goal)
    assert np.allclose(replan[-1], scene.goal) and 0 < len(replan)
    cells = exact_cells(load_map(REPO / 'maps' / 'depot.yaml'))
    blocker = shapely.box(cx - 0.5, cy - 0.5, cx + 0.5, cy + 0.5)
    limit = 0.2 - 1e-3 - 1e-5   # the radius less the planner's 1 mm, less the file's rounding
    assert shapely.LineString(plan).distance(blocker) < limit, 'the square is across the plan'
    for points, obstacles in ((plan, cells), (replan, np.append(cells, blocker))):
        line = shapely.LineString(points)
        assert shapely.distance(obstacles, line).min() >= limit
        assert shapely.box(limit, limit, 30.2 - limit, 15.35 - limit).covers(line)


def test_the_scenario_check_finds_a_plan_through_a_cell_and_passes_one_beside_it():
    data = np.zeros((20, 40), dtype=np.int8)
    data[5, 10] = 100          # one blocked cell: the square [1.0, 1.1] x [0.5, 0.6]
    data[15, 30] = -1          # one unknown cell: [3.0, 3.1] x [1.5, 1.6]
    grid = GridMap(data, 0.1)
    check = CellCheck(grid, 0.2)
    assert check.problem(np.array([[0.5, 0.55], [1.6, 0.55]])) is not None
    assert 'blocked cell' in check.problem(np.array([[0.5, 0.75], [1.6, 0.75]]))  # 0.15 off
    assert check.problem(np.array([[0.5, 0.81], [1.6, 0.81]])) is None            # 0.21 off
    assert check.problem(np.array([[2.5, 1.55], [3.6, 1.55]])) is not None        # unknown
    assert CellCheck(grid, 0.2, allow_unknown=True).problem(
        np.array([[2.5, 1.55], [3.6, 1.55]])) is None
    assert 'edge' in check.problem(np.array([[0.5, 0.81], [0.5, 1.9]]))
    square = shapely.box(0.9, 1.2, 1.1, 1.4)
    assert 'polygon' in check.problem(np.array([[0.5, 0.81], [0.5, 1.3], [1.5, 1.3]]),
                                      [square])
