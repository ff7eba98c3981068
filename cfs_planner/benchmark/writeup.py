"""
The words of the benchmark: results.md and the README section, from the measured records.

The tables themselves are :mod:`cfs_planner.benchmark.report`'s; this module puts them in
order with the definitions, the caps, the machine and the cross-checks.
"""
import os


def caps_text(settings, available):
    """Return the sentence on the time caps of the slow methods."""
    return (f'Caps: the seed-faithful CFS configuration runs with time_budget '
            f'{settings.seed_budget:g} s; the cvxpy seed method stops after '
            f'{settings.cvxpy_cap:g} s per run, SLSQP '
            f'after {settings.slsqp_cap:g} s or {settings.slsqp_iterations} iterations (both '
            f'run {settings.slow_repeats}x per scene, caches cleared, no per-scene warm-up); '
            f'the exact visibility graph is skipped above {settings.exact_max_vertices} '
            f'free-space vertices. Fast methods: one cold run, then {settings.repeats} timed '
            f'repeats (a cold run over {settings.slow_after:g} s is not repeated).')


def node_text(report, node):
    """Return the sentences on the latency through the node: the seed scene, then a map."""
    if not node:
        return 'Replan latency through the node: not measured (--no-node).'
    from cfs_planner.benchmark.node_map_latency import text as map_text
    seed = node.get('obstacle') or {}
    if seed.get('error'):
        first = f'Replan latency through the node: not measured: {seed["error"]}'
    else:
        first = (f'Replan latency through the node (in-process, obstacle message published -> '
                 f'new non-empty Path received, {seed["replans"]} replans on {seed["scene"]}, '
                 f'plan_quiet_period 0, markers on): median {report._ms(seed["median_s"])} ms, '
                 f'p95 {report._ms(seed["p95_s"])} ms, max {report._ms(seed["max_s"])} ms. '
                 f'{seed.get("note", "")}')
    return first + '\n\n' + map_text(node.get('map'))


def markdown(report, rows, labels, target_items, available, refs, settings, node,
             seed_replan, machine, files, suite, elapsed, quick):
    """Return results.md: targets, summary and per-kind tables, definitions, notes."""
    parts = [f'# cfs_planner benchmark{" (quick)" if quick else ""}', '',
             machine_line(machine), '', f'{len(suite)} scenes, {elapsed:.0f} s in all.', '',
             '## Targets', '', report.targets_table(target_items), '',
             '## Summary over all scenes', '', report.summary_table(rows, labels), '',
             '## Per method and scene kind', '', report.markdown_table(rows, labels), '',
             definitions(), '', caps_text(settings, available), '', method_notes(), '']
    missing = [f'- {n}: unavailable ({why})' for n, (ok, why) in available.items() if not ok]
    if missing:
        parts += ['Unavailable methods (not run):', ''] + missing + ['']
    parts += [node_text(report, node), '']
    parts += ['## Exact optimum cross-check (extremitypathfinder vs the core visibility graph)',
              '', crosscheck(refs), '']
    if files:
        parts += ['Plots: ' + ', '.join(files), '']
    return '\n'.join(parts)


def definitions():
    """Return the paragraph that defines success, collision-free, ratios."""
    return ('Success: on a feasible scene, the method said it found a path and the path passes '
            'the exact segment check (cfs_planner.core.collision.CollisionChecker); on an '
            'infeasible scene, the method returned no path. Collision-free: share of returned '
            'paths that pass the check. Length / optimum: over successful runs, against the '
            'exact visibility graph (the core visibility graph where it was skipped). Times are '
            'wall-clock per plan, median and p95 over the repeats after the cold run; '
            '"time / default" is each method\'s cold time divided by the default\'s cold time on '
            'the same scene (geometric mean and minimum over the scenes); the "repeats" ratio '
            'divides median repeat times (a capped baseline runs once: its one time), which '
            'credits the default with its caches, as in a replan.')


def method_notes():
    """Return how each method is set up, one bullet each."""
    from cfs_planner.core.config import PlannerConfig
    cfg = PlannerConfig()
    return '\n'.join([
        'How each method is set up:', '',
        '- CFS default: `cfs_planner.core.planner.plan(scene, PlannerConfig())` (exact convex '
        'pieces, visibility-graph initialisation).',
        "- CFS seed-faithful: the same planner with the seed's circles "
        '(`obstacle_model=circle`) and straight initialisation, under a time budget.',
        "- seed method in cvxpy: the seed's problem as written, rebuilt from the reference "
        'each iteration: `a * sum ||x_i - x_{i-1}|| + b * ||x - ref||` '
        f"(a = {cfg.weight_length:g}, b = {cfg.weight_reference:g}: the project's weights; "
        "norms), one tangent half-plane per (waypoint, circle) with the project's seed "
        'circles, the straight line with points moved vertically out of the circles, Clarabel, '
        f'stop when the optimal value decreases by less than {cfg.tolerance:g} (relative) or '
        f'after {cfg.max_iterations} iterations. Its constraints hold the waypoints outside '
        'the circles (which contain the obstacles), so any collision it has is a segment '
        'cutting a corner between two waypoints (or a start inside an obstacle).',
        "- SLSQP: `scipy.optimize.minimize(method='SLSQP')` over the 50 interior "
        'waypoints from the straight line, minimising the path length, one constraint per '
        "(segment, obstacle): the separating-axis signed distance to the obstacle's convex "
        'pieces (grown by the radius) >= 1e-3, analytic Jacobian, box bounds. It counts as '
        'having found a path only when scipy reports success.',
        '- exact visibility graph: extremitypathfinder (with numba) on the free space '
        '(bounds shrunk by the radius, minus the obstacles grown by circumscribing 32-gons); '
        'the time covers building that polygon (and finding the part that holds the start; '
        'a goal outside it is "no path" without calling the library), store/prepare and the '
        'query. Its length is '
        "the optimum the ratios use, cross-checked against the core's own visibility graph "
        '(`cfs_planner.core.search.astar.shortest_polyline`, margin 0) on every scene.',
    ])


def load() -> str:
    """Return the machine's load averages (1, 5, 15 min) as text."""
    try:
        return ' '.join(f'{v:.2f}' for v in os.getloadavg())
    except OSError:
        return 'unknown'


def machine_line(m):
    """Return the line naming the machine, versions and load."""
    load = (f' Load average (1, 5, 15 min) at the start {m["load_average_start"]}, at the end '
            f'{m["load_average_end"]}: absolute times are only as quiet as the machine was; '
            f'the ratios pair methods on the same scene in the same run.'
            if 'load_average_start' in m else '')
    return (f'Machine: {m.get("cpu", "?")}, {m.get("cores", "?")} cores, Python '
            f'{m.get("python")}, numpy {m.get("numpy")}, scipy {m.get("scipy")}, shapely '
            f'{m.get("shapely")}, osqp {m.get("osqp")}, cvxpy {m.get("cvxpy")}, clarabel '
            f'{m.get("clarabel")}, extremitypathfinder {m.get("extremitypathfinder")}, numba '
            f'{m.get("numba")}.' + load)


def crosscheck(refs):
    """Summarise the exact optimum against the core visibility graph."""
    lines = ['| scene | extremitypathfinder | core visibility graph | relative difference |',
             '|---|---|---|---|']
    worst = 0.0
    for name, e in refs.items():
        a, b = e.get('exact_vg'), e.get('core_visibility_graph')
        rel = e.get('relative_difference')
        if rel is not None:
            worst = max(worst, abs(rel))
        lines.append(f'| {name} | {"-" if a is None else f"{a:.6f}"} | '
                     f'{b if not isinstance(b, float) else f"{b:.6f}"} | '
                     f'{"-" if rel is None else f"{rel:+.2e}"} |')
    lines.append('')
    lines.append(f'Largest relative disagreement: {worst:.2e} (both grow disc obstacles with '
                 f'circumscribing polygonal arcs of different resolutions, so they may differ '
                 f'by a fraction of a percent of the radius per corner for radius > 0; for '
                 f'radius 0 both are exact).')
    return '\n'.join(lines)


def crosscheck_line(refs, suite):
    """Return the sentence on that cross-check."""
    radius = {s.name: s.scene.robot_radius for s in suite}
    point = [abs(e['relative_difference']) for n, e in refs.items()
             if e.get('relative_difference') is not None and radius.get(n, 0) == 0]
    disc = [abs(e['relative_difference']) for n, e in refs.items()
            if e.get('relative_difference') is not None and radius.get(n, 0) > 0]
    if not point and not disc:
        return 'Exact optimum: not cross-checked (extremitypathfinder did not run).'
    text = (f'Exact optimum cross-checked against the core visibility graph on '
            f'{len(point) + len(disc)} scenes: largest relative disagreement ')
    if point:
        text += f'{max(point):.1e} at radius 0 ({len(point)} scenes)'
    if disc:
        text += '; ' if point else ''
        text += f'{max(disc):.1e} at radius > 0 ({len(disc)} scenes, different polygonal arcs)'
    return text + '.'


def readme_section(report, rows, labels, target_items, available, settings, node,
                   seed_replan, machine, files, suite, elapsed, refs=None):
    """Return the README's benchmark section from the run's records."""
    from cfs_planner.benchmark.runner import DEFAULT as runner_default
    parts = ['## Benchmark', '',
             'Measured with `make bench` (`python -m cfs_planner bench --out bench-out`): '
             f'{len(suite)} scenes (the shipped ones and a generated suite with a fixed seed: '
             'sparse, dense convex and non-convex, thin walls, U-traps, zig-zag mazes, touching '
             'obstacles, infeasible cases, 100 and 200 obstacles; robot radius 0 and > 0), '
             f'{elapsed:.0f} s in all.', '', machine_line(machine), '',
             '### Targets', '', report.targets_table(target_items), '',
             '### Results', '', report.summary_table(rows, labels), '',
             'The default configuration per scene kind:', '',
             report.markdown_table([r for r in rows if r['method'] == runner_default], labels),
             '',
             definitions(), '', caps_text(settings, available), '', method_notes(), '',
             node_text(report, node), '']
    if seed_replan:
        parts += [f'Seed scene, 50 waypoints, default configuration: first plan '
                  f'{report._ms(seed_replan["cold_s"])} ms; replans (same obstacles, cached '
                  f'pieces) median {report._ms(seed_replan["replan_median_s"])} ms, p95 '
                  f'{report._ms(seed_replan["replan_p95_s"])} ms; with the previous path as '
                  f'warm start median {report._ms(seed_replan["warm_start_median_s"])} ms.', '']
    parts += [crosscheck_line(refs or {}, suite), '']
    missed = [t for t in target_items if t['met'] is False]
    if missed:
        parts += ['Targets missed: ' + '; '.join(f'{t["target"]} ({t["measured"]}, goal '
                                                 f'{t["goal"]})' for t in missed) + '.', '']
    if files:
        parts += ['Plots (in bench-out/): ' + ', '.join(f'`{f}`' for f in files) + '.', '']
    parts += ['The full per-kind table is in bench-out/results.md, every run in '
              'bench-out/results.json.', '']
    return '\n'.join(parts)
