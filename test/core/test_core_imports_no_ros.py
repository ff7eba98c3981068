"""The planning core stands without ROS: importing all of it loads no rclpy and no ROS message."""
import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[2] / 'cfs_planner' / 'core'


def core_modules():
    """Return the dotted name of every module under cfs_planner/core."""
    names = []
    for path in sorted(CORE.rglob('*.py')):
        parts = path.relative_to(CORE.parents[1]).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        names.append('.'.join(parts))
    return names


def test_the_core_has_modules_to_check():
    names = core_modules()
    assert 'cfs_planner.core.planner' in names
    assert len(names) >= 10


def test_importing_every_core_module_loads_no_ros():
    # A fresh interpreter: this pytest process may already hold rclpy from other tests.
    probe = (
        'import importlib, sys\n'
        f'for name in {core_modules()!r}:\n'
        '    importlib.import_module(name)\n'
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in\n"
        "             ('rclpy', 'rcl_interfaces', 'geometry_msgs', 'nav_msgs', 'std_msgs',\n"
        "              'builtin_interfaces', 'ament_index_python')\n"
        "             or m.startswith('cfs_planner.ros'))\n"
        "print(' '.join(bad))\n"
    )
    done = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                          timeout=120, cwd=CORE.parents[1])
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '', f'the core imported ROS modules: {done.stdout.strip()}'
