"""
The maps suite: the planner and its peers on real occupancy-grid maps, on the same pairs.

Every shipped map (Nav2's depot, warehouse, TurtleBot3 sandbox, smoother world and the three
100 m x 100 m maps of Nav2's planner benchmark), robot radius 0.2 m. On each map: the
planner (map conversion, the first plan with conversion and cleared caches, later plans on
new pairs of the same loaded map, replans after an added box), the grid Dijkstra (scikit-
image, inflation and search timed apart), OMPL's RRTConnect + simplification and BIT*
(1 s, path length), and the exact optimum (the core's visibility graph at margin 0 on the
exact blocked-cell polygons). Every path is judged by :class:`CellJudge`.
"""
from dataclasses import dataclass, field
import gc
import math
import os
import time
from typing import Dict, List, Optional, Sequence

from cfs_planner.benchmark import map_pairs
from cfs_planner.benchmark.cell_check import CellJudge
from cfs_planner.benchmark.grid_peers import Grid, GridDijkstra
from cfs_planner.core.maps.grid import blocked_cells
from cfs_planner.core.maps.map_file import load_map
from cfs_planner.core.maps.polygons import grid_obstacles
from cfs_planner.core.search.astar import shortest_polyline
import numpy as np
import shapely

RADIUS = 0.2
NAV2_MAPS = ('100by100_10', '100by100_15', '100by100_20')
MAPS = NAV2_MAPS + ('depot', 'warehouse', 'tb3_sandbox', 'smoothers_world')
LONG_MAP = 'warehouse'
BOX_SIDE = 0.5          # metres: the box dropped across the path for the replans


@dataclass
class MapSettings:
    """Pair counts per map and method, and OMPL's budgets."""

    maps: Sequence[str] = MAPS
    pairs: int = 20                # random pairs per map
    long_pairs: int = 3            # extra long warehouse routes
    long_length: float = 50.0      # metres of 8-connected grid route, at least
    replans: int = 5               # pairs replanned after a box is dropped on the path
    first_runs: int = 3            # cold first plans (and Dijkstra builds); the median counts
    rrt_pairs: int = 20
    bitstar_pairs: int = 3
    bitstar_budget: float = 1.0
    rrt_budget: float = 10.0
    plot_maps: Sequence[str] = ('100by100_20', 'warehouse')


FULL_MAPS = MapSettings()
QUICK_MAPS = MapSettings(maps=('depot', '100by100_10'), pairs=2, long_pairs=0, replans=1,
                         rrt_pairs=2, bitstar_pairs=1, first_runs=1,
                         plot_maps=('depot', '100by100_10'))


def available():
    """Return (True, '') when the core reads maps and the peers import, else (False, why)."""
    try:
        import skimage.graph  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means unavailable
        return False, f'{type(exc).__name__}: {exc}'
    return True, ''


def map_dir(explicit: Optional[str] = None) -> Optional[str]:
    """Return the repository's maps/, else ../shared/maps beside the repository."""
    here = os.path.dirname(os.path.abspath(__file__))
    root = os.path.normpath(os.path.join(here, '..', '..'))
    for d in ([explicit] if explicit else [os.path.join(root, 'maps'),
                                           os.path.join(root, '..', 'shared', 'maps')]):
        if d and os.path.isdir(d):
            return os.path.normpath(d)
    return None


@dataclass
class MapRun:
    """Everything measured on one map."""

    name: str
    info: Dict = field(default_factory=dict)
    records: List[Dict] = field(default_factory=list)
    image: Optional[Grid] = None


def _quiet_gc():
    gc.collect()
    gc.freeze()


def _planner_config(resolution: float):
    from cfs_planner.core.config import PlannerConfig
    names = {f.name for f in PlannerConfig.__dataclass_fields__.values()}
    extra = {'path_resolution': resolution} if 'path_resolution' in names else {}
    return PlannerConfig(**extra).validate(), bool(extra)


def _length(path) -> Optional[float]:
    if path is None:
        return None
    p = np.asarray(path, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def _turning(path) -> float:
    d = np.diff(np.asarray(path, dtype=float), axis=0)
    d = d[np.linalg.norm(d, axis=1) > 0]
    if len(d) < 2:
        return 0.0
    a = np.arctan2(d[:, 1], d[:, 0])
    return float(np.sum(np.abs((np.diff(a) + np.pi) % (2 * np.pi) - np.pi)))


def _box(center, side=BOX_SIDE):
    h = side / 2.0
    return shapely.box(center[0] - h, center[1] - h, center[0] + h, center[1] + h)


def _point_along(path, fraction: float):
    line = shapely.LineString(np.asarray(path, dtype=float))
    p = line.interpolate(fraction, normalized=True)
    return (p.x, p.y)


def run_map(name: str, yaml_path: str, settings: MapSettings, progress,
            keep_paths: bool = False) -> MapRun:
    """Run every method on one map's pairs; return its records (with paths if asked)."""
    from cfs_planner.core.planner import clear_caches, plan
    from cfs_planner.core.scene import Bounds, Obstacle, Scene
    out = MapRun(name)
    t0 = time.perf_counter()
    gm = load_map(yaml_path)
    out.info['load_s'] = time.perf_counter() - t0
    blocked = np.asarray(blocked_cells(gm), dtype=bool)
    res = float(gm.resolution)
    grid = Grid(blocked, res, (float(gm.origin[0]), float(gm.origin[1])))
    out.image = grid
    bounds = Bounds(*grid.extent)
    config, dense = _planner_config(res)
    out.info.update({'shape': list(blocked.shape), 'resolution': res,
                     'blocked_share': float(blocked.mean()), 'path_resolution': dense})

    judge = CellJudge(grid, RADIUS)
    t0 = time.perf_counter()
    exact = tuple(Obstacle(i, p) for i, p in enumerate(judge.exact_polygons()))
    out.info['exact_polygons_s'] = time.perf_counter() - t0
    out.info['exact_vertices'] = int(sum(shapely.get_num_coordinates(o.polygon) for o in exact))

    # The set-up of both sides of the first-plan ratio is the median of a few builds: one
    # cold run moves by half on a shared machine.
    builds = [GridDijkstra(grid, RADIUS) for _ in range(settings.first_runs)]
    dj = builds[-1]
    out.info['dijkstra_inflation_s'] = _median([b.inflation_s for b in builds])
    out.info['dijkstra_setup_s'] = _median([b.setup_s for b in builds])
    del builds[:-1]
    eligible = map_pairs.eligible_cells(dj.clear, RADIUS)
    if name in NAV2_MAPS:
        cells = map_pairs.nav2_pairs(eligible, res, settings.pairs)
        protocol = 'nav2'
    else:
        region = map_pairs.largest_region(eligible, dj.free)
        cells = map_pairs.map_pairs(region, res, settings.pairs)
        protocol = 'largest free region'
        if name == LONG_MAP and settings.long_pairs:
            cells += map_pairs.long_pairs(region, dj.mcp, res, settings.long_pairs,
                                          settings.long_length)
    pairs = [(grid.center(*a), grid.center(*b)) for a, b in cells]
    kinds = ['random'] * settings.pairs + ['long'] * (len(pairs) - settings.pairs)
    out.info.update({'protocol': protocol, 'pairs': len(pairs)})
    progress.note(f'{name}: {blocked.shape[1]}x{blocked.shape[0]} cells at {res:g} m, '
                  f'{len(pairs)} pairs ({protocol}); Dijkstra inflation '
                  f'{1e3 * dj.inflation_s:.0f} ms + set-up {1e3 * dj.setup_s:.0f} ms')
    keep = keep_paths

    def record(i, method, path, seconds, claimed=True, stage='plan', extra_box=None,
               **more):
        verdict = {'valid': None, 'clearance': None, 'why': None}
        if path is not None:
            verdict = judge.judge(path)
            if extra_box is not None and verdict['valid']:
                gap = float(shapely.distance(shapely.LineString(path), extra_box))
                if gap < RADIUS - judge.tolerance:
                    verdict = {'valid': False, 'clearance': gap,
                               'why': f'{gap:.4f} m from the added box'}
        r = {'map': name, 'pair': i, 'kind': kinds[i], 'method': method, 'stage': stage,
             'start': list(pairs[i][0]), 'goal': list(pairs[i][1]),
             'time_s': seconds, 'claimed': bool(claimed and path is not None),
             'length': _length(path), **verdict, **more}
        if keep:
            r['path'] = None if path is None else np.round(np.asarray(path), 4).tolist()
        out.records.append(r)
        return r

    # The exact optimum first: it tells which pairs are feasible.
    optimum = {}
    for i, (s, g) in enumerate(pairs):
        scene = Scene(bounds, s, g, exact, RADIUS)
        t0 = time.perf_counter()
        path = shortest_polyline(scene, config, margin=0.0)
        r = record(i, 'optimum', path, time.perf_counter() - t0,
                   turning=None if path is None else _turning(path))
        optimum[i] = r['length']
    progress.step(f'{name:<16} optimum      {sum(v is not None for v in optimum.values())}'
                  f'/{len(pairs)} pairs feasible')

    # The planner: first plan on the new map (conversion included), then the loaded map.
    s, g = pairs[0]
    conversions, firsts = [], []
    for _ in range(settings.first_runs):   # each from cold caches; the last one's stay
        _quiet_gc()
        clear_caches()
        t0 = time.perf_counter()
        obstacles = tuple(grid_obstacles(gm))
        conversions.append(time.perf_counter() - t0)
        result = plan(Scene(bounds, s, g, obstacles, RADIUS), config)
        firsts.append(time.perf_counter() - t0)
    conversion, first = _median(conversions), _median(firsts)
    out.info.update({'conversion_s': conversion, 'first_plan_s': first,
                     'obstacles': len(obstacles), 'vertices': int(sum(
                         shapely.get_num_coordinates(o.polygon) for o in obstacles))})
    record(0, 'cfs', result.path if result.ok else None, first, result.ok, stage='first',
           conversion_s=conversion, status=str(result.status))
    later, later_paths = {}, {}
    # Pair 0 again last: every pair then has a later plan (its goal long out of the memo).
    for i in list(range(1, len(pairs))) + [0]:
        s, g = pairs[i]
        t0 = time.perf_counter()
        result = plan(Scene(bounds, s, g, obstacles, RADIUS), config)
        r = record(i, 'cfs', result.path if result.ok else None, time.perf_counter() - t0,
                   result.ok, status=str(result.status), spacing=_spacing(result))
        later[i] = r
        later_paths[i] = result.path if result.ok else None
    progress.step(f'{name:<16} planner      first {1e3 * first:.0f} ms (conversion '
                  f'{1e3 * conversion:.0f} ms), later median '
                  f'{1e3 * _median([r["time_s"] for r in later.values()]):.1f} ms')

    # Replans: a box across the planner's path, at its middle; its optimum too.
    next_id = max((o.id for o in obstacles), default=0) + 1
    done = 0
    for i, path in later_paths.items():
        if done >= settings.replans:
            break
        if path is None or i == 0:
            continue
        s, g = pairs[i]
        center = _point_along(path, 0.5)
        box = _box(center)
        if min(shapely.distance(box, shapely.Point(p)) for p in (s, g)) < RADIUS + 0.1:
            continue
        ob = Obstacle(next_id, box)
        t0 = time.perf_counter()
        result = plan(Scene(bounds, s, g, obstacles + (ob,), RADIUS), config)
        record(i, 'cfs', result.path if result.ok else None, time.perf_counter() - t0,
               result.ok, stage='replan', extra_box=box, status=str(result.status),
               box=list(center))
        t0 = time.perf_counter()
        with_box = exact + (Obstacle(len(exact), box),)
        opt = shortest_polyline(Scene(bounds, s, g, with_box, RADIUS), config, margin=0.0)
        record(i, 'optimum', opt, time.perf_counter() - t0, stage='replan', extra_box=box,
               turning=None if opt is None else _turning(opt))
        path, seconds = dj.replan(s, g, box.bounds)
        record(i, 'dijkstra', path, seconds, stage='replan', extra_box=box)
        done += 1
    progress.step(f'{name:<16} replans      {done} after a {BOX_SIDE:g} m box')

    for i, (s, g) in enumerate(pairs):
        path, seconds = dj.plan(s, g)
        record(i, 'dijkstra', path, seconds)
    times = [r['time_s'] for r in out.records if r['method'] == 'dijkstra'
             and r['stage'] == 'plan']
    progress.step(f'{name:<16} dijkstra     search median {1e3 * _median(times):.0f} ms')
    _run_ompl(out, grid, dj.clear, pairs, settings, record, progress)
    out.info['optimum'] = optimum
    return out


def _spacing(result) -> Optional[float]:
    if not result.ok:
        return None
    return float(np.max(np.linalg.norm(np.diff(result.path, axis=0), axis=1)))


def _median(values) -> float:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else math.nan


def _run_ompl(out, grid, clear, pairs, settings, record, progress):
    from cfs_planner.benchmark import ompl_peer
    ok, why = ompl_peer.available()
    if not ok:
        out.info['ompl'] = why
        progress.note(f'{out.name}: OMPL not run: {why}')
        return
    for planner, count, budget in (('rrtconnect', settings.rrt_pairs, settings.rrt_budget),
                                   ('bitstar', settings.bitstar_pairs,
                                    settings.bitstar_budget)):
        peer = ompl_peer.OmplPeer(grid, clear, RADIUS, planner, budget)
        times = []
        for i, (s, g) in enumerate(pairs[:count]):
            path, seconds, status = peer.plan(s, g)
            record(i, planner, path, seconds, status=status)
            times.append(seconds)
        if times:
            progress.step(f'{out.name:<16} {planner:<12} median {1e3 * _median(times):.0f} ms '
                          f'x{len(times)}')
