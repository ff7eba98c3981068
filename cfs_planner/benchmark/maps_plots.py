"""The maps suite's pictures: every method's path over the map, and time against route length."""
from typing import Dict, Sequence

from cfs_planner.benchmark.maps_report import LABELS
import numpy as np

STYLE = {
    ('cfs', 'plan'): {'color': 'tab:blue', 'lw': 2.4, 'alpha': 0.85},
    ('cfs', 'first'): {'color': 'tab:blue', 'lw': 2.4, 'alpha': 0.85},
    ('dijkstra', 'plan'): {'color': 'tab:green', 'lw': 1.2},
    ('rrtconnect', 'plan'): {'color': 'tab:orange', 'lw': 1.2},
    ('bitstar', 'plan'): {'color': 'tab:purple', 'lw': 1.2},
    ('optimum', 'plan'): {'color': 'black', 'lw': 1.0, 'ls': ':'},
}
MARKERS = {('cfs', 'plan'): 'o', ('cfs', 'first'): 's', ('cfs', 'replan'): 'D',
           ('dijkstra', 'plan'): 'v', ('rrtconnect', 'plan'): '^', ('bitstar', 'plan'): 'P',
           ('optimum', 'plan'): '.'}


def pick_pair(records: Sequence[Dict], name: str):
    """Return the pair of ``name`` with the longest optimum among those all methods ran."""
    ran: Dict[int, set] = {}
    for r in records:
        if r['map'] == name and r['stage'] == 'plan' and r.get('path') is not None:
            ran.setdefault(r['pair'], set()).add(r['method'])
    methods = {r['method'] for r in records if r['map'] == name}
    best = [p for p, m in ran.items() if m >= methods - {'cfs'} and 'cfs' in m] or list(ran)
    if not best:
        return None
    opt = {r['pair']: r['length'] or 0.0 for r in records
           if r['map'] == name and r['method'] == 'optimum' and r['stage'] == 'plan'}
    return max(best, key=lambda p: opt.get(p, 0.0))


def plot_map_paths(runs, records: Sequence[Dict], names: Sequence[str], out_path: str) -> bool:
    """Paths of every method on one pair of each named map, the blocked cells underneath."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    cases = [(runs[n], pick_pair(records, n)) for n in names if n in runs]
    cases = [(run, pair) for run, pair in cases if pair is not None and run.image is not None]
    if not cases:
        return False
    fig, axes = plt.subplots(1, len(cases), figsize=(7.5 * len(cases), 7.5), squeeze=False)
    for ax, (run, pair) in zip(axes[0], cases):
        grid = run.image
        x0, y0, x1, y1 = grid.extent
        ax.imshow(np.where(grid.blocked, 0.25, 1.0), origin='lower', extent=(x0, x1, y0, y1),
                  cmap='gray', vmin=0, vmax=1, interpolation='nearest')
        mine = [r for r in records if r['map'] == run.name and r['pair'] == pair
                and r['stage'] in ('plan',) and r.get('path') is not None]
        for r in mine:
            p = np.asarray(r['path'])
            ok = r['valid'] and r['claimed']
            ax.plot(p[:, 0], p[:, 1], **STYLE.get((r['method'], r['stage']), {}),
                    **({} if ok else {'ls': '--'}),
                    label=f'{LABELS[(r["method"], r["stage"])]}: {r["length"]:.2f} m, '
                          f'{1e3 * r["time_s"]:.0f} ms' + ('' if ok else ' (INVALID)'))
        if mine:
            p = np.asarray(mine[0]['path'])
            ax.plot(*p[0], 'go', ms=8)
            ax.plot(*p[-1], 'r*', ms=13)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect('equal')
        ax.set_title(f'{run.name}, pair {pair} (robot radius 0.2 m)')
        ax.legend(fontsize=7, loc='upper center', bbox_to_anchor=(0.5, -0.05), framealpha=0.9)
    fig.tight_layout()
    fig.savefig(out_path, dpi=100)
    plt.close(fig)
    return True


def plot_time_vs_length(records: Sequence[Dict], out_path: str) -> bool:
    """Time (log) against the route's optimum length, one marker per method and stage."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    opt = {(r['map'], r['pair'], r['stage']): r['length'] for r in records
           if r['method'] == 'optimum'}
    fig, ax = plt.subplots(figsize=(8, 5.5))
    drawn = False
    for key, label in LABELS.items():
        pts = [(opt.get((r['map'], r['pair'], 'replan' if r['stage'] == 'replan' else 'plan')),
                r['time_s']) for r in records if (r['method'], r['stage']) == key]
        pts = [(x, 1e3 * y) for x, y in pts if x]
        if not pts:
            continue
        color = STYLE.get(key, {}).get('color', 'tab:red')
        ax.scatter(*zip(*pts), s=22, marker=MARKERS.get(key, 'o'), color=color,
                   label=label, alpha=0.75)
        drawn = True
    if not drawn:
        plt.close(fig)
        return False
    ax.set_yscale('log')
    ax.set_xlabel('route length: the exact optimum (m)')
    ax.set_ylabel('time per plan (ms)')
    ax.set_title('Maps suite: time against route length, every map and pair', fontsize=10)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
    return True
