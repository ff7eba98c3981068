"""
The maps suite's numbers: per map and method, the pairwise ratios, issue 12's targets, plots.

Records come from :func:`cfs_planner.benchmark.maps_suite.run_map`. A pair is feasible when
the exact optimum found a path; success is a claimed path that the cell judge accepts on a
feasible pair (and no claim on an infeasible one). Ratios pair methods on the same pair in
the same run, so the machine's load cancels as far as it can.
"""
import math
from typing import Dict, List, Optional, Sequence

from cfs_planner.core.geometry.offset import MAX_QUAD_SEGS
import numpy as np

# (method, stage) rows of the tables, in order, with their labels.
ROWS = (('cfs', 'first', 'CFS, first plan on the new map (conversion included)'),
        ('cfs', 'plan', 'CFS, later plans on the loaded map'),
        ('cfs', 'replan', 'CFS, replan after a box is dropped on the path'),
        ('dijkstra', 'plan', 'grid Dijkstra (skimage MCP_Geometric, 8-connected), search'),
        ('dijkstra', 'replan', 'grid Dijkstra, replan with the box (its cells, graph, search)'),
        ('rrtconnect', 'plan', 'OMPL RRTConnect + simplifySolution'),
        ('bitstar', 'plan', 'OMPL BIT* (1 s, path length)'),
        ('optimum', 'plan', 'exact optimum (core visibility graph, exact cells)'))
LABELS = {(m, s): label for m, s, label in ROWS}
TARGET_LOADED = 0.2
TARGET_LOADED_WORST = 0.5
TARGET_MEAN_EXCESS = 0.005
TARGET_WORST_EXCESS = 0.02
TARGET_DENSE = {3000: 0.3, 10000: 2.0}
TARGET_OMPL_SPEEDUP = 50.0
NAV2_LITERATURE = ('Nav2 literature (Smac Planner README, C++, their machine; not rerun): '
                   'a path of about 75 m takes 2D A* 243 ms, Hybrid-A* 144 ms, State Lattice '
                   '113 ms, NavFn 146 ms.')


def _q(values, q) -> Optional[float]:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(np.percentile(values, q)) if values else None


def _ms(v) -> str:
    if v is None or not math.isfinite(v):
        return '-'
    ms = 1e3 * v
    return f'{ms:.0f}' if ms >= 100 else (f'{ms:.1f}' if ms >= 1 else f'{ms:.2f}')


def _optima(records) -> Dict:
    """(map, pair, stage) -> the exact optimum's length (None: no path)."""
    return {(r['map'], r['pair'], r['stage']): r['length']
            for r in records if r['method'] == 'optimum'}


def _with_optimum(records) -> List[Dict]:
    opt = _optima(records)
    out = []
    for r in records:
        stage = 'replan' if r['stage'] == 'replan' else 'plan'
        best = opt.get((r['map'], r['pair'], stage))
        feasible = best is not None
        if feasible:
            success = bool(r['claimed'] and r['valid'])
        else:
            success = not r['claimed']
        ratio = (r['length'] / best) if (success and feasible and r['length']) else None
        out.append({**r, 'feasible': feasible, 'success': success, 'ratio': ratio,
                    'optimum': best})
    return out


def optimum_excess(radius: float) -> float:
    """How far (metres) the core's circumscribing arcs at margin 0 lie beyond the true ones."""
    q = MAX_QUAD_SEGS
    return radius * (1.0 / math.cos(3.0 * math.pi / (8.0 * q)) - 1.0)


def optimum_bound(records: Sequence[Dict], excess: float) -> Optional[float]:
    """Return the largest relative overestimate the arcs allow: excess x turning / length."""
    bounds = [excess * r['turning'] / r['length'] for r in records
              if r['method'] == 'optimum' and r.get('turning') is not None and r['length']]
    return max(bounds) if bounds else None


def summary(records: Sequence[Dict]) -> List[Dict]:
    """One row per (map, method, stage) that ran: counts, validity, length, times."""
    rows = []
    recs = _with_optimum(records)
    for name in dict.fromkeys(r['map'] for r in recs):
        for method, stage, _ in ROWS:
            mine = [r for r in recs if r['map'] == name and r['method'] == method
                    and r['stage'] == stage]
            if not mine:
                continue
            paths = [r for r in mine if r['length'] is not None]
            ratios = [r['ratio'] for r in mine if r['ratio'] is not None]
            times = [r['time_s'] for r in mine]
            rows.append({
                'map': name, 'method': method, 'stage': stage, 'runs': len(mine),
                'feasible': sum(r['feasible'] for r in mine),
                'success': sum(r['success'] for r in mine),
                'valid': sum(bool(r['valid']) for r in paths), 'paths': len(paths),
                'ratio_mean': float(np.mean(ratios)) if ratios else None,
                'ratio_max': float(np.max(ratios)) if ratios else None,
                'median_s': _q(times, 50), 'p95_s': _q(times, 95),
                'min_clearance': min((r['clearance'] for r in paths
                                      if r['clearance'] is not None), default=None)})
    return rows


def _dijkstra_times(records, stage='plan') -> Dict:
    """(map, pair) -> the grid Dijkstra's seconds at one stage (its paths only)."""
    return {(r['map'], r['pair']): r['time_s'] for r in records
            if r['method'] == 'dijkstra' and r['stage'] == stage and r['claimed']}


def pair_ratios(records: Sequence[Dict], stage: str) -> Dict[str, List[float]]:
    """
    Per map: CFS time / the grid Dijkstra's on the same pair, for one CFS stage.

    A new pair is paired with the Dijkstra's search on the loaded map, a replan with the
    Dijkstra's replan after the same box (what it must redo for the box, and its search).
    """
    dij = _dijkstra_times(records, 'replan' if stage == 'replan' else 'plan')
    out: Dict[str, List[float]] = {}
    for r in records:
        if r['method'] == 'cfs' and r['stage'] == stage and (r['map'], r['pair']) in dij:
            out.setdefault(r['map'], []).append(r['time_s'] / dij[(r['map'], r['pair'])])
    return out


def speed_rows(records: Sequence[Dict], infos: Dict[str, Dict]) -> List[Dict]:
    """One row per map: conversion, first plan, later plans, replans, peers and ratios."""
    later = pair_ratios(records, 'plan')
    replan = pair_ratios(records, 'replan')
    rows = []
    for name, info in infos.items():
        def times(method, stage='plan'):
            return [r['time_s'] for r in records if r['map'] == name
                    and r['method'] == method and r['stage'] == stage]
        dij0 = next((r['time_s'] for r in records if r['map'] == name
                     and r['method'] == 'dijkstra' and r['stage'] == 'plan'
                     and r['pair'] == 0), None)
        dij_first = None if dij0 is None else (info['dijkstra_inflation_s']
                                               + info['dijkstra_setup_s'] + dij0)
        rows.append({
            'map': name, 'cells': info['shape'], 'resolution': info['resolution'],
            'pairs': info['pairs'], 'obstacles': info.get('obstacles'),
            'vertices': info.get('vertices'), 'conversion_s': info.get('conversion_s'),
            'first_plan_s': info.get('first_plan_s'),
            'later_median_s': _q(times('cfs'), 50), 'later_p95_s': _q(times('cfs'), 95),
            'replan_median_s': _q(times('cfs', 'replan'), 50),
            'dijkstra_inflation_s': info['dijkstra_inflation_s'] + info['dijkstra_setup_s'],
            'dijkstra_median_s': _q(times('dijkstra'), 50),
            'dijkstra_replan_median_s': _q(times('dijkstra', 'replan'), 50),
            'dijkstra_first_s': dij_first,
            'first_ratio': (info['first_plan_s'] / dij_first) if dij_first else None,
            'later_ratio': _q(later.get(name, []), 50),
            'replan_ratio': _q(replan.get(name, []), 50),
            'rrt_median_s': _q(times('rrtconnect'), 50),
            'bitstar_median_s': _q(times('bitstar'), 50),
            'optimum_median_s': _q(times('optimum'), 50)})
    return rows


def _x(v, digits=2) -> str:
    return '-' if v is None else f'{v:.{digits}f}x'


def speed_table(rows: Sequence[Dict]) -> str:
    """Return the per-map speed table (times in ms)."""
    lines = ['| map (cells, obstacles / vertices) | pairs | conversion | first plan | later '
             'plans, median (p95) | replan | Dijkstra inflation + set-up | Dijkstra search, '
             'median | Dijkstra replan with the box | later / Dijkstra (median of pairs) | '
             'replan / Dijkstra replan | first / Dijkstra (inflation + search) | RRTConnect | '
             'BIT* | optimum (VG) |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        h, w = r['cells']
        lines.append(
            f'| {r["map"]} ({w}x{h}, {r["obstacles"]} / {r["vertices"]}) | {r["pairs"]} | '
            f'{_ms(r["conversion_s"])} | {_ms(r["first_plan_s"])} | '
            f'{_ms(r["later_median_s"])} ({_ms(r["later_p95_s"])}) | '
            f'{_ms(r["replan_median_s"])} | {_ms(r["dijkstra_inflation_s"])} | '
            f'{_ms(r["dijkstra_median_s"])} | {_ms(r["dijkstra_replan_median_s"])} | '
            f'{_x(r["later_ratio"])} | '
            f'{_x(r["replan_ratio"])} | {_x(r["first_ratio"])} | {_ms(r["rrt_median_s"])} | '
            f'{_ms(r["bitstar_median_s"])} | {_ms(r["optimum_median_s"])} |')
    return '\n'.join(lines)


def quality_table(rows: Sequence[Dict]) -> str:
    """Per map and method: success, validity, length / optimum, time."""
    lines = ['| map | method | runs | success (feasible) | valid paths | length / optimum, '
             'mean (worst) | time median (p95), ms | min clearance, m |',
             '|---|---|---|---|---|---|---|---|']
    for r in rows:
        ratio = '-' if r['ratio_mean'] is None else \
            f'{r["ratio_mean"]:.4f} ({r["ratio_max"]:.4f})'
        clear = '-' if r['min_clearance'] is None else f'{r["min_clearance"]:.4f}'
        lines.append(f'| {r["map"]} | {LABELS[(r["method"], r["stage"])]} | {r["runs"]} | '
                     f'{r["success"]}/{r["runs"]} ({r["feasible"]}) | {r["valid"]}/'
                     f'{r["paths"]} | {ratio} | {_ms(r["median_s"])} ({_ms(r["p95_s"])}) | '
                     f'{clear} |')
    return '\n'.join(lines)


def _target(what, goal, measured, met) -> Dict:
    return {'target': what, 'goal': goal, 'measured': measured, 'met': met}


def _worst(per_map: Dict[str, Optional[float]]):
    known = {k: v for k, v in per_map.items() if v is not None}
    if not known:
        return None, None
    name = max(known, key=known.get)
    return name, known[name]


def targets(records: Sequence[Dict], infos: Dict[str, Dict],
            dense: Optional[Sequence[Dict]] = None) -> List[Dict]:
    """Issue 12's targets with the measured values and verdicts (never asserted)."""
    items = []
    rows = speed_rows(records, infos)
    for stage, key, what in (('plan', 'later_ratio', 'new start/goal pair'),
                             ('replan', 'replan_ratio', 'replan after a dropped box')):
        peer = 'grid Dijkstra' if stage == 'plan' else "grid Dijkstra's replan with the box"

        per_map = {r['map']: r[key] for r in rows}
        name, worst = _worst(per_map)
        if worst is None:
            items.append(_target(f'maps: {what} / {peer} on the same pair',
                                 f'<= {TARGET_LOADED:g}x', 'not measured', None))
            continue
        listed = ', '.join(f'{m} {v:.2f}x' for m, v in per_map.items() if v is not None)
        items.append(_target(f'maps: {what} / {peer} on the same pair (median per map)',
                             f'<= {TARGET_LOADED:g}x on every map', listed,
                             worst <= TARGET_LOADED))
        items.append(_target(f'maps: {what}, worst map median', f'<= {TARGET_LOADED_WORST:g}x',
                             f'{worst:.2f}x ({name})', worst <= TARGET_LOADED_WORST))
    per_map = {r['map']: r['first_ratio'] for r in rows}
    name, worst = _worst(per_map)
    items.append(_target('maps: first plan on a new map (conversion included) / Dijkstra '
                         'inflation + set-up + search', '<= 1x on every map',
                         '-' if worst is None else ', '.join(
                             f'{m} {v:.2f}x' for m, v in per_map.items() if v is not None),
                         None if worst is None else worst <= 1.0))
    recs = _with_optimum(records)
    mine = [r for r in recs if r['method'] == 'cfs' and r['feasible']]
    ratios = [r['ratio'] for r in mine if r['ratio'] is not None]
    failed = [r for r in mine if not r['success']]
    if ratios:
        mean, worst = float(np.mean(ratios)) - 1.0, float(np.max(ratios)) - 1.0
        at = max((r for r in mine if r['ratio'] is not None), key=lambda r: r['ratio'])
        items.append(_target('maps: CFS length over the exact optimum, mean',
                             f'<= {100 * TARGET_MEAN_EXCESS:g} %', f'{100 * mean:+.3f} % over '
                             f'{len(ratios)} plans', mean <= TARGET_MEAN_EXCESS))
        items.append(_target('maps: CFS length over the exact optimum, worst',
                             f'<= {100 * TARGET_WORST_EXCESS:g} %',
                             f'{100 * worst:+.3f} % ({at["map"]} pair {at["pair"]}, '
                             f'{at["stage"]})', worst <= TARGET_WORST_EXCESS))
    items.append(_target('maps: CFS success and validity on feasible pairs', '100 %',
                         f'{len(mine) - len(failed)}/{len(mine)}' + (
                             '; failed: ' + ', '.join(f'{r["map"]} {r["pair"]} {r["stage"]} '
                                                      f'({r["why"] or r.get("status")})'
                                                      for r in failed[:4])
                             if failed else ''), not failed if mine else None))
    items.extend(_long_routes(recs, records, infos))
    items.extend(_ompl(recs))
    for d in dense or ():
        goal = TARGET_DENSE.get(d['obstacles'])
        items.append(_target(f'dense field: {d["label"]}, first plan', f'<= {goal:g} s',
                             f'{d["first_s"]:.2f} s' + ('' if d['ok'] else ' (FAILED)'),
                             bool(d['ok'] and d['first_s'] <= goal)))
    return items


def _long_routes(recs, records, infos) -> List[Dict]:
    longs = [r for r in recs if r['kind'] == 'long' and r['method'] == 'cfs'
             and r['stage'] == 'plan']
    if not longs:
        return []
    dij = _dijkstra_times(records)
    ratios = [r['time_s'] / dij[(r['map'], r['pair'])] for r in longs
              if (r['map'], r['pair']) in dij]
    excess = [r['ratio'] - 1.0 for r in longs if r['ratio'] is not None]
    res = infos[longs[0]['map']]['resolution']
    spacing = [r.get('spacing') for r in longs if r.get('spacing') is not None]
    dense = infos[longs[0]['map']].get('path_resolution')
    ok = all(r['success'] for r in longs)
    met = bool(ratios and ok and np.median(ratios) <= TARGET_LOADED and excess
               and max(excess) <= TARGET_WORST_EXCESS and dense
               and spacing and max(spacing) <= res * (1 + 1e-6))
    lengths = ', '.join(f'{r["optimum"]:.0f}' for r in longs if r['optimum'])
    parts = [f'median {np.median(ratios):.2f}x' if ratios else 'time not measured']
    if excess:
        parts.append(f'worst length {100 * max(excess):+.2f} %')
    parts.append(f'max spacing {max(spacing):.3f} m' if spacing and dense
                 else 'path_resolution not in PlannerConfig')
    if not ok:
        parts.append('a plan FAILED')
    return [_target(f'warehouse long routes ({lengths} m) at path_resolution = {res:g} m: '
                    f'time / Dijkstra, length over optimum, point spacing',
                    f'<= {TARGET_LOADED:g}x, <= {100 * TARGET_WORST_EXCESS:g} %, <= {res:g} m',
                    '; '.join(parts), met)]


def _ompl(recs) -> List[Dict]:
    bit = {(r['map'], r['pair']): r for r in recs if r['method'] == 'bitstar'
           and r['success'] and r['feasible']}
    cfs = {(r['map'], r['pair']): r for r in recs if r['method'] == 'cfs'
           and r['stage'] == 'plan'}
    both = [k for k in bit if k in cfs]
    if not both:
        return [_target("OMPL: CFS shorter than BIT*'s 1 s path in under 1/50 of its time",
                        'every pair', 'not measured', None)]
    shorter = [k for k in both if cfs[k]['success'] and cfs[k]['length'] < bit[k]['length']]
    # Equal to the float (a straight line both found): no path can be shorter; told apart.
    ties = [k for k in both if k not in shorter and cfs[k]['success']
            and abs(cfs[k]['length'] - bit[k]['length']) <= 1e-9 * bit[k]['length']]
    faster = [k for k in both if cfs[k]['time_s'] * TARGET_OMPL_SPEEDUP < bit[k]['time_s']]
    speed = [bit[k]['time_s'] / cfs[k]['time_s'] for k in both]
    tied = f', the same length on {len(ties)} (straight lines)' if ties else ''
    return [_target("OMPL: CFS shorter than BIT*'s 1 s path, in under 1/50 of its time "
                    '(same pairs, plans on the loaded map)', 'every pair',
                    f'shorter on {len(shorter)}/{len(both)}{tied}, faster by 50x on '
                    f'{len(faster)}/{len(both)} (BIT* time / CFS time: median '
                    f'{np.median(speed):.0f}x, min {np.min(speed):.2g}x)',
                    len(shorter) == len(both) and len(faster) == len(both))]


def method_table(records: Sequence[Dict]) -> str:
    """Return one row per method over every map: success, validity, length, time."""
    recs = _with_optimum(records)
    lines = ['| method | runs | success (feasible) | valid paths | length / optimum, mean '
             '(worst) | time median (p95), ms |', '|---|---|---|---|---|---|']
    for method, stage, label in ROWS:
        mine = [r for r in recs if r['method'] == method and r['stage'] == stage]
        if not mine:
            continue
        paths = [r for r in mine if r['length'] is not None]
        ratios = [r['ratio'] for r in mine if r['ratio'] is not None]
        ratio = '-' if not ratios else f'{np.mean(ratios):.4f} ({np.max(ratios):.4f})'
        times = [r['time_s'] for r in mine]
        lines.append(f'| {label} | {len(mine)} | {sum(r["success"] for r in mine)}/'
                     f'{len(mine)} ({sum(r["feasible"] for r in mine)}) | '
                     f'{sum(bool(r["valid"]) for r in paths)}/{len(paths)} | {ratio} | '
                     f'{_ms(_q(times, 50))} ({_ms(_q(times, 95))}) |')
    return '\n'.join(lines)
