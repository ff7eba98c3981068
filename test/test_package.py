"""The colcon-built package is what `ros2 run cfs_planner planner_node` would find."""
import os
import pathlib
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
EXECUTABLES = ('planner_node', 'scenario_publisher')


def _require_install():
    if 'AMENT_PREFIX_PATH' not in os.environ:
        pytest.fail('AMENT_PREFIX_PATH is not set: run the suite with `make test`, which builds '
                    'the package with colcon and sources install/setup.bash')


def test_package_xml_declares_ament_python_and_its_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'cfs_planner'
    assert root.find('export/build_type').text == 'ament_python'
    email = root.find('maintainer').get('email')
    local, _, domain = email.partition('@')
    assert local and '.' in domain, f'maintainer e-mail {email!r} is not valid'
    exec_deps = {e.text for e in root.findall('exec_depend')}
    assert exec_deps >= {'rclpy', 'geometry_msgs', 'nav_msgs', 'visualization_msgs',
                         'diagnostic_msgs', 'std_srvs', 'python3-numpy', 'python3-shapely',
                         'python3-yaml'}
    test_deps = {e.text for e in root.findall('test_depend')}
    assert test_deps >= {'ament_flake8', 'ament_pep257', 'python3-pytest'}


def test_ament_index_resolves_the_installed_executables():
    _require_install()
    prefix = pathlib.Path(get_package_prefix('cfs_planner')).resolve()
    assert prefix == (REPO / 'install').resolve(), \
        f'cfs_planner resolves to {prefix}, not to the install/ of this checkout'
    for name in EXECUTABLES:
        exe = prefix / 'lib' / 'cfs_planner' / name
        assert exe.is_file(), f'{exe} is missing'
        assert os.access(exe, os.X_OK), f'{exe} is not executable'


def test_share_holds_package_xml_and_config():
    _require_install()
    share = pathlib.Path(get_package_share_directory('cfs_planner'))
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'planner.yaml').is_file()
    installed = sorted(p.name for p in (share / 'config' / 'scenes').glob('*.yaml'))
    shipped = sorted(p.name for p in (REPO / 'config' / 'scenes').glob('*.yaml'))
    assert installed == shipped and 'seed.yaml' in installed
