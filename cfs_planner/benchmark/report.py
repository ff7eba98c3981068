"""Turn benchmark records into numbers: the Markdown tables, the JSON document, the plots."""
import json
import math
import os
import platform
import subprocess
from typing import Dict, List, Optional, Sequence

from cfs_planner.benchmark.runner import DEFAULT
import numpy as np

# Targets of issue 5 (reported against, never asserted).
TARGET_LENGTH_RATIO = 1.01
TARGET_SEED_MS = 3.0
TARGET_LARGE_MS = 50.0
TARGET_X_CVXPY = 30.0
TARGET_X_SLSQP = 100.0
DENSE_LARGE_KINDS = ('dense', 'large100', 'large200')


def machine_info() -> Dict[str, str]:
    """CPU model, core count, Python and the versions of the numeric packages."""
    info = {'python': platform.python_version(), 'platform': platform.platform(),
            'cores': str(os.cpu_count())}
    try:
        out = subprocess.run(['lscpu'], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith('Model name:'):
                info['cpu'] = line.split(':', 1)[1].strip()
            if line.startswith('CPU(s):'):
                info['cores'] = line.split(':', 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        info['cpu'] = platform.processor() or 'unknown'
    for module in ('numpy', 'scipy', 'shapely', 'osqp', 'cvxpy', 'clarabel',
                   'extremitypathfinder', 'numba'):
        info[module] = _version(module)
    return info


def _version(module: str) -> str:
    try:
        from importlib.metadata import version
        return version(module)
    except Exception:  # noqa: BLE001 - not installed
        return 'not installed'


def _q(values, q) -> Optional[float]:
    return float(np.percentile(values, q)) if len(values) else None


def _geo(values) -> Optional[float]:
    values = [v for v in values if v and v > 0 and math.isfinite(v)]
    return float(math.exp(np.mean(np.log(values)))) if values else None


def per_scene(records: Sequence[Dict]) -> Dict:
    """(scene, method) -> its runs summarised: verdict of the cold run, cold and warm times."""
    groups: Dict = {}
    for r in records:
        groups.setdefault((r['scene'], r['method']), []).append(r)
    out = {}
    for key, runs in groups.items():
        cold = runs[0]
        warm = [r['time_s'] for r in runs[1:]] or [cold['time_s']]
        out[key] = {'kind': cold['kind'], 'feasible': cold['feasible'],
                    'success': all(r['success'] for r in runs), 'runs': runs,
                    'cold_s': cold['time_s'], 'warm_median_s': float(np.median(warm)),
                    'warm': warm, 'claimed': cold['claimed'],
                    'collision_free': cold['collision_free'], 'length': cold['length'],
                    'iterations': cold['iterations'], 'timed_out': cold['timed_out'],
                    'status': cold['status']}
    return out


def aggregate(records: Sequence[Dict], refs: Dict[str, Dict], methods: Sequence[str],
              kinds: Sequence[str]) -> List[Dict]:
    """One row per (method, kind) and per method over all kinds ('all')."""
    scenes = per_scene(records)
    rows = []
    for m in methods:
        for kind in list(kinds) + ['all']:
            keys = [k for k in scenes
                    if k[1] == m and kind in ('all', scenes[k]['kind'])]
            if not keys:
                continue
            rows.append(_row(m, kind, keys, scenes, refs))
    return rows


def _row(m, kind, keys, scenes, refs) -> Dict:
    runs = [r for k in keys for r in scenes[k]['runs']]
    claimed = [r for r in runs if r['claimed']]
    ratios = []
    for k in keys:
        s = scenes[k]
        ref = refs.get(k[0], {}).get('length')
        if s['feasible'] and ref and s['success'] and s['length']:
            ratios.append(s['length'] / ref)
    warm = [t for k in keys for t in scenes[k]['warm']]
    cold = [scenes[k]['cold_s'] for k in keys]
    vs_cold, vs_warm = [], []
    for k in keys:
        d = scenes.get((k[0], DEFAULT))
        if d is None or m == DEFAULT:
            continue
        vs_cold.append(scenes[k]['cold_s'] / d['cold_s'])
        vs_warm.append(scenes[k]['warm_median_s'] / d['warm_median_s'])
    feasible = [k for k in keys if scenes[k]['feasible']]
    return {
        'method': m, 'kind': kind, 'scenes': len(keys), 'runs': len(runs),
        'success_rate': float(np.mean([r['success'] for r in runs])),
        'success_feasible': (float(np.mean([scenes[k]['success'] for k in feasible]))
                             if feasible else None),
        'paths_returned': len(claimed),
        'collision_free_rate': (float(np.mean([r['collision_free'] for r in claimed]))
                                if claimed else None),
        'length_ratio_mean': float(np.mean(ratios)) if ratios else None,
        'length_ratio_max': float(np.max(ratios)) if ratios else None,
        'length_ratio_n': len(ratios),
        'time_median_s': _q(warm, 50), 'time_p95_s': _q(warm, 95),
        'cold_median_s': _q(cold, 50),
        'iterations_median': _q([scenes[k]['iterations'] for k in keys], 50),
        'timed_out': int(sum(scenes[k]['timed_out'] for k in keys)),
        'x_default_cold_geo': _geo(vs_cold),
        'x_default_cold_min': min(vs_cold) if vs_cold else None,
        'x_default_warm_geo': _geo(vs_warm),
    }


def _pct(v) -> str:
    return '-' if v is None else f'{100 * v:.0f} %'


def _ms(v) -> str:
    if v is None:
        return '-'
    ms = 1e3 * v
    return f'{ms:.2f}' if ms < 10 else (f'{ms:.1f}' if ms < 100 else f'{ms:.0f}')


def _ratio(v, digits=3) -> str:
    return '-' if v is None else f'{v:.{digits}f}'


def _times(v) -> str:
    if v is None:
        return '-'
    return f'{v:.0f}x' if v >= 10 else f'{v:.2g}x'


def markdown_table(rows: Sequence[Dict], labels: Dict[str, str]) -> str:
    """Return the per-method, per-kind table as Markdown."""
    head = ('| method | kind | scenes (runs) | success | collision-free (paths) | '
            'length / optimum mean | max | time median ms | p95 ms | cold ms | iterations | '
            'time / default (cold, geo-mean) | min | capped |')
    lines = [head, '|' + '---|' * 14]
    for r in rows:
        lines.append(
            f'| {labels.get(r["method"], r["method"])} | {r["kind"]} | {r["scenes"]} '
            f'({r["runs"]}) | {_pct(r["success_rate"])} | {_pct(r["collision_free_rate"])} '
            f'({r["paths_returned"]}) | {_ratio(r["length_ratio_mean"], 4)} | '
            f'{_ratio(r["length_ratio_max"], 4)} | {_ms(r["time_median_s"])} | '
            f'{_ms(r["time_p95_s"])} | {_ms(r["cold_median_s"])} | '
            f'{_ratio(r["iterations_median"], 0)} | {_times(r["x_default_cold_geo"])} | '
            f'{_times(r["x_default_cold_min"])} | {r["timed_out"] or ""} |')
    return '\n'.join(lines)


def summary_table(rows: Sequence[Dict], labels: Dict[str, str]) -> str:
    """One row per method over every scene."""
    head = ('| method | success (feasible scenes) | success (all) | collision-free | '
            'length / optimum mean | max | time median ms | p95 ms | '
            'time / default (cold, geo-mean) | time / default (repeats, geo-mean) | '
            'capped runs |')
    lines = [head, '|' + '---|' * 11]
    for r in rows:
        if r['kind'] != 'all':
            continue
        lines.append(
            f'| {labels.get(r["method"], r["method"])} | {_pct(r["success_feasible"])} | '
            f'{_pct(r["success_rate"])} | {_pct(r["collision_free_rate"])} | '
            f'{_ratio(r["length_ratio_mean"], 4)} | {_ratio(r["length_ratio_max"], 4)} | '
            f'{_ms(r["time_median_s"])} | {_ms(r["time_p95_s"])} | '
            f'{_times(r["x_default_cold_geo"])} | {_times(r["x_default_warm_geo"])} | '
            f'{r["timed_out"] or ""} |')
    return '\n'.join(lines)


def targets(records, rows, refs, seed_replan: Optional[Dict], available: Dict,
            large_first: Optional[List[Dict]] = None) -> List[Dict]:
    """Each target of issues 3 and 5 with the measured value and met / MISSED."""
    out = []
    scenes = per_scene(records)
    d_all = next((r for r in rows if r['method'] == DEFAULT and r['kind'] == 'all'), None)
    if d_all:
        out.append(_target('default: collision-free paths', '100 %',
                           _pct(d_all['collision_free_rate']),
                           d_all['collision_free_rate'] in (None, 1.0)))
        out.append(_target('default: success on feasible scenes (traps, mazes included)',
                           '100 %', _pct(d_all['success_feasible']),
                           d_all['success_feasible'] == 1.0))
        infeasible = [s for k, s in scenes.items() if k[1] == DEFAULT and not s['feasible']]
        if infeasible:
            ok = float(np.mean([s['success'] for s in infeasible]))
            out.append(_target('default: infeasible scenes refused (no path returned)',
                               '100 %', _pct(ok), ok == 1.0))
        lr = d_all['length_ratio_mean']
        out.append(_target('default: mean length / exact optimum', '<= 1.01',
                           _ratio(lr, 4), lr is not None and lr <= TARGET_LENGTH_RATIO))
    if seed_replan:
        v = seed_replan.get('replan_median_s')
        out.append(_target('default: median replan, seed scene, 50 waypoints', '< 3 ms',
                           f'{_ms(v)} ms (cold first plan {_ms(seed_replan.get("cold_s"))} ms)',
                           v is not None and 1e3 * v < TARGET_SEED_MS))
    if large_first:
        worst = max(large_first, key=lambda r: r['first_median_s'])
        replan = max(r['replan_median_s'] for r in large_first)
        ok = all(r['ok'] for r in large_first)
        out.append(_target(
            f'default: first plan on a new field of 100 obstacles, 100 waypoints (caches '
            f'cleared; median per scene, worst of {len(large_first)} scenes)', '< 50 ms',
            f'{_ms(worst["first_median_s"])} ms ({worst["scene"]}); replans at most '
            f'{_ms(replan)} ms' + ('' if ok else '; a plan FAILED'),
            ok and 1e3 * worst['first_median_s'] < TARGET_LARGE_MS))
    for name, goal, what in (('seed_cvxpy', TARGET_X_CVXPY, 'cvxpy seed method'),
                             ('slsqp', TARGET_X_SLSQP, 'SLSQP')):
        row = next((r for r in rows if r['method'] == name and r['kind'] == 'all'), None)
        if not available.get(name, (True, ''))[0]:
            out.append(_target(f'default faster than the {what}', f'>= {goal:.0f}x',
                               'not measured: ' + available[name][1], None))
            continue
        if row is None or row['x_default_cold_geo'] is None:
            continue
        v, lo = row['x_default_cold_geo'], row['x_default_cold_min']
        capped = f', {row["timed_out"]} runs stopped at the cap' if row['timed_out'] else ''
        feasible = [s['cold_s'] / scenes[(k[0], DEFAULT)]['cold_s'] for k, s in scenes.items()
                    if k[1] == name and s['feasible'] and (k[0], DEFAULT) in scenes]
        on_feasible = (f'; feasible scenes only {_times(_geo(feasible))}, min '
                       f'{_times(min(feasible))}' if feasible else '')
        out.append(_target(f'default faster than the {what} (same scenes, cold, geo-mean; '
                           f'min)', f'>= {goal:.0f}x',
                           f'{_times(v)} (min {_times(lo)}{capped}{on_feasible})', v >= goal))
    if available.get('exact_vg', (True, ''))[0]:
        pairs = []
        for k, s in scenes.items():
            if k[1] != 'exact_vg' or s['kind'] not in DENSE_LARGE_KINDS:
                continue
            d = scenes.get((k[0], DEFAULT))
            if d is None or s['status'].startswith('skipped'):
                continue
            pairs.append((k[0], s['cold_s'] / d['cold_s']))
        if pairs:
            worst = min(pairs, key=lambda p: p[1])
            out.append(_target('default faster than preparing + querying extremitypathfinder '
                               '(dense and large scenes, every scene)', '> 1x each',
                               f'min {_times(worst[1])} ({worst[0]}), geo-mean '
                               f'{_times(_geo([p[1] for p in pairs]))} over {len(pairs)}',
                               worst[1] > 1.0))
    else:
        out.append(_target('default faster than extremitypathfinder', '> 1x',
                           'not measured: ' + available['exact_vg'][1], None))
    return out


def _target(what, goal, value, met) -> Dict:
    return {'target': what, 'goal': goal, 'measured': value,
            'met': met}


def targets_table(items: Sequence[Dict]) -> str:
    """Return the targets as a Markdown table."""
    lines = ['| target | goal | measured | verdict |', '|---|---|---|---|']
    for t in items:
        verdict = 'not measured' if t['met'] is None else ('met' if t['met'] else '**MISSED**')
        lines.append(f'| {t["target"]} | {t["goal"]} | {t["measured"]} | {verdict} |')
    return '\n'.join(lines)


def write_json(path: str, document: Dict):
    """Write the raw results (numbers as plain floats)."""
    with open(path, 'w', encoding='utf-8') as fh:
        json.dump(document, fh, indent=1, default=_plain, allow_nan=False)


def _plain(value):
    if isinstance(value, (np.floating,)):
        return float(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def sanitize(value):
    """Replace NaN and infinities (not JSON) by None, recursively."""
    if isinstance(value, dict):
        return {k: sanitize(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [sanitize(v) for v in value]
    if isinstance(value, (float, np.floating)) and not math.isfinite(float(value)):
        return None
    return value


# --- plots ------------------------------------------------------------------------------

def plot_scaling(points: Sequence[Dict], axis: str, labels: Dict[str, str], out_path: str,
                 title: str):
    """Median time (log) against waypoints or obstacles, one line per method."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for m in dict.fromkeys(p['method'] for p in points):
        pts = [p for p in points if p['method'] == m]
        xs = [p[axis] for p in pts]
        ys = [1e3 * p['median_s'] for p in pts]
        line, = ax.plot(xs, ys, marker='o', label=labels.get(m, m))
        bad = [(p[axis], 1e3 * p['median_s']) for p in pts
               if p['timed_out'] or not p['claimed'] or p['collision_free'] is False]
        if bad:
            ax.scatter(*zip(*bad), marker='x', s=80, color=line.get_color(), zorder=5)
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel(axis)
    ax.set_ylabel('planning time, median (ms)')
    ax.set_title(title + '\n(x: capped, failed or colliding)', fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


PATH_STYLE = {
    'cfs_default': {'color': 'tab:blue', 'lw': 3.0, 'alpha': 0.8},
    'cfs_seed': {'color': 'tab:orange', 'lw': 1.8},
    'seed_cvxpy': {'color': 'tab:green', 'lw': 1.5},
    'slsqp': {'color': 'tab:red', 'lw': 1.5},
    'exact_vg': {'color': 'black', 'lw': 1.0, 'ls': ':'},
}


def plot_paths(cases: Sequence, labels: Dict[str, str], out_path: str):
    """Paths of every method on a few scenes; cases are (bench_scene, {method: path or None})."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(cases), figsize=(7 * len(cases), 4.8), squeeze=False)
    for ax, (bench, paths) in zip(axes[0], cases):
        scene = bench.scene
        for ob in scene.obstacles:
            parts = getattr(ob.polygon, 'geoms', [ob.polygon])
            for part in parts:
                xy = np.asarray(part.exterior.coords)
                ax.fill(xy[:, 0], xy[:, 1], color='0.6', alpha=0.8, lw=0)
                if scene.robot_radius > 0:
                    g = part.buffer(scene.robot_radius)
                    gx = np.asarray(g.exterior.coords)
                    ax.plot(gx[:, 0], gx[:, 1], color='0.6', lw=0.6, ls=':')
        for m, (path, ok) in paths.items():
            if path is None:
                continue
            p = np.asarray(path)
            style = PATH_STYLE.get(m, {'lw': 1.5})
            ax.plot(p[:, 0], p[:, 1], **{**style, **({} if ok else {'ls': '--'})},
                    label=f'{labels.get(m, m)}' + ('' if ok else ' (failed or collides)'))
        ax.plot(*scene.start, 'go', ms=7)
        ax.plot(*scene.goal, 'r*', ms=11)
        b = scene.bounds
        ax.set_xlim(b.min_x, b.max_x)
        ax.set_ylim(b.min_y, b.max_y)
        ax.set_aspect('equal')
        ax.set_title(f'{bench.name} (radius {scene.robot_radius:g})')
        ax.legend(fontsize=7, loc='upper left')
    fig.tight_layout()
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
