"""
Benchmark: this planner against the seed's method (cvxpy), SLSQP and the exact visibility graph.

Runs every method on the shipped scenes and a generated suite (fixed seed), judges every
path with the same exact segment check, and writes a Markdown table (also to stdout), the
raw results as JSON, plots and a README section into the output directory. Progress goes
to stderr. Baselines whose packages are missing are reported as unavailable. The maps
suite (:mod:`cfs_planner.benchmark.maps_suite`) then runs the planner, a grid Dijkstra and
OMPL on real occupancy-grid maps, and the dense fields time first plans on 3000 and 10,000
obstacles (:mod:`cfs_planner.benchmark.maps_run` wires both in).
"""
import argparse
import os
import sys
import time

from cfs_planner.benchmark import solve_units, writeup

__all__ = ['add_arguments', 'run']

METHOD_NAMES = ('cfs_default', 'cfs_seed', 'seed_cvxpy', 'slsqp', 'exact_vg')
# First plans are timed on the scenes of this kind at this many waypoints (issue 3's
# "100 obstacles at 100 waypoints").
LARGE_KIND = 'large100'
LARGE_WAYPOINTS = 100


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options of ``python -m cfs_planner bench`` to ``parser``."""
    parser.add_argument('--quick', action='store_true',
                        help='a small subset with short caps (under a minute)')
    parser.add_argument('--out', default='bench-out', metavar='DIR',
                        help='output directory (default: bench-out)')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of the generated suite (default: fixed)')
    parser.add_argument('--per-kind', type=int, default=None, metavar='N',
                        help='generated scenes per kind (default: 3, quick: 1)')
    parser.add_argument('--kinds', default=None, metavar='K1,K2',
                        help='only these generated kinds (see scenes.KINDS); "none" for none')
    parser.add_argument('--scenes', default=None, metavar='S1,S2',
                        help='only the scenes of these names (e.g. seed,dense-1)')
    parser.add_argument('--no-shipped', action='store_true',
                        help='leave out the shipped config/scenes/*.yaml')
    parser.add_argument('--methods', default=','.join(METHOD_NAMES), metavar='M1,M2',
                        help=f'methods to run (default: all of {",".join(METHOD_NAMES)})')
    parser.add_argument('--no-scaling', action='store_true', help='skip the scaling plots')
    parser.add_argument('--no-node', action='store_true',
                        help='skip the replan latency through the ROS node')
    parser.add_argument('--no-plots', action='store_true', help='write no PNG files')
    parser.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    parser.add_argument('--no-maps', action='store_true', help='skip the maps suite')
    parser.add_argument('--maps', default=None, metavar='M1,M2',
                        help='only these maps (default: all; quick: depot,100by100_10)')
    parser.add_argument('--maps-dir', default=None, metavar='DIR',
                        help="map_server YAMLs (default: the repository's maps/, else "
                             '../shared/maps)')
    parser.add_argument('--map-pairs', type=int, default=None, metavar='N',
                        help='random pairs per map (default: 20, quick: 2)')
    parser.add_argument('--maps-in-process', action='store_true',
                        help='run the maps in this process, one after the other (for '
                             'profiling; by default each map runs in a new process)')
    parser.add_argument('--no-dense', action='store_true',
                        help='skip the dense fields (3000 and 10,000 obstacles; not in quick)')


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; 0 when it ran (targets are reported, never asserted)."""
    from cfs_planner.benchmark import report
    from cfs_planner.benchmark import runner
    from cfs_planner.benchmark import scenes as scene_mod

    t_start = time.perf_counter()
    load_start = writeup.load()
    settings = runner.QUICK if args.quick else runner.FULL
    out_dir = args.out
    try:
        os.makedirs(out_dir, exist_ok=True)
        probe = os.path.join(out_dir, '.write-test')
        with open(probe, 'w', encoding='utf-8'):
            pass
        os.remove(probe)
    except OSError as err:
        print(f'bench: --out {out_dir}: cannot write there ({err.strerror or err})',
              file=sys.stderr)
        return 2
    seed = scene_mod.DEFAULT_SEED if args.seed is None else args.seed
    per_kind = args.per_kind or (1 if args.quick else 3)
    if args.kinds is None:
        kinds = scene_mod.QUICK_KINDS if args.quick else scene_mod.KINDS
    elif args.kinds.strip().lower() == 'none':
        kinds = ()
    else:
        kinds = tuple(k.strip() for k in args.kinds.split(',') if k.strip())
        unknown = [k for k in kinds if k not in scene_mod.KINDS]
        if unknown:
            print(f'bench: unknown scene kind(s) {", ".join(unknown)}; known: '
                  f'{", ".join(scene_mod.KINDS)}', file=sys.stderr)
            return 2
    wanted = [m.strip() for m in args.methods.split(',') if m.strip()]
    unknown = [m for m in wanted if m not in METHOD_NAMES]
    if unknown or runner.DEFAULT not in wanted:
        print(f'bench: --methods must include {runner.DEFAULT} and name only '
              f'{", ".join(METHOD_NAMES)}; got {args.methods!r}', file=sys.stderr)
        return 2

    suite = []
    if not args.no_shipped:
        shipped = scene_mod.shipped_scenes()
        if args.quick:
            shipped = [s for s in shipped if s.name in scene_mod.QUICK_SHIPPED]
        suite.extend(shipped)
    suite.extend(scene_mod.generate_suite(per_kind, seed, kinds))
    if args.scenes:
        names = [n.strip() for n in args.scenes.split(',') if n.strip()]
        known = {s.name for s in suite}
        unknown = [n for n in names if n not in known]
        if unknown:
            print(f'bench: unknown scene(s) {", ".join(unknown)}; known: '
                  f'{", ".join(sorted(known))}', file=sys.stderr)
            return 2
        suite = [s for s in suite if s.name in names]
    if not suite:
        print('bench: no scenes selected', file=sys.stderr)
        return 2

    def make(n):
        return [m for m in runner.make_methods(settings, n) if m.name in wanted]

    all_methods = make(50)
    available = {m.name: m.availability() for m in all_methods}
    methods = [m for m in all_methods if available[m.name][0]]
    labels = {m.name: m.label for m in all_methods}
    progress_total = len(suite) * len(methods)
    if not args.no_scaling:
        progress_total += len(settings.waypoints) * len([m for m in methods
                                                        if m.name != 'exact_vg'])
        progress_total += len(settings.obstacle_counts) * len(methods)
    from cfs_planner.benchmark import maps_run
    maps_plan = maps_run.prepare(args)
    if isinstance(maps_plan, str):
        print(f'bench: {maps_plan}', file=sys.stderr)
        return 2
    progress_total += maps_run.steps(maps_plan)
    progress = runner.Progress(progress_total, quiet=args.quiet)
    for name, (ok, why) in available.items():
        if not ok:
            progress.note(f'{name} unavailable: {why}')
    progress.note(f'{len(suite)} scenes x {len(methods)} methods; '
                  f'{"quick" if args.quick else "full"} run, output in {out_dir}')

    small = next((s.scene for s in suite if s.feasible), suite[0].scene)
    runner.warm_up(methods, small, progress)
    seed_replan = _seed_replan(suite, settings, progress)
    large_first = _large_first_plans(suite, settings, progress)
    records = runner.run_suite(suite, methods, settings, progress)

    scaling = None
    if not args.no_scaling:
        wp_scene = next((s.scene for s in suite if s.kind == 'dense'), small)
        scaling = runner.run_scaling(
            methods, settings, progress, wp_scene,
            lambda c: scene_mod.scaling_scene(c, seed),
            lambda n: [m for m in make(n) if available[m.name][0]])

    node = node_map = None
    if not args.no_node:
        from cfs_planner.benchmark import node_latency, node_map_latency
        progress.note('replan latency through the ROS node ...')
        _quiet_gc()
        node = node_latency.measure(replans=10 if args.quick else 20)
        progress.note(f'node: {node.get("summary", node.get("error"))}')
        progress.note('the node on a map: new maps and obstacles ...')
        node_map = node_map_latency.measure(changes=5 if args.quick else 20)
        progress.note(f'node on a map: {node_map.get("summary", node_map.get("error"))}')

    maps = maps_run.run(maps_plan, progress, out_dir, args.no_plots)

    progress.note('cross-checking the optimum against the core visibility graph ...')
    refs = runner.reference_lengths(suite, records)
    kinds_present = list(dict.fromkeys(s.kind for s in suite))
    rows = report.aggregate(records, refs, [m.name for m in methods], kinds_present)
    target_items = report.targets(records, rows, refs, seed_replan, available, large_first)
    units = _solve_units(suite, progress)
    target_items += solve_units.targets(units)
    target_items += maps_run.target_items(maps)
    if not args.no_node:
        from cfs_planner.benchmark.node_map_latency import target_items as node_targets
        target_items += node_targets(node, node_map)
    machine = report.machine_info()
    machine['load_average_start'] = load_start
    machine['load_average_end'] = writeup.load()

    files = []
    if not args.no_plots:
        files = _plots(report, out_dir, labels, scaling, suite, records)
    files += maps_run.plot_files(maps)

    elapsed = time.perf_counter() - t_start
    node = {'obstacle': node, 'map': node_map} if node is not None else None
    text = writeup.markdown(report, rows, labels, target_items, available, refs, settings,
                            node, seed_replan, machine, files, suite, elapsed, args.quick)
    text += maps_run.markdown(maps, '##')
    with open(os.path.join(out_dir, 'results.md'), 'w', encoding='utf-8') as fh:
        fh.write(text)
    with open(os.path.join(out_dir, 'README-section.md'), 'w', encoding='utf-8') as fh:
        fh.write(writeup.readme_section(report, rows, labels, target_items, available,
                                        settings, node, seed_replan, machine, files, suite,
                                        elapsed, refs)
                 + maps_run.markdown(maps, '###'))
    document = {
        'quick': bool(args.quick), 'seed': seed, 'elapsed_s': elapsed, 'machine': machine,
        'settings': {k: (list(v) if isinstance(v, tuple) else v)
                     for k, v in settings.__dict__.items()},
        'methods': {m.name: {'label': m.label, 'available': available[m.name][0],
                             'unavailable_reason': available[m.name][1] or None,
                             'time_cap_s': m.time_cap}
                    for m in all_methods},
        'scenes': [{'name': s.name, 'kind': s.kind, 'feasible': s.feasible,
                    'robot_radius': s.scene.robot_radius,
                    'obstacles': len(s.scene.obstacles)} for s in suite],
        'records': records, 'references': refs, 'summary': rows, 'targets': target_items,
        'seed_replan': seed_replan, 'solve_units': units,
        'large_first_plans': large_first, 'scaling': scaling,
        'node_latency': node and node['obstacle'], 'node_map_latency': node and node['map'],
        'plots': files, 'maps': maps_run.document(maps),
    }
    report.write_json(os.path.join(out_dir, 'results.json'), report.sanitize(document))
    print(text)
    progress.note(f'done in {elapsed:.0f} s: {out_dir}/results.md, results.json, '
                  f'README-section.md' + (', ' + ', '.join(files) if files else ''))
    return 0


def _quiet_gc():
    """
    Collect now and keep what exists out of later collections.

    The benchmark holds the whole suite and its records; without this, the garbage
    collector's full passes over them land in the timings (as in runner.run_scene_method).
    """
    import gc
    gc.collect()
    gc.freeze()


def _solve_units(suite, progress):
    """Count the seed scene's replan and command-line plan in OSQP solves (None without)."""
    from cfs_planner.benchmark.scenes import default_scene_dir
    if not any(s.kind == 'seed' for s in suite):
        return None
    units = solve_units.measure_in_child(os.path.join(default_scene_dir(), 'seed.yaml'))
    progress.note(f'seed scene in OSQP solves: replan {units["replan_solves"]:.1f}, command '
                  f'line {units["command_line_solves"]:.1f}')
    return units


def _seed_replan(suite, settings, progress):
    """Time the seed scene at 50 waypoints, default configuration: cold plan, then replans."""
    import numpy as np
    from cfs_planner.core.config import PlannerConfig
    from cfs_planner.core.planner import plan
    seed = next((s for s in suite if s.kind == 'seed'), None)
    if seed is None:
        return None
    config = PlannerConfig(num_waypoints=50)
    _quiet_gc()
    t0 = time.perf_counter()
    first = plan(seed.scene, config)
    cold = time.perf_counter() - t0
    times, warm_times = [], []
    previous = first.path if first.ok else None
    for _ in range(10 if settings.repeats < 5 else 50):
        t0 = time.perf_counter()
        plan(seed.scene, config)
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        plan(seed.scene, config, warm_start=previous)
        warm_times.append(time.perf_counter() - t0)
    out = {'cold_s': cold, 'ok': first.ok, 'length': first.length,
           'replan_median_s': float(np.median(times)), 'replan_p95_s':
           float(np.percentile(times, 95)), 'warm_start_median_s': float(np.median(warm_times)),
           'warm_start_p95_s': float(np.percentile(warm_times, 95)), 'replans': len(times)}
    progress.note(f'seed scene replan: median {1e3 * out["replan_median_s"]:.2f} ms, '
                  f'p95 {1e3 * out["replan_p95_s"]:.2f} ms (cold {1e3 * cold:.1f} ms)')
    return out


def _large_first_plans(suite, settings, progress):
    """
    Time first plans and replans at 100 waypoints on the scenes of 100 obstacles.

    A first plan starts with every per-obstacle cache of the core cleared (as on a new
    field); replans follow on the same obstacles. Returns per scene the median first plan
    and the median replan, or None without such scenes.
    """
    import numpy as np
    from cfs_planner.core.config import PlannerConfig
    from cfs_planner.core.planner import clear_caches, plan
    scenes = [s for s in suite if s.kind == LARGE_KIND and s.feasible]
    if not scenes:
        return None
    config = PlannerConfig(num_waypoints=LARGE_WAYPOINTS)
    plan(scenes[0].scene, config)        # OSQP set-up for this size (the node keeps its own)
    _quiet_gc()
    out = []
    repeats = 3 if settings.repeats < 5 else 7
    for s in scenes:
        firsts, replans, ok = [], [], True
        for _ in range(repeats):
            clear_caches()
            t0 = time.perf_counter()
            result = plan(s.scene, config)
            firsts.append(time.perf_counter() - t0)
            ok = ok and result.ok
            t0 = time.perf_counter()
            plan(s.scene, config)
            replans.append(time.perf_counter() - t0)
        out.append({'scene': s.name, 'ok': ok, 'obstacles': len(s.scene.obstacles),
                    'first_median_s': float(np.median(firsts)),
                    'replan_median_s': float(np.median(replans)), 'repeats': repeats})
        progress.note(f'{s.name} at {LARGE_WAYPOINTS} waypoints: first plan median '
                      f'{1e3 * out[-1]["first_median_s"]:.1f} ms, replan median '
                      f'{1e3 * out[-1]["replan_median_s"]:.1f} ms')
    return out


def _plots(report, out_dir, labels, scaling, suite, records):
    files = []
    if scaling:
        if scaling['waypoints']:
            name = 'time_vs_waypoints.png'
            report.plot_scaling(scaling['waypoints'], 'waypoints', labels,
                                os.path.join(out_dir, name),
                                'Planning time vs interior waypoints (dense scene)')
            files.append(name)
        if scaling['obstacles']:
            name = 'time_vs_obstacles.png'
            report.plot_scaling(scaling['obstacles'], 'obstacles', labels,
                                os.path.join(out_dir, name),
                                'Planning time vs obstacles (50 waypoints)')
            files.append(name)
    picks = []
    for wanted in ('seed', 'utrap', 'dense', 'maze'):
        s = next((b for b in suite if b.kind == wanted and b.feasible), None)
        if s is not None:
            picks.append(s)
    picks = picks[:3]
    if picks:
        cases = []
        for bench in picks:
            paths = {}
            for r in records:
                if r['scene'] == bench.name and r['run'] == 0:
                    path = r['path']
                    if path is None and r['extra'].get('final_iterate') is not None:
                        path = r['extra']['final_iterate']
                    paths[r['method']] = (path, bool(r['collision_free']) and r['claimed'])
            cases.append((bench, paths))
        name = 'paths_by_method.png'
        report.plot_paths(cases, labels, os.path.join(out_dir, name))
        files.append(name)
    return files
