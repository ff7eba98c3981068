"""
``make demo``: the installed planner_node and scenario_publisher, as two processes.

Finds both executables through the ament index, as ``ros2 run`` does
(``<prefix>/lib/cfs_planner/<name>``) and runs two scenarios, one after the other, each
with a planner_node of its own (the installed ``config/planner.yaml``, plus the scenario's
robot radius) and a scenario_publisher, on a fresh random ROS_DOMAIN_ID (loopback only)
so that nothing else on the machine joins in: the seed's polygons, then Nav2's depot map
published as an OccupancyGrid (``config/scenes/maps/demo_depot.yaml``). When a publisher
has finished, its node is stopped with SIGINT and must exit cleanly. Exit 0 when all
did; everything is over within a minute.

    source install/setup.bash && python -m cfs_planner.ros.demo
"""
from dataclasses import dataclass
import os
import random
import signal
import subprocess
import sys
import threading
import time
from typing import Tuple

from ament_index_python.packages import (get_package_prefix, get_package_share_directory,
                                         PackageNotFoundError)

PACKAGE = 'cfs_planner'
TOTAL_BUDGET = 55.0      # s, the whole demo
SCENARIO_TIMEOUT = 12.0  # s, a publisher's wait for the planner and for each plan
STOP_TIMEOUT = 5.0       # s, for a node to exit after SIGINT


@dataclass(frozen=True)
class Demo:
    """One scenario: what it shows, the node's extra parameters, the publisher's options."""

    title: str
    node_params: Tuple[str, ...]
    publisher_args: Tuple[str, ...]


SCENARIOS = (
    Demo('the seed: four polygons, then a 0.4 m square across the plan', (),
         ('--prefix', 'scenario')),
    # The scene's robot radius is the node's: the publisher checks the plans with it.
    Demo("Nav2's depot map as an OccupancyGrid, then a 1 m square in the aisle",
         ('robot_radius:=0.2',),
         ('--scene', '{share}/config/scenes/maps/demo_depot.yaml', '--side', '1.0',
          '--prefix', 'scenario_map')),
)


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


def run_scenario(demo, node_exe, publisher_exe, params, share, env, deadline):
    """Run one scenario's node and publisher; return (publisher code, node code)."""
    env = dict(env, ROS_DOMAIN_ID=str(random.SystemRandom().randint(1, 101)))
    node_cmd = [node_exe, '--ros-args', '--params-file', params]
    for param in demo.node_params:
        node_cmd += ['-p', param]
    say(f'scenario: {demo.title}')
    say(f'ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} (loopback only)')
    say(f'starting {" ".join(node_cmd)}')
    node = start(node_cmd, 'planner_node', env)
    publisher = None
    try:
        args = [a.format(share=share) for a in demo.publisher_args]
        say(f'starting {publisher_exe} {" ".join(args)} (pictures and points go to out/)')
        publisher = start([publisher_exe, '--out', 'out', '--timeout', str(SCENARIO_TIMEOUT)]
                          + args, 'scenario_publisher', env)
        try:
            publisher_code = publisher.wait(timeout=max(deadline - time.monotonic(), 1.0))
            publisher.relay.join(timeout=2.0)
        except subprocess.TimeoutExpired:
            say('scenario_publisher did not finish in time; stopping it')
            publisher_code = stop(publisher, 'scenario_publisher')
            publisher_code = 1 if publisher_code in (0, None) else publisher_code
        say(f'scenario_publisher exited with {publisher_code}')
        if node.poll() is not None:
            say(f'planner_node exited early with {node.returncode}')
            return publisher_code, node.returncode or 1
    except KeyboardInterrupt:
        say('interrupted; stopping both processes')
        if publisher is not None:
            stop(publisher, 'scenario_publisher')
        stop(node, 'planner_node')
        raise
    say('stopping planner_node with SIGINT')
    node_code = stop(node, 'planner_node')
    say(f'planner_node exited with {node_code}')
    return publisher_code, node_code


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
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_LOCALHOST_ONLY', None)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    failed = []
    for k, demo in enumerate(SCENARIOS):
        # Each scenario may use what is left of the budget, less the node stops still due.
        deadline = began + TOTAL_BUDGET - STOP_TIMEOUT * (len(SCENARIOS) - k)
        try:
            codes = run_scenario(demo, node_exe, publisher_exe, params, share, env, deadline)
        except KeyboardInterrupt:
            return 130
        if codes != (0, 0):
            failed.append(f'{demo.title} (scenario_publisher {codes[0]}, planner_node '
                          f'{codes[1]})')
    elapsed = time.monotonic() - began
    if not failed:
        say(f'demo succeeded in {elapsed:.1f} s: in each scenario a plan, a new obstacle '
            f'across it, a replan that avoids it (pictures and points in out/)')
        return 0
    say(f'demo FAILED after {elapsed:.1f} s: ' + '; '.join(failed))
    return 1


if __name__ == '__main__':
    sys.exit(main())
