"""The installed executables as separate processes, over DDS (what `ros2 run` would start)."""
import os
import pathlib
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, PackageNotFoundError
from cfs_planner.core.scene_file import load_scene
import numpy as np
import pytest
import ros_fixtures
from ros_fixtures import crossing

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


def test_the_demo_runs_both_installed_executables_and_succeeds(tmp_path):
    installed('planner_node')
    # The demo picks a fresh domain of its own: a user's ROS_DOMAIN_ID, even a bad one, does
    # not matter to it.
    done = subprocess.run([sys.executable, '-m', 'cfs_planner.ros.demo'], capture_output=True,
                          text=True, timeout=90, cwd=tmp_path,
                          env=dict(os.environ, ROS_DOMAIN_ID='250'))
    assert done.returncode == 0, done.stdout + done.stderr
    assert "replan starts at the robot's pose and avoids the new obstacle: yes" in done.stdout
    assert 'planner_node exited with 0' in done.stdout
    assert (tmp_path / 'out' / 'scenario_plan.png').stat().st_size > 0
    assert (tmp_path / 'out' / 'scenario_replan.png').stat().st_size > 0
