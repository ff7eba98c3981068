"""The colcon-built package is what `ros2 run cfs_planner planner_node` would find."""
import ast
import os
import pathlib
import sys
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
EXECUTABLES = ('planner_node', 'scenario_publisher')
# The rosdep key of every third-party module the package or its tests import. A new import
# fails the tests below until it is added here and to package.xml.
ROSDEP_KEYS = {
    'ament_flake8': 'ament_flake8',
    'ament_index_python': 'ament_index_python',
    'ament_pep257': 'ament_pep257',
    'builtin_interfaces': 'builtin_interfaces',
    'contourpy': 'python3-contourpy',   # no rosdep rule upstream: rosdep/cfs_planner.yaml
    'diagnostic_msgs': 'diagnostic_msgs',
    'geometry_msgs': 'geometry_msgs',
    'hypothesis': 'python3-hypothesis',
    'matplotlib': 'python3-matplotlib',
    'nav_msgs': 'nav_msgs',
    'numpy': 'python3-numpy',
    'osqp': 'python3-osqp-pip',     # no rosdep rule upstream: rosdep/cfs_planner.yaml
    'PIL': 'python3-pil',
    'pytest': 'python3-pytest',
    'rcl_interfaces': 'rcl_interfaces',
    'rclpy': 'rclpy',
    'rosgraph_msgs': 'rosgraph_msgs',
    'scipy': 'python3-scipy',
    'shapely': 'python3-shapely',
    'std_srvs': 'std_srvs',
    'visualization_msgs': 'visualization_msgs',
    'yaml': 'python3-yaml',
}
# Imported only by the benchmark's baselines, which run in their own environment
# (requirements-bench.txt, `make bench`), not by the node or the command line.
BENCH_ONLY = {'cvxpy': 'cvxpy', 'extremitypathfinder': 'extremitypathfinder',
              'skimage': 'scikit-image', 'ompl': 'ompl'}


def third_party_imports(folder):
    """Return {top-level module: first file importing it} over ``folder``'s Python files."""
    # The package, and the tests' own helper modules (ros_fixtures, path_oracle, ...).
    local = {'cfs_planner'} | {p.stem for p in (REPO / 'test').rglob('*.py')}
    found = {}
    for path in sorted((REPO / folder).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names and top not in local:
                    found.setdefault(top, str(path.relative_to(REPO)))
    return found


def dependencies(kind):
    return {e.text.strip() for e in ET.parse(REPO / 'package.xml').getroot().findall(kind)}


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


def test_every_module_the_package_imports_is_a_run_time_dependency():
    exec_deps = dependencies('exec_depend')
    for module, where in third_party_imports('cfs_planner').items():
        if module in BENCH_ONLY:
            continue
        assert module in ROSDEP_KEYS, \
            f'{where} imports {module}: add its rosdep key to package.xml and ROSDEP_KEYS'
        assert ROSDEP_KEYS[module] in exec_deps, \
            f'{where} imports {module}: package.xml lacks <exec_depend>{ROSDEP_KEYS[module]}'
    assert {'python3-pil', 'python3-osqp-pip', 'python3-scipy', 'python3-matplotlib'} <= \
        exec_deps


def test_every_module_the_tests_import_is_a_dependency():
    deps = dependencies('exec_depend') | dependencies('test_depend')
    for module, where in third_party_imports('test').items():
        assert module in ROSDEP_KEYS, f'{where} imports {module}: add it to ROSDEP_KEYS'
        assert ROSDEP_KEYS[module] in deps, \
            f'{where} imports {module}: package.xml lacks <test_depend>{ROSDEP_KEYS[module]}'


def test_every_declared_key_is_a_module_or_a_ros_package_in_use():
    keys = set(ROSDEP_KEYS.values())
    for key in dependencies('exec_depend') | dependencies('test_depend'):
        assert key in keys, f'package.xml declares {key}, which no module maps to'


def test_keys_without_an_upstream_rule_are_defined_in_the_shipped_rosdep_file():
    rules = yaml.safe_load((REPO / 'rosdep' / 'cfs_planner.yaml').read_text())
    pinned = {line.split('==')[0].strip().lower()
              for line in (REPO / 'requirements.txt').read_text().splitlines()
              if '==' in line and not line.startswith('#')}
    exec_deps = dependencies('exec_depend')
    assert set(rules) <= exec_deps, 'rosdep/cfs_planner.yaml defines only keys in use'
    assert {k for k in exec_deps if k.endswith('-pip')} <= set(rules)
    for key, rule in rules.items():
        for platform in ('debian', 'ubuntu'):
            assert platform in rule, f'{key}: no rule for {platform}'
            if isinstance(rule[platform], dict):   # a pip rule: the package is pinned
                for package in rule[platform]['pip']['packages']:
                    assert package.lower() in pinned, f'{package} ({key}) is not pinned'


def test_benchmark_only_modules_are_in_the_benchmark_requirements():
    text = (REPO / 'requirements-bench.txt').read_text().lower()
    imported = third_party_imports('cfs_planner')
    for module, requirement in BENCH_ONLY.items():
        assert module in imported, f'{module} is no longer imported: drop it from BENCH_ONLY'
        assert f'{requirement}' in text, f'{requirement} is missing from requirements-bench.txt'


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
