"""The command line: exit codes, JSON lines, one-line errors, pictures, the bench hand-over."""
import json
import pathlib
import subprocess
import sys
import types

from cfs_planner import cli
from cfs_planner.core.scene_file import load_scene
import pytest
import shapely
from shapely.geometry import LineString, Point
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENES = ROOT / 'config' / 'scenes'
SHIPPED = sorted(SCENES.glob('*.yaml'))
SEED = SCENES / 'seed.yaml'
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def run(*args):
    return subprocess.run([sys.executable, '-m', 'cfs_planner', *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def assert_collision_free(scene, path):
    """Check a path independently: segments against every polygon, points in the bounds."""
    assert len(path) >= 2
    assert path[0] == pytest.approx(list(scene.start), abs=1e-9)
    assert path[-1] == pytest.approx(list(scene.goal), abs=1e-9)
    r = scene.robot_radius
    b = scene.bounds
    for x, y in path:
        assert b.min_x + r - 1e-7 <= x <= b.max_x - r + 1e-7
        assert b.min_y + r - 1e-7 <= y <= b.max_y - r + 1e-7
    for k in range(len(path) - 1):
        segment = LineString([path[k], path[k + 1]])
        for ob in scene.obstacles:
            if r > 0:
                assert segment.distance(ob.polygon) >= r - 1e-7, (k, ob.id)
            else:  # may touch an edge or a corner, never enter the interior
                assert not shapely.relate_pattern(segment, ob.polygon, 'T********'), (k, ob.id)
                assert not ob.polygon.contains(Point(path[k]))


def enclosed_goal_scene(tmp_path):
    """Write a scene whose goal sits in a closed box of four touching walls."""
    data = {
        'bounds': {'min': [0, 0], 'max': [10, 6]},
        'start': [1, 1], 'goal': [7, 3],
        'obstacles': [
            {'id': 1, 'points': [[5, 1], [9, 1], [9, 1.5], [5, 1.5]]},
            {'id': 2, 'points': [[5, 4.5], [9, 4.5], [9, 5], [5, 5]]},
            {'id': 3, 'points': [[5, 1.5], [5.5, 1.5], [5.5, 4.5], [5, 4.5]]},
            {'id': 4, 'points': [[8.5, 1.5], [9, 1.5], [9, 4.5], [8.5, 4.5]]},
        ],
    }
    path = tmp_path / 'enclosed.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def test_every_shipped_scene_plans_collision_free_as_json():
    done = run('plan', *SHIPPED, '--json')
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''
    lines = done.stdout.splitlines()
    assert len(lines) == len(SHIPPED)
    for line, path in zip(lines, SHIPPED):
        record = json.loads(line)
        assert {'scene', 'status', 'path', 'length', 'iterations', 'time_s',
                'reason'} <= set(record)
        assert record['scene'] == str(path) and record['status'] == 'ok', record['reason']
        scene = load_scene(path)
        assert_collision_free(scene, record['path'])
        length = sum(LineString(record['path'][k:k + 2]).length
                     for k in range(len(record['path']) - 1))
        assert record['length'] == pytest.approx(length, rel=1e-9)
        assert len(record['path']) == 50 + 2 and record['iterations'] >= 1


def test_text_output_and_exit_1_when_a_scene_has_no_path(tmp_path):
    enclosed = enclosed_goal_scene(tmp_path)
    done = run('plan', SEED, enclosed, '--waypoints', '20')
    assert done.returncode == 1 and done.stderr == '', done.stderr
    seed_line, enclosed_line = done.stdout.splitlines()
    assert seed_line.startswith(f'{SEED}: ok, length ') and '22 points' in seed_line
    assert enclosed_line.startswith(f'{enclosed}: no_path')


def test_bad_scene_file_exits_2_with_one_line_and_plans_nothing(tmp_path):
    data = yaml.safe_load(SEED.read_text())
    data['obstacles'][1]['points'][2] = ['six', 6]
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump(data))
    done = run('plan', SEED, bad, '--json')
    assert done.returncode == 2
    assert done.stdout == ''  # the good scene before it was not planned either
    lines = done.stderr.splitlines()
    assert len(lines) == 1, done.stderr
    assert str(bad) in lines[0] and 'obstacles[1].points[2][0]' in lines[0]
    assert 'expected a number' in lines[0] and 'Traceback' not in done.stderr


def test_bad_options_exit_2_with_one_line():
    for args, expected in ((['--waypoints', '0'], '--waypoints'),
                           (['--obstacle-model', 'squares'], '--obstacle-model'),
                           (['--robot-radius', 'nan'], '--robot-radius')):
        done = run('plan', SEED, *args)
        assert done.returncode == 2, args
        assert len(done.stderr.splitlines()) == 1 and expected in done.stderr, done.stderr
        assert done.stdout == '' and 'Traceback' not in done.stderr


def test_plot_writes_one_png_per_scene(tmp_path):
    out = tmp_path / 'plan.png'
    done = run('plan', SEED, SCENES / 'disc_robot.yaml', '--plot', out, '--waypoints', '15')
    assert done.returncode == 0, done.stderr
    for name in ('plan-seed.png', 'plan-disc_robot.png'):
        data = (tmp_path / name).read_bytes()
        assert data.startswith(PNG_SIGNATURE) and len(data) > 10000
    assert not out.exists()


def test_help_lists_subcommands_and_exit_codes():
    top = run('--help')
    assert top.returncode == 0
    assert 'plan' in top.stdout and 'bench' in top.stdout
    plan = run('plan', '--help')
    assert plan.returncode == 0
    for text in ('exit status', '--json', '--plot', 'OUT-<scene>', 'examples', '--robot-radius',
                 '--time-budget', 'no_path'):
        assert text in plan.stdout, text


# ---- in process (fast) ----------------------------------------------------------------


def test_robot_radius_option_overrides_the_file(capsys):
    assert cli.main(['plan', str(SCENES / 'u_trap.yaml'), '--robot-radius', '0.25', '--json',
                     '--waypoints', '30']) == 0
    record = json.loads(capsys.readouterr().out)
    scene = load_scene(SCENES / 'u_trap.yaml').replace(robot_radius=0.25)
    assert_collision_free(scene, record['path'])


def test_radius_that_swallows_the_start_exits_1(capsys):
    assert cli.main(['plan', str(SEED), '--robot-radius', '0.3']) == 1
    assert 'start_in_collision' in capsys.readouterr().out


@pytest.mark.parametrize('args, message', [
    (['--weight-length', '0'], '--weight-length: must be > 0'),
    (['--weight-reference', '-1'], '--weight-reference: must be a finite number >= 0'),
    (['--max-iterations', '0'], '--max-iterations: must be an integer in'),
    (['--tolerance', 'inf'], '--tolerance: must be a finite number'),
    (['--time-budget', '0'], '--time-budget: must be > 0'),
    (['--waypoints', 'many'], "--waypoints: expected an integer, got 'many'"),
    (['--plot', '/nonexistent-dir/x.png'], '--plot: directory /nonexistent-dir does not exist'),
    (['--plot', 'x.jpeg'], "--plot: unsupported picture format '.jpeg'"),
])
def test_bad_option_messages(capsys, args, message):
    with pytest.raises(SystemExit) as info:
        code = cli.main(['plan', str(SEED), *args])
        raise SystemExit(code)
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert message in captured.err and len(captured.err.splitlines()) == 1
    assert captured.out == ''


def test_plot_names_for_several_scenes():
    assert cli.plot_paths('out/p.png', ['a/seed.yaml']) == ['out/p.png']
    assert cli.plot_paths('out/p.svg', ['a/seed.yaml', 'b/seed.yaml', 'maze.yaml']) == [
        'out/p-seed.svg', 'out/p-seed-2.svg', 'out/p-maze.svg']


def test_bench_without_benchmark_module_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'cfs_planner.benchmark', None)
    assert cli.main(['bench', '--quick']) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and 'benchmark is not available' in err


def test_bench_module_without_entry_points_is_one_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'cfs_planner.benchmark', types.ModuleType('stub'))
    assert cli.main(['bench']) == 2
    assert 'does not provide add_arguments() and run()' in capsys.readouterr().err


def test_bench_hands_over_arguments_and_exit_status(monkeypatch):
    seen = {}
    module = types.ModuleType('cfs_planner.benchmark')
    module.add_arguments = lambda parser: parser.add_argument('--rounds', type=int, default=1)

    def fake_run(args):
        seen['rounds'] = args.rounds
        return 3

    module.run = fake_run
    monkeypatch.setitem(sys.modules, 'cfs_planner.benchmark', module)
    assert cli.main(['bench', '--rounds', '7']) == 3
    assert seen == {'rounds': 7}


def test_library_chatter_on_stdout_does_not_corrupt_json(monkeypatch, capsys):
    import cfs_planner.core.planner as planner
    real_plan = planner.plan

    def chatty_plan(scene, config=None, warm_start=None):
        print('Polishing not needed - no active set detected at optimal point')
        return real_plan(scene, config)

    monkeypatch.setattr(planner, 'plan', chatty_plan)
    assert cli.main(['plan', str(SEED), str(SCENES / 'maze.yaml'), '--json']) == 0
    captured = capsys.readouterr()
    records = [json.loads(line) for line in captured.out.splitlines()]
    assert [r['status'] for r in records] == ['ok', 'ok']
    assert captured.err.count('Polishing not needed') == 2


def test_json_record_of_a_failed_plan(tmp_path, capsys):
    enclosed = enclosed_goal_scene(tmp_path)
    assert cli.main(['plan', str(enclosed), '--json']) == 1
    record = json.loads(capsys.readouterr().out)
    assert record['status'] == 'no_path' and record['path'] == []
    assert record['length'] is None and record['reason'] and record['name'] == 'enclosed'


# ---- map scenes -------------------------------------------------------------------------

MAP_SCENES = ROOT / 'config' / 'scenes' / 'maps'
MAPS = ROOT / 'maps'


def exact_cells(map_name, allow_unknown=False):
    """Return a shipped map's blocked cells as exact squares (read with Pillow, not the code)."""
    import numpy as np
    from PIL import Image
    info = yaml.safe_load((MAPS / f'{map_name}.yaml').read_text())
    pixels = np.asarray(Image.open(MAPS / info['image']), dtype=float)
    p = pixels / 255 if info.get('negate') else 1 - pixels / 255
    occupied = p > info['occupied_thresh']
    unknown = ~occupied & (p >= info['free_thresh'])
    blocked = (occupied | (unknown & (not allow_unknown)))[::-1]   # the image's top: high y
    rows, cols = np.nonzero(blocked)
    res = info['resolution']
    ox, oy = info['origin'][:2]
    return shapely.box(ox + cols * res, oy + rows * res, ox + (cols + 1) * res,
                       oy + (rows + 1) * res), (ox, oy, ox + blocked.shape[1] * res,
                                                oy + blocked.shape[0] * res)


def assert_valid_on_map(path, map_name, radius):
    cells, (x0, y0, x1, y1) = exact_cells(map_name)
    line = LineString(path)
    near = shapely.STRtree(cells).query(line, predicate='dwithin', distance=radius - 1e-3)
    assert len(near) == 0, f'{len(near)} blocked cells within the radius'
    assert shapely.box(x0 + radius - 1e-3, y0 + radius - 1e-3, x1 - radius + 1e-3,
                       y1 - radius + 1e-3).covers(line)


def segment_lengths(path):
    return [LineString(path[k:k + 2]).length for k in range(len(path) - 1)]


def test_map_scenes_plan_valid_on_the_exact_cells_and_convert_each_map_once(capsys):
    scenes = [MAP_SCENES / 'depot.yaml', MAP_SCENES / 'tb3_sandbox.yaml',
              MAP_SCENES / 'depot_boxes.yaml']
    assert cli.main(['plan', *map(str, scenes), '--json']) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r['status'] for r in records] == ['ok'] * 3
    depot, sandbox, boxes = records
    assert_valid_on_map(depot['path'], 'depot', 0.2)
    assert_valid_on_map(sandbox['path'], 'tb3_sandbox', 0.2)
    assert_valid_on_map(boxes['path'], 'depot', 0.2)
    # The boxes of depot_boxes.yaml (its own polygons) are avoided too.
    own = [shapely.Polygon(o['points']) for o in
           yaml.safe_load((MAP_SCENES / 'depot_boxes.yaml').read_text())['obstacles']]
    assert all(LineString(boxes['path']).distance(box) >= 0.2 - 1e-3 for box in own)
    assert boxes['length'] > depot['length']
    # Reading and converting: paid by the first scene on each map, not by the third.
    assert depot['map_time_s'] > 0 and sandbox['map_time_s'] > 0
    assert boxes['map_time_s'] == 0.0
    for record in records:
        assert record['time_s'] > 0
        # The default density on a map scene is the map's resolution (0.05 m).
        assert max(segment_lengths(record['path'])) <= 0.05 + 1e-9


def test_start_and_goal_options_query_pairs_on_a_map(capsys):
    assert cli.main(['plan', str(MAP_SCENES / 'depot.yaml'), '--start', '1', '1', '--goal',
                     '29', '14', '--json']) == 0
    record = json.loads(capsys.readouterr().out)
    assert record['status'] == 'ok'
    assert record['path'][0] == [1.0, 1.0] and record['path'][-1] == [29.0, 14.0]
    assert_valid_on_map(record['path'], 'depot', 0.2)


def test_start_option_outside_the_map_exits_2(capsys):
    assert cli.main(['plan', str(MAP_SCENES / 'depot.yaml'), '--start', '-5', '1']) == 2
    err = capsys.readouterr().err
    assert 'depot.yaml' in err and 'start' in err and 'outside' in err
    assert len(err.splitlines()) == 1


def test_path_resolution_option(capsys):
    assert cli.main(['plan', str(MAP_SCENES / 'tb3_sandbox.yaml'), str(SEED),
                     '--path-resolution', '0.03', '--json']) == 0
    sandbox, seed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    for record in (sandbox, seed):
        lengths = segment_lengths(record['path'])
        assert max(lengths) <= 0.03 + 1e-9 and len(lengths) > record['length'] / 0.03 - 1
    assert seed['map_time_s'] == 0.0
    assert cli.main(['plan', str(MAP_SCENES / 'tb3_sandbox.yaml'), '--path-resolution', '0',
                     '--json']) == 0
    sparse = json.loads(capsys.readouterr().out)
    assert len(sparse['path']) == 52   # the planned waypoints only
    assert sparse['length'] == pytest.approx(sandbox['length'], rel=1e-6)


def test_polygon_scenes_keep_their_waypoints_by_default(capsys):
    assert cli.main(['plan', str(SEED), '--json']) == 0
    record = json.loads(capsys.readouterr().out)
    assert len(record['path']) == 52 and record['map_time_s'] == 0.0


def test_plot_of_a_map_scene_draws_the_map(tmp_path):
    out = tmp_path / 'sandbox.png'
    done = run('plan', MAP_SCENES / 'tb3_sandbox.yaml', '--plot', out)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes().startswith(PNG_SIGNATURE) and out.stat().st_size > 20000
    assert 'map' in done.stdout and 'ms' in done.stdout
