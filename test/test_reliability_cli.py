"""
The command line with bad files and bad options: exit 2, one line, no traceback.

Every refusal is one line on stderr that names the file (or option), the field and the
problem, and nothing is planned (stdout stays empty). Hard but valid scenes plan, or end
with exit 1 and a status; they never crash.
"""
import json
import pathlib
import subprocess
import sys

from cfs_planner import cli
import numpy as np
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SEED = ROOT / 'config' / 'scenes' / 'seed.yaml'

GOOD = {
    'bounds': {'min': [0.0, 0.0], 'max': [10.0, 6.0]},
    'start': [1.0, 1.0],
    'goal': [9.0, 5.0],
    'obstacles': [{'id': 1, 'points': [[4, 2], [6, 2], [6, 4], [4, 4]]}],
}


def run_main(capsys, *args):
    """Run the command line in-process; return (exit status, stdout, stderr)."""
    try:
        code = cli.main(['plan', *map(str, args)])
    except SystemExit as done:  # argparse exits on its own errors
        code = done.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_one_line_refusal(code, out, err, *words):
    assert code == 2, (code, out, err)
    assert out == '', 'nothing is planned or printed on stdout'
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert 'Traceback' not in err and ': error: ' in lines[0]
    for word in words:
        assert word in lines[0], (word, lines[0])


def write(tmp_path, text, name='bad.yaml'):
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text if isinstance(text, str) else yaml.safe_dump(text))
    return path


def changed(**changes):
    data = json.loads(json.dumps(GOOD))
    for key, value in changes.items():
        if value is KeyError:
            del data[key]
        else:
            data[key] = value
    return data


BAD_FILES = {
    'not yaml': ('bounds: {min: [0, 0]\n  max: ][\n', ['not valid YAML', 'line']),
    'yaml but a number': ('42\n', ['expected a mapping']),
    'empty': ('', ['empty']),
    'missing start': (changed(start=KeyError), ['start', 'missing field']),
    'missing bounds': (changed(bounds=KeyError), ['bounds', 'missing field']),
    'start of strings': (changed(start=['one', 'two']), ['start[0]', 'expected a number']),
    'bounds min of strings': (changed(bounds={'min': ['a', 0], 'max': [1, 1]}),
                              ['bounds.min[0]', 'expected a number']),
    'radius is a boolean': (changed(robot_radius=True), ['robot_radius', 'boolean']),
    'negative radius': (changed(robot_radius=-0.25), ['robot_radius', 'must be >= 0']),
    'radius NaN (.nan)': ('bounds: {min: [0, 0], max: [10, 6]}\nstart: [1, 1]\n'
                          'goal: [9, 5]\nrobot_radius: .nan\n', ['robot_radius', 'finite']),
    'obstacles a string': (changed(obstacles='many'), ['obstacles', 'expected a list']),
    'points a mapping': (changed(obstacles=[{'id': 3, 'points': {'x': 1}}]),
                         ['obstacles[0].points', 'expected a list']),
    'point with three numbers': (changed(obstacles=[{'id': 3, 'points': [[1, 1, 1], [2, 1],
                                                                         [2, 2]]}]),
                                 ['obstacles[0].points[0]', 'expected [x, y]']),
    'id a float': (changed(obstacles=[{'id': 1.5, 'points': [[1, 1], [2, 1], [2, 2]]}]),
                   ['obstacles[0].id', 'expected an integer']),
    'two points': (changed(obstacles=[{'id': 3, 'points': [[1, 1], [2, 2]]}]),
                   ['obstacles[0].points (id 3)', '3 distinct']),
    'repeated points': (changed(obstacles=[{'id': 3, 'points': [[1, 1], [1, 1], [2, 2],
                                                                [2, 2], [1, 1]]}]),
                        ['obstacles[0].points (id 3)', '3 distinct']),
    'zero area': (changed(obstacles=[{'id': 3, 'points': [[1, 1], [2, 2], [3, 3], [2, 2]]}]),
                  ['obstacles[0].points (id 3)', 'zero area']),
    'bow tie': (changed(obstacles=[{'id': 3, 'points': [[1, 1], [2, 2], [2, 1], [1, 2]]}]),
                ['obstacles[0].points (id 3)', 'not simple']),
    'infinite vertex (.inf)': ('bounds: {min: [0, 0], max: [10, 6]}\nstart: [1, 1]\n'
                               'goal: [9, 5]\nobstacles:\n'
                               '  - {id: 4, points: [[1, 1], [2, .inf], [2, 2]]}\n',
                               ['obstacles[0].points[1][1]', 'finite']),
    'vertex 1e300': (changed(obstacles=[{'id': 3, 'points': [[1, 1], [1e300, 1], [2, 2]]}]),
                     ['obstacles[0].points[1]', 'not supported']),
    'bounds 1e300': (changed(bounds={'min': [0, 0], 'max': [1e300, 6]}),
                     ['bounds', 'not supported']),
    'bounds zero width': (changed(bounds={'min': [0, 0], 'max': [0, 6]}),
                          ['bounds', 'must be below']),
    'goal outside': (changed(goal=[9, 7]), ['goal', 'outside the bounds']),
    'duplicate ids': (changed(obstacles=[{'id': 2, 'points': [[1, 1], [2, 1], [2, 2]]},
                                         {'id': 2, 'points': [[7, 1], [8, 1], [8, 2]]}]),
                      ['obstacles[1].id', 'already used']),
    'typo in a key': (changed(robot_radus=0.1), ['robot_radus', 'unknown key']),
    'binary': (b'\x89PNG\r\n\x1a\n\x00\x00', ['not a text file']),
}


@pytest.mark.parametrize('content, words', BAD_FILES.values(), ids=BAD_FILES)
def test_a_bad_scene_file_exits_2_with_one_line_naming_file_and_field(
        tmp_path, capsys, content, words):
    good = write(tmp_path, GOOD, 'good.yaml')
    bad = write(tmp_path, content)
    code, out, err = run_main(capsys, good, bad, '--json')
    assert_one_line_refusal(code, out, err, str(bad), *words)


def test_files_that_cannot_be_read_exit_2(tmp_path, capsys):
    for path in (tmp_path / 'missing.yaml', tmp_path):
        code, out, err = run_main(capsys, path)
        assert_one_line_refusal(code, out, err, str(path), 'cannot read the file')


BAD_OPTIONS = {
    'waypoints above the limit': (['--waypoints', '10001'], '--waypoints'),
    'negative waypoints': (['--waypoints', '-3'], '--waypoints'),
    'fractional waypoints': (['--waypoints', '1.5'], '--waypoints'),
    'waypoints without a value': (['--waypoints'], '--waypoints'),
    'max iterations above the limit': (['--max-iterations', '10001'], '--max-iterations'),
    'negative smoothness': (['--weight-smoothness', '-1'], '--weight-smoothness'),
    'NaN length weight': (['--weight-length', 'nan'], '--weight-length'),
    'infinite reference weight': (['--weight-reference', 'inf'], '--weight-reference'),
    'negative radius': (['--robot-radius', '-0.1'], '--robot-radius'),
    'infinite radius': (['--robot-radius', 'inf'], '--robot-radius'),
    'negative budget': (['--time-budget', '-1'], '--time-budget'),
    'NaN budget': (['--time-budget', 'nan'], '--time-budget'),
    'negative tolerance': (['--tolerance', '-0.1'], '--tolerance'),
    'unknown initialisation': (['--initialization', 'random'], '--initialization'),
    'unknown option': (['--speed', '3'], '--speed'),
}


@pytest.mark.parametrize('args, option', BAD_OPTIONS.values(), ids=BAD_OPTIONS)
def test_a_bad_option_exits_2_with_one_line_naming_it(capsys, args, option):
    code, out, err = run_main(capsys, SEED, *args)
    assert_one_line_refusal(code, out, err, option)


def test_no_scene_at_all_exits_2(capsys):
    code, out, err = run_main(capsys)
    assert_one_line_refusal(code, out, err, 'SCENE.yaml')


def test_hard_but_valid_scenes_plan_or_fail_with_a_status(tmp_path, capsys):
    t = np.linspace(0.0, 2.0 * np.pi, 2000, endpoint=False)
    ring = np.c_[5.0 + 1.5 * np.cos(t), 3.0 + 1.5 * np.sin(t)].tolist()
    scenes = {
        'thousands.yaml': (changed(start=[0.5, 3], goal=[9.5, 3],
                                   obstacles=[{'id': 1, 'points': ring}]), 'ok'),
        'outside.yaml': (changed(obstacles=[{'id': 1, 'points': [[20, 20], [21, 20],
                                                                 [21, 21]]}]), 'ok'),
        'goal_is_start.yaml': (changed(goal=[1.0, 1.0]), 'ok'),
        'covers_all.yaml': (changed(obstacles=[{'id': 8, 'points': [[-1, -1], [11, -1],
                                                                    [11, 7], [-1, 7]]}]),
                            'start_in_collision'),
        'covers_goal.yaml': (changed(obstacles=[{'id': 8, 'points': [[8, 4], [10, 4],
                                                                     [10, 6], [8, 6]]}]),
                             'goal_in_collision'),
    }
    paths = [write(tmp_path, data, name) for name, (data, _) in scenes.items()]
    code, out, err = run_main(capsys, *paths, '--json')
    assert code == 1, err
    assert 'Traceback' not in err
    records = [json.loads(line) for line in out.splitlines()]
    assert [r['status'] for r in records] == [s for _, s in scenes.values()]
    for record in records:
        assert (record['path'] == []) == (record['status'] != 'ok')
    # a huge radius is a status, not a crash
    code, out, err = run_main(capsys, paths[1], '--robot-radius', '1e300')
    assert code == 1 and 'start_in_collision' in out and err == ''


def test_the_process_prints_no_traceback_for_a_bad_file_or_option(tmp_path):
    bad = write(tmp_path, changed(robot_radius=-1.0))
    for args, words in (([bad], [str(bad), 'robot_radius']),
                        ([SEED, '--waypoints', '0'], ['--waypoints'])):
        done = subprocess.run([sys.executable, '-m', 'cfs_planner', 'plan', *map(str, args)],
                              cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert done.returncode == 2 and done.stdout == ''
        assert len(done.stderr.splitlines()) == 1 and 'Traceback' not in done.stderr
        assert all(w in done.stderr for w in words), done.stderr


# ---- bad map files ----------------------------------------------------------------------

MAP_KEYS = {'image': 'm.pgm', 'resolution': 0.5, 'origin': [0.0, 0.0, 0.0], 'negate': 0,
            'occupied_thresh': 0.65, 'free_thresh': 0.25}


def map_yaml(**changes):
    keys = dict(MAP_KEYS)
    for key, value in changes.items():
        if value is KeyError:
            del keys[key]
        else:
            keys[key] = value
    return yaml.safe_dump(keys)


def pgm(rows=8, cols=8):
    return f'P5\n{cols} {rows}\n255\n'.encode() + bytes([254] * (rows * cols))


BAD_MAPS = {
    'image missing': ({'map.yaml': map_yaml(image='gone.pgm')}, ['gone.pgm', 'no such file']),
    'image not an image': ({'map.yaml': map_yaml(), 'm.pgm': b'hello, not a picture\n'},
                           ['m.pgm', 'not an image']),
    'image truncated': ({'map.yaml': map_yaml(), 'm.pgm': pgm()[:-20]},
                        ['m.pgm', 'cannot read the image']),
    'resolution missing': ({'map.yaml': map_yaml(resolution=KeyError)},
                           ['resolution', 'missing']),
    'resolution zero': ({'map.yaml': map_yaml(resolution=0)}, ['resolution', '> 0']),
    'resolution not a number': ({'map.yaml': map_yaml(resolution='fine')},
                                ['resolution', 'expected a number']),
    'thresholds the wrong way': ({'map.yaml': map_yaml(occupied_thresh=0.2, free_thresh=0.3)},
                                 ['occupied_thresh', 'above', 'free_thresh']),
    'origin of two numbers': ({'map.yaml': map_yaml(origin=[0.0, 0.0])},
                              ['origin', 'three numbers']),
    'map not yaml': ({'map.yaml': 'image: [m.pgm\nresolution: 0.5\n'}, ['not valid YAML']),
    'map path that does not exist': ({}, ['map:', 'map.yaml', 'no such file']),
}


@pytest.mark.parametrize('files, words', BAD_MAPS.values(), ids=BAD_MAPS)
def test_a_bad_map_file_exits_2_with_one_line_naming_scene_map_and_problem(
        tmp_path, capsys, files, words):
    if 'm.pgm' not in files:
        (tmp_path / 'm.pgm').write_bytes(pgm())
    for name, content in files.items():
        write(tmp_path, content, name)
    good = write(tmp_path, GOOD, 'good.yaml')
    scene = write(tmp_path, 'map: map.yaml\nstart: [1, 1]\ngoal: [3, 3]\n', 'scene.yaml')
    code, out, err = run_main(capsys, good, scene, '--json')
    assert_one_line_refusal(code, out, err, str(scene), *words)
    if files:
        assert 'map.yaml' in err


def test_a_good_map_scene_next_to_the_bad_ones_plans(tmp_path, capsys):
    (tmp_path / 'm.pgm').write_bytes(pgm())
    write(tmp_path, map_yaml(), 'map.yaml')
    scene = write(tmp_path, 'map: map.yaml\nstart: [1, 1]\ngoal: [3, 3]\n', 'scene.yaml')
    code, out, err = run_main(capsys, scene, '--json')
    assert code == 0, err
    record = json.loads(out)
    assert record['status'] == 'ok' and record['path'][-1] == [3.0, 3.0]


def test_a_bad_map_in_a_process_prints_no_traceback(tmp_path):
    write(tmp_path, map_yaml(resolution=-1), 'map.yaml')
    (tmp_path / 'm.pgm').write_bytes(pgm())
    scene = write(tmp_path, 'map: map.yaml\nstart: [1, 1]\ngoal: [3, 3]\n', 'scene.yaml')
    done = subprocess.run([sys.executable, '-m', 'cfs_planner', 'plan', str(scene)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ''
    assert len(done.stderr.splitlines()) == 1 and 'Traceback' not in done.stderr
    assert 'scene.yaml' in done.stderr and 'resolution' in done.stderr


@pytest.mark.parametrize('args, option', [
    (['--start', '1'], '--start'),
    (['--goal', 'a', 'b'], '--goal'),
    (['--path-resolution', '-1'], '--path-resolution'),
    (['--path-resolution', '1e-5'], '--path-resolution'),
])
def test_bad_map_options_exit_2_naming_them(capsys, args, option):
    code, out, err = run_main(capsys, SEED, *args)
    assert_one_line_refusal(code, out, err, option)
