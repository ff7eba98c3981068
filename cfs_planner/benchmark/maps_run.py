"""
The maps suite and the dense fields inside ``python -m cfs_planner bench``.

:func:`prepare` reads the command line (which maps, how many pairs, quick or full),
:func:`run` runs the maps one by one (each in a new process, :mod:`map_process`) and then
the dense fields, and the other functions turn the result into the targets, the Markdown
section, the JSON part and the plots.
"""
from dataclasses import replace
import os
import time
from typing import Dict, List, Optional, Union

from cfs_planner.benchmark import map_process, maps_report, maps_suite


def prepare(args) -> Union[Dict, str]:
    """Return what to run, or a one-line error for a bad option."""
    settings = maps_suite.QUICK_MAPS if args.quick else maps_suite.FULL_MAPS
    plan = {'settings': settings, 'maps': [], 'skip': None,
            'dense': not (args.quick or args.no_dense),
            'in_process': bool(getattr(args, 'maps_in_process', False))}
    if args.map_pairs is not None:
        if args.map_pairs < 1:
            return f'--map-pairs must be at least 1, got {args.map_pairs}'
        settings = replace(settings, pairs=args.map_pairs,
                           rrt_pairs=min(settings.rrt_pairs, args.map_pairs),
                           bitstar_pairs=min(settings.bitstar_pairs, args.map_pairs))
        plan['settings'] = settings
    if args.no_maps:
        plan['skip'] = '--no-maps'
        return plan
    names = settings.maps
    if args.maps:
        names = tuple(n.strip() for n in args.maps.split(',') if n.strip())
        unknown = [n for n in names if n not in maps_suite.MAPS]
        if unknown:
            return (f'unknown map(s) {", ".join(unknown)}; known: '
                    f'{", ".join(maps_suite.MAPS)}')
    directory = maps_suite.map_dir(args.maps_dir)
    if args.maps_dir and directory is None:
        return f'--maps-dir {args.maps_dir}: not a directory'
    ok, why = maps_suite.available()
    if not ok:
        plan['skip'] = f'maps suite not run: {why}'
        return plan
    if directory is None:
        plan['skip'] = 'maps suite not run: no maps/ in the repository nor ../shared/maps'
        return plan
    for n in names:
        path = os.path.join(directory, f'{n}.yaml')
        if os.path.isfile(path):
            plan['maps'].append((n, path))
    missing = [n for n in names if n not in dict(plan['maps'])]
    if missing:
        plan['missing'] = missing
    return plan


def steps(plan: Dict) -> int:
    """Progress steps the run will report: six a map (optimum, CFS, replans, Dijkstra, OMPL)."""
    s = plan['settings']
    per_map = 4 + (s.rrt_pairs > 0) + (s.bitstar_pairs > 0)
    return per_map * len(plan['maps']) + (2 if plan['dense'] else 0)


def run(plan: Dict, progress, out_dir: str, no_plots: bool) -> Dict:
    """Run the selected maps and the dense fields; return everything for the report."""
    out = {'skip': plan['skip'], 'missing': plan.get('missing'), 'runs': {}, 'records': [],
           'infos': {}, 'dense': None, 'plots': [], 'elapsed_s': 0.0,
           'settings': plan['settings'].__dict__, 'in_process': plan.get('in_process')}
    t0 = time.perf_counter()
    if plan['skip']:
        progress.note(plan['skip'])
    selected = [n for n, _ in plan['maps']]
    pictured = [n for n in plan['settings'].plot_maps if n in selected] or selected[:2]
    for name, path in plan['maps']:
        # Each map in a new process, as a node holds one map (map_process says why).
        run_map = maps_suite.run_map if plan.get('in_process') else map_process.run_map
        maps_suite._quiet_gc()
        try:
            r = run_map(name, path, plan['settings'], progress,
                        keep_paths=name in pictured and not no_plots)
        except Exception as exc:  # noqa: BLE001 - one broken map must not end the benchmark
            progress.note(f'{name}: maps suite FAILED: {type(exc).__name__}: {exc}')
            out.setdefault('errors', {})[name] = f'{type(exc).__name__}: {exc}'
            continue
        out['runs'][name] = r
        out['records'].extend(r.records)
        out['infos'][name] = r.info
    if plan['dense']:
        from cfs_planner.benchmark import dense_fields
        maps_suite._quiet_gc()
        out['dense'] = dense_fields.first_plans(progress)
    out['elapsed_s'] = time.perf_counter() - t0
    if not no_plots and out['records']:
        from cfs_planner.benchmark import maps_plots
        names = [n for n in pictured if n in out['runs']]
        if maps_plots.plot_map_paths(out['runs'], out['records'], names,
                                     os.path.join(out_dir, 'maps_paths.png')):
            out['plots'].append('maps_paths.png')
        if maps_plots.plot_time_vs_length(out['records'],
                                          os.path.join(out_dir, 'maps_time_vs_length.png')):
            out['plots'].append('maps_time_vs_length.png')
    return out


def target_items(maps: Dict) -> List[Dict]:
    """Issue 12's targets as measured here (empty when the suite did not run)."""
    if not maps['records'] and not maps['dense']:
        return []
    return maps_report.targets(maps['records'], maps['infos'], maps['dense'])


def plot_files(maps: Dict) -> List[str]:
    """Return the PNG files the maps suite wrote."""
    return list(maps['plots'])


def _counts(maps: Dict) -> str:
    per: Dict[str, Dict[str, int]] = {}
    for r in maps['records']:
        key = r['method'] if r['stage'] == 'plan' else f'{r["method"]} {r["stage"]}'
        per.setdefault(r['map'], {}).setdefault(key, 0)
        per[r['map']][key] += 1
    return '; '.join(f'{m}: ' + ', '.join(f'{k} {v}' for k, v in c.items())
                     for m, c in per.items())


def _versions() -> str:
    from cfs_planner.benchmark.report import _version
    return ', '.join(f'{m} {_version(m)}' for m in ('scikit-image', 'ompl', 'shapely', 'scipy'))


def markdown(maps: Dict, level: str = '##') -> str:
    """Return the maps suite's Markdown section (``level``: its heading level)."""
    sub = level + '#'
    parts = ['', f'{level} Maps suite', '']
    if maps['skip']:
        parts += [maps['skip'] + '.', '']
    if maps.get('missing'):
        parts += [f'Maps not found (not run): {", ".join(maps["missing"])}.', '']
    for name, why in (maps.get('errors') or {}).items():
        parts += [f'{name}: FAILED: {why}', '']
    if maps['records']:
        speed = maps_report.speed_rows(maps['records'], maps['infos'])
        parts += [f'{sub} Speed per map (ms)', '', maps_report.speed_table(speed), '',
                  f'{sub} Quality per method, every map', '',
                  maps_report.method_table(maps['records']), '']
        if level == '##':     # results.md has room for every map; the README section not
            parts += [f'{sub} Quality per map and method', '',
                      maps_report.quality_table(maps_report.summary(maps['records'])), '']
        parts += [_method_text(maps), '', 'Runs per map and method: ' + _counts(maps) + '.',
                  '', maps_report.NAV2_LITERATURE, '',
                  f'Versions: {_versions()}. The suite took {maps["elapsed_s"]:.0f} s.', '']
    if maps['dense']:
        parts += [f'{sub} Dense fields', '', '| field | first plan, median (runs) | ok |',
                  '|---|---|---|']
        parts += [f'| {d["label"]} | {d["first_s"]:.2f} s (' + ', '.join(
                  f'{t:.2f}' for t in d.get('runs_s', [])) + f') | {"yes" if d["ok"] else "NO"} |'
                  for d in maps['dense']]
        parts += ['', 'Obstacles one per cell of a jittered 2.2 m lattice (0.4 m lanes open), '
                  'start and goal at opposite corners, radius 0, default configuration; the '
                  'median of 3 first plans, each in a new Python process (imports before the '
                  'timing), as the command line would plan it.', '']
    if maps['plots']:
        parts += ['Plots: ' + ', '.join(f'`{p}`' for p in maps['plots']) + '.', '']
    return '\n'.join(parts)


def _method_text(maps: Dict) -> str:
    s = maps['settings']
    from cfs_planner.benchmark.map_pairs import NAV2_COST_MARGIN
    excess = maps_report.optimum_excess(maps_suite.RADIUS)
    worst = maps_report.optimum_bound(maps['records'], excess)
    bound = 'not measured' if worst is None else \
        f'at most {100 * worst:.3f} % of the length on these routes'
    return '\n'.join([
        'How it is measured (robot radius 0.2 m on every map):', '',
        f"- Pairs: on the 100by100 maps Nav2's protocol (Python random, seed 33, cells at "
        f'least 100 from the edge, goal more than 3 m away; "cost < 210" read as a clearance '
        f"above the radius + {NAV2_COST_MARGIN:.3f} m, Nav2's inflation with its default "
        f'cost_scaling_factor 3); the first {s["pairs"]} of that sequence. Elsewhere the same '
        f'draws, without the side buffer, from the largest connected free region; on the '
        f'warehouse also {s["long_pairs"]} long routes (8-connected grid route >= '
        f'{s["long_length"]:g} m). Poses are cell centres.',
        "- CFS: `plan` on a Scene of `grid_obstacles(map)` with the map's extent as bounds "
        "and `path_resolution` = the map's resolution. Conversion = `grid_obstacles`; first "
        f'plan = conversion + plan with `clear_caches()` before (median of '
        f'{s["first_runs"]} such runs, as is the Dijkstra\'s inflation + set-up of the '
        'first-plan ratio); later plans = new pairs on '
        f'the same obstacles; replans = {s["replans"]} pairs with a {maps_suite.BOX_SIDE:g} m '
        'box dropped at the middle of the path.',
        '- Grid Dijkstra: scikit-image `MCP_Geometric`, 8-connected, over the cells whose '
        'centre clears the blocked squares by sqrt(r^2 + res^2/2) (so diagonal moves keep '
        "the radius), from scipy's `distance_transform_edt` (a lower bound, conservative by "
        '< 0.21 cells). Inflation = transform + mask; set-up = the MCP object over the grid, '
        'built once per map; search = `find_costs` + `traceback` per pair. Its replan after '
        'the same box = the cells near the box (their clearance to it as an exact rectangle) '
        'and their free flags updated, the MCP object set up again over the new costs (it '
        'cannot take them in place), and the search; a CFS replan is paired with that.',
        f'- OMPL {{RRTConnect + simplifySolution; BIT* with {s["bitstar_budget"]:g} s and '
        'PathLengthOptimizationObjective}, Python validity checker: a state must clear every '
        'blocked square (exactly) by sqrt(r^2 + step^2/4), with the motion step = half a '
        'cell, so checked motions keep the radius. '
        f'RRTConnect ran on the first {s["rrt_pairs"]} pairs, BIT* on the first '
        f'{s["bitstar_pairs"]}; times include the set-up per pair.',
        "- Exact optimum: the core's visibility graph, `shortest_polyline(margin=0)`, on "
        'the union of the blocked cells as exact polygons (no simplification). It grows '
        f'them by the radius with circumscribing arcs, up to {1e3 * excess:.1f} mm too far, '
        f'so its path is valid and at most {1e3 * excess:.1f} mm x its total turning '
        '(radians) longer than the true optimum: ' + bound + '; a ratio below 1 is within '
        'that.',
        '- Judge (every path of every method, `cell_check.CellJudge`, shapely): distance to '
        'the blocked cells as exact squares (row runs in an STRtree) >= radius - 1 mm, and '
        'every vertex inside the extent shrunk as much; replans also against the box.',
        '- Ratios are per pair (CFS time / Dijkstra search time on the same pair), median '
        'per map. First plan ratio: CFS first plan / (Dijkstra inflation + set-up + search '
        'of the same pair).',
        ('- Processes: every map ran in this one process, one after the other '
         '(`--maps-in-process`).' if maps.get('in_process') else
         '- Processes: each map ran in a new Python process (every method on it, so both '
         'sides of each ratio), as a node holds one map; a process that has planned on '
         'other maps first plans later maps slower.')])


def document(maps: Dict) -> Optional[Dict]:
    """Return the maps suite's part of results.json."""
    return {'skip': maps['skip'], 'missing': maps.get('missing'),
            'errors': maps.get('errors'), 'settings': {
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in maps['settings'].items()},
            'infos': maps['infos'], 'records': maps['records'], 'dense': maps['dense'],
            'elapsed_s': maps['elapsed_s'], 'plots': maps['plots']}
