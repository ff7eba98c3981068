"""Smoke test of the benchmark: one small scene, the methods this environment has."""
import argparse
import importlib.util
import json
import os

from cfs_planner.benchmark import add_arguments, run
from cfs_planner.benchmark import report
from cfs_planner.benchmark.baselines import MethodResult, straight_points
from cfs_planner.benchmark.runner import judge
from cfs_planner.benchmark.scenes import shipped_scenes
from cfs_planner.core.collision import CollisionChecker
import numpy as np
from path_oracle import path_problem


def _args(argv):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    return parser.parse_args(argv)


def _no_nan(text):
    raise ValueError(f'results.json holds {text}, which is not JSON')


def test_benchmark_runs_on_the_seed_scene(tmp_path, capsys):
    out = tmp_path / 'bench'
    rc = run(_args(['--quick', '--scenes', 'seed', '--kinds', 'none', '--no-scaling',
                    '--no-node', '--no-plots', '--no-maps', '--quiet', '--out', str(out)]))
    assert rc == 0
    doc = json.loads((out / 'results.json').read_text(), parse_constant=_no_nan)
    methods = doc['methods']
    for name, module in (('seed_cvxpy', 'cvxpy'), ('exact_vg', 'extremitypathfinder')):
        has = importlib.util.find_spec(module) is not None
        assert methods[name]['available'] is has
        if not has:
            assert module in methods[name]['unavailable_reason']
    assert methods['cfs_default']['available'] and methods['slsqp']['available']

    seed = next(s for s in shipped_scenes() if s.name == 'seed').scene
    ran = {r['method'] for r in doc['records']}
    assert {'cfs_default', 'cfs_seed', 'slsqp'} <= ran
    assert all(methods[m]['available'] for m in ran)
    for r in doc['records']:
        assert r['scene'] == 'seed' and r['time_s'] > 0
        if r['path'] is not None:   # the recorded verdict agrees with an independent check
            problem = path_problem(seed, np.array(r['path']))
            assert r['collision_free'] == (problem is None), (r['method'], problem)
    default = [r for r in doc['records'] if r['method'] == 'cfs_default']
    assert len(default) >= 2 and all(r['success'] and r['collision_free'] for r in default)
    assert default[0]['cold'] and not default[1]['cold']
    row = next(r for r in doc['summary']
               if r['method'] == 'cfs_default' and r['kind'] == 'seed')
    assert row['success_rate'] == 1.0 and row['collision_free_rate'] == 1.0

    table = (out / 'results.md').read_text()
    assert '| CFS default (polygon, global) | seed | 1 (' in table
    assert '| SLSQP (scipy) on the non-convex problem | seed | 1 (' in table
    if not methods['seed_cvxpy']['available']:
        assert '- seed_cvxpy: unavailable (cvxpy is not installed' in table
    assert table.strip() in capsys.readouterr().out
    assert (out / 'README-section.md').read_text().startswith('## Benchmark')


def test_a_colliding_path_is_a_failure_however_short():
    bench = next(s for s in shipped_scenes() if s.name == 'seed')
    checker = CollisionChecker(bench.scene)
    line = straight_points(bench.scene, 10)
    line[:, 1] += 1.0          # y = 1: through obstacles 1 and 3, shorter than any detour
    assert 'obstacle 1' in path_problem(bench.scene, line)
    verdict = judge(bench, checker, MethodResult(True, line, 'optimal'))
    assert verdict['claimed'] and not verdict['success'] and not verdict['collision_free']
    assert 'obstacle 1' in verdict['collision']
    # Both ends free, only the segment between them crosses obstacle 1.
    chord = np.array([[0.0, 0.5], [10.0, 0.5]])
    assert path_problem(bench.scene, chord[:1]) is None
    assert 'segment 0 enters obstacle 1' in path_problem(bench.scene, chord)
    verdict = judge(bench, checker, MethodResult(True, chord, 'optimal'))
    assert not verdict['success'] and not verdict['collision_free']
    assert 'segment 0' in verdict['collision']


def test_first_plan_target_takes_the_worst_scene_and_fails_on_a_failed_plan():
    rows = [{'scene': 'a', 'ok': True, 'first_median_s': 0.030, 'replan_median_s': 0.010},
            {'scene': 'b', 'ok': True, 'first_median_s': 0.048, 'replan_median_s': 0.020}]
    item = next(t for t in report.targets([], [], {}, None, {}, rows)
                if t['target'].startswith('default: first plan'))
    assert item['met'] is True and '48.0 ms (b)' in item['measured']
    slow = rows + [{'scene': 'c', 'ok': True, 'first_median_s': 0.051,
                    'replan_median_s': 0.02}]
    item = next(t for t in report.targets([], [], {}, None, {}, slow)
                if t['target'].startswith('default: first plan'))
    assert item['met'] is False and '(c)' in item['measured']
    failed = [dict(rows[0], ok=False)]
    item = next(t for t in report.targets([], [], {}, None, {}, failed)
                if t['target'].startswith('default: first plan'))
    assert item['met'] is False and 'FAILED' in item['measured']


def test_the_seed_scene_is_counted_in_solves_of_its_own_problem():
    from cfs_planner.benchmark import solve_units
    from cfs_planner.benchmark.scenes import default_scene_dir
    units = solve_units.measure(os.path.join(default_scene_dir(), 'seed.yaml'), repeats=3)
    assert units['solve_s'] > 0 and units['replan_s'] > 0 and units['command_line_s'] > 0
    # a replan solves that very problem at least once, so it costs at least about one
    assert units['replan_solves'] > 0.5
    assert units['replan_solves'] == units['replan_s'] / units['solve_s']
    # The planner's own solve of the same step, reported beside the fixed unit.
    assert units['own_solve_s'] > 0
    assert units['replan_own_solves'] == units['replan_s'] / units['own_solve_s']
    rows = solve_units.targets({**units, 'replan_solves': 4.9, 'command_line_solves': 10.1})
    assert [r['met'] for r in rows] == [True, False]
    assert solve_units.targets(None) == []


def test_solve_units_run_in_a_fresh_interpreter():
    from cfs_planner.benchmark import solve_units
    from cfs_planner.benchmark.scenes import default_scene_dir
    units = solve_units.measure_in_child(os.path.join(default_scene_dir(), 'seed.yaml'),
                                         repeats=3)
    assert units['process'] == 'fresh interpreter'
    assert units['scene'] == 'seed.yaml'
    assert units['solve_s'] > 0 and units['replan_solves'] > 1
    assert units['command_line_solves'] > units['replan_solves'] * 0.5
