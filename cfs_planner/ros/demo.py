"""
``make demo``: the installed planner_node and scenario_publisher, as two processes.

Finds both executables through the ament index, as ``ros2 run`` does
(``<prefix>/lib/cfs_planner/<name>``), starts planner_node with the installed
``config/planner.yaml`` and then scenario_publisher, on a fresh random ROS_DOMAIN_ID
(loopback only) so that nothing else on the machine joins in. When the publisher has
finished, the node is stopped with SIGINT and must exit cleanly. Exit 0 when both did;
everything is over within a minute.

    source install/setup.bash && python -m cfs_planner.ros.demo
"""
import os
import random
import signal
import subprocess
import sys
import threading
import time

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         PackageNotFoundError)

PACKAGE = 'cfs_planner'
TOTAL_BUDGET = 55.0      # s, the whole demo
SCENARIO_TIMEOUT = 15.0  # s, the publisher's wait for the planner and for each plan
STOP_TIMEOUT = 10.0      # s, for the node to exit after SIGINT


def say(text):
    """Print one line of the demo's own narration."""
    print(f'[demo] {text}', flush=True)


def executable(prefix, name):
    """Return the installed executable ``name`` or raise FileNotFoundError."""
    path = os.path.join(prefix, 'lib', PACKAGE, name)
    if not (os.path.isfile(path) and os.access(path, os.X_OK)):
        raise FileNotFoundError(f'{path} is missing or not executable: run `make build`')
    return path


def _relay(stream, label):
    for line in iter(stream.readline, ''):
        print(f'[{label}] {line.rstrip()}', flush=True)
    stream.close()


def start(command, label, env):
    """Start a process whose output is printed line by line with a label."""
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, bufsize=1)
    thread = threading.Thread(target=_relay, args=(process.stdout, label), daemon=True)
    thread.start()
    process.relay = thread
    return process


def stop(process, label):
    """Send SIGINT and wait; kill after STOP_TIMEOUT. Return the exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
    try:
        code = process.wait(timeout=STOP_TIMEOUT)
    except subprocess.TimeoutExpired:
        say(f'{label} did not exit {STOP_TIMEOUT:g} s after SIGINT; killing it')
        process.kill()
        process.wait()
        return None
    process.relay.join(timeout=2.0)
    return code


def main():
    """Run the demo; return the exit code."""
    began = time.monotonic()
    try:
        prefix = get_package_prefix(PACKAGE)
        share = get_package_share_directory(PACKAGE)
        node_exe = executable(prefix, 'planner_node')
        publisher_exe = executable(prefix, 'scenario_publisher')
    except (PackageNotFoundError, FileNotFoundError) as err:
        say(f'cannot find the installed package: {err}. Run `make demo` (it builds with colcon '
            f'and sources install/setup.bash)')
        return 1
    params = os.path.join(share, 'config', 'planner.yaml')
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    say(f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} (loopback only)')
    say(f'starting {node_exe} --ros-args --params-file {params}')
    node = start([node_exe, '--ros-args', '--params-file', params], 'planner_node', env)
    publisher = None
    try:
        say(f'starting {publisher_exe} (pictures go to out/)')
        publisher = start([publisher_exe, '--out', 'out', '--timeout', str(SCENARIO_TIMEOUT)],
                          'scenario_publisher', env)
        remaining = TOTAL_BUDGET - STOP_TIMEOUT - (time.monotonic() - began)
        try:
            publisher_code = publisher.wait(timeout=max(remaining, 1.0))
            publisher.relay.join(timeout=2.0)
        except subprocess.TimeoutExpired:
            say('scenario_publisher did not finish in time; stopping it')
            publisher_code = stop(publisher, 'scenario_publisher')
            publisher_code = 1 if publisher_code in (0, None) else publisher_code
        say(f'scenario_publisher exited with {publisher_code}')
        if node.poll() is not None:
            say(f'planner_node exited early with {node.returncode}')
            return 1
    except KeyboardInterrupt:
        say('interrupted; stopping both processes')
        if publisher is not None:
            stop(publisher, 'scenario_publisher')
        stop(node, 'planner_node')
        return 130
    say('stopping planner_node with SIGINT')
    node_code = stop(node, 'planner_node')
    say(f'planner_node exited with {node_code}')
    elapsed = time.monotonic() - began
    if publisher_code == 0 and node_code == 0:
        say(f'demo succeeded in {elapsed:.1f} s: a plan, a new obstacle across it, a replan '
            f'that avoids it (pictures in out/)')
        return 0
    say(f'demo FAILED after {elapsed:.1f} s (scenario_publisher {publisher_code}, '
        f'planner_node {node_code})')
    return 1


if __name__ == '__main__':
    sys.exit(main())
