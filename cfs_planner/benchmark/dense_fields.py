"""
Dense fields for issue 12's targets: 3000 mixed obstacles and 10,000 boxes, first plans.

Obstacles sit one per cell of a jittered lattice (2.2 m pitch, about 0.2 obstacles per
square metre as the large generated scenes), so no two overlap and 0.4 m lanes stay open
along the lattice lines: the fields are feasible by construction and build in well under a
second, where rejection sampling would take minutes. The start and goal lie in the free
margins left and right, a quarter and three quarters up, so the route crosses the field
diagonally.
"""
import time
from typing import Dict, List

from cfs_planner.benchmark import fresh_process, scenes
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
import numpy as np

PITCH = 2.2
MARGIN = 2.0
FIELDS = ((3000, 'mixed', '3000 convex and non-convex obstacles'),
          (10000, 'boxes', '10,000 boxes'))


def lattice_field(count: int, shapes: str, seed: int = scenes.DEFAULT_SEED,
                  radius: float = 0.0) -> Scene:
    """``count`` obstacles on a jittered lattice (``shapes``: 'mixed' or 'boxes')."""
    rng = np.random.default_rng([seed, 2000 + count])
    cols = int(np.ceil(np.sqrt(count * 1.5)))
    rows = int(np.ceil(count / cols))
    width, height = cols * PITCH + 2 * MARGIN, rows * PITCH
    polys = []
    kinds = (scenes._convex, scenes._star, scenes._ell)
    for k in range(count):
        r, c = divmod(k, cols)
        size = rng.uniform(0.6, 1.4)
        room = (PITCH - size) / 2.0 - 0.2
        center = (MARGIN + (c + 0.5) * PITCH + rng.uniform(-room, room),
                  (r + 0.5) * PITCH + rng.uniform(-room, room))
        if shapes == 'boxes':
            w, h = rng.uniform(0.4, 1.0) * size, rng.uniform(0.4, 1.0) * size
            pts = scenes._box(center, w, h)
        else:
            pts = kinds[rng.integers(len(kinds))](rng, center, size)
        polys.append(make_obstacle(k + 1, np.round(pts, 6).tolist(), repair=True))
    # Corners apart, so the route crosses the field diagonally among the obstacles.
    return Scene(Bounds(0.0, 0.0, width, height), (MARGIN / 2, 0.25 * height),
                 (width - MARGIN / 2, 0.75 * height),
                 tuple(polys), robot_radius=radius, name=f'{shapes}-{count}')


def first_plan(count: int, shapes: str) -> Dict:
    """Time the first plan on one dense field in this process (every cache cleared)."""
    from cfs_planner.core import qp
    from cfs_planner.core.collision import CollisionChecker
    from cfs_planner.core.config import PlannerConfig
    from cfs_planner.core.planner import clear_caches, plan
    scene = lattice_field(count, shapes)
    clear_caches()
    qp.POOL.clear()   # as a new process finds it: no problem set up before
    t0 = time.perf_counter()
    result = plan(scene, PlannerConfig())
    elapsed = time.perf_counter() - t0
    ok = bool(result.ok and CollisionChecker(scene).path_is_free(result.path))
    clear_caches()
    return {'first_s': elapsed, 'ok': ok, 'status': str(result.status)}


def first_plans(progress=None, runs: int = 3, timeout: float = 600.0) -> List[Dict]:
    """
    Time the first plan on each dense field in ``runs`` new Python processes (the median).

    As the command line would plan it, imports before the timing. The benchmark's own
    process is no first plan's place: after the maps suite it planned the 3000-obstacle
    field in 0.39 s, before them in 0.24 s, and a new process takes 0.27-0.35 s (freshly
    allocated memory, then the machine's load).
    """
    out = []
    for count, shapes, label in FIELDS:
        rows = []
        for _ in range(runs):
            rows.append(fresh_process.call('cfs_planner.benchmark.dense_fields', 'first_plan',
                                           count, shapes, timeout=timeout))
        times = [r['first_s'] for r in rows]
        row = {'first_s': float(np.median(times)), 'runs_s': times,
               'ok': all(r['ok'] for r in rows), 'status': rows[-1]['status']}
        out.append({'obstacles': count, 'label': label, 'process': 'fresh interpreter',
                    **row})
        if progress:
            progress.step(f'dense field {label}: first plan {row["first_s"]:.2f} s '
                          f'{"ok" if row["ok"] else "FAILED"}')
    return out
