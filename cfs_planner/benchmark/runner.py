"""
Run every method on every scene, judge every path with the same exact check, record it all.

A record is one run of one method on one scene. The first run of a method on a scene is its
cold run (nothing of that scene cached); fast methods then repeat, and the repeats are the
"after a warm-up" samples of the timing columns. Slow baselines run once per scene, under a
per-run time cap, and say so in the table.
"""
from dataclasses import dataclass, field
import gc
import math
import sys
import time
from typing import Callable, Dict, List, Optional, Sequence

from cfs_planner.benchmark.baselines import Method, MethodResult
from cfs_planner.benchmark.exact_vg import ExactVisibility
from cfs_planner.benchmark.scenes import BenchScene
from cfs_planner.benchmark.seed_cvxpy import SeedCvxpy
from cfs_planner.benchmark.slsqp import Slsqp
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
import numpy as np

DEFAULT = 'cfs_default'
SEED_CONFIG = 'cfs_seed'


class PlannerMethod(Method):
    """This project's planner, :func:`cfs_planner.core.planner.plan`, with one configuration."""

    def __init__(self, name: str, label: str, config: PlannerConfig,
                 time_cap: Optional[float] = None):
        self.name = name
        self.label = label
        self.config = config.validate()
        self.time_cap = time_cap     # passed to the planner as its own time_budget

    def availability(self):
        """Report an import problem of the planner, if there is one."""
        try:
            from cfs_planner.core import planner  # noqa: F401
        except Exception as exc:  # noqa: BLE001
            return False, f'cfs_planner.core.planner does not import ({type(exc).__name__}: {exc})'
        return True, ''

    def run(self, scene) -> MethodResult:
        """Plan with :func:`cfs_planner.core.planner.plan`."""
        from cfs_planner.core.planner import plan
        result = plan(scene, self.config)
        timed_out = bool(self.time_cap and 'time budget' in (result.reason or ''))
        return MethodResult(claimed=result.ok, path=result.path if result.ok else None,
                            status=str(result.status), iterations=int(result.iterations),
                            timed_out=timed_out,
                            extra={'reason': result.reason, 'converged': bool(result.converged)})


@dataclass
class Settings:
    """How hard to measure: repeats, caps and which sizes the scaling plots cover."""

    repeats: int = 5                 # timed repeats of fast methods after the cold run
    slow_repeats: int = 1            # runs of the capped baselines per scene
    slow_after: float = 0.5          # a method whose cold run took longer stops repeating
    cvxpy_cap: float = 6.0
    slsqp_cap: float = 4.0
    seed_budget: float = 2.0         # time_budget of the seed-faithful CFS configuration
    slsqp_iterations: int = 100
    exact_max_vertices: int = 1500
    waypoints: Sequence[int] = (25, 50, 100, 200, 400)
    obstacle_counts: Sequence[int] = (5, 10, 25, 50, 100, 200)
    scaling_repeats: int = 3


FULL = Settings()
QUICK = Settings(repeats=2, cvxpy_cap=2.0, slsqp_cap=1.5, seed_budget=1.0,
                 slsqp_iterations=50, exact_max_vertices=400, waypoints=(25, 100),
                 obstacle_counts=(5, 50), scaling_repeats=1)


def make_methods(settings: Settings, num_waypoints: int = 50) -> List[Method]:
    """Return the methods under test, in table order; the project's default first."""
    base = PlannerConfig(num_waypoints=num_waypoints)
    seed_cfg = PlannerConfig(num_waypoints=num_waypoints, obstacle_model='circle',
                             initialization='straight', objective='squared')
    cvx = SeedCvxpy(seed_cfg, time_cap=settings.cvxpy_cap)
    seed_capped = PlannerConfig(num_waypoints=num_waypoints, obstacle_model='circle',
                                initialization='straight', objective='squared',
                                time_budget=settings.seed_budget)
    cvx.repeats = settings.slow_repeats
    sl = Slsqp(num_waypoints=num_waypoints, max_iterations=settings.slsqp_iterations,
               time_cap=settings.slsqp_cap)
    sl.repeats = settings.slow_repeats
    ex = ExactVisibility(max_vertices=settings.exact_max_vertices)
    return [PlannerMethod(DEFAULT, 'CFS default (polygon, global)', base),
            PlannerMethod(SEED_CONFIG, 'CFS seed-faithful (circle, straight)', seed_capped,
                          time_cap=settings.seed_budget),
            cvx, sl, ex]


def path_length(path) -> float:
    """Length of a polyline (M, 2)."""
    path = np.asarray(path, dtype=float)
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0


@dataclass
class Progress:
    """One line per step on stderr: step count, elapsed time, an ETA and what just ran."""

    total: int
    stream: object = field(default_factory=lambda: sys.stderr)
    done: int = 0
    t0: float = field(default_factory=time.perf_counter)
    quiet: bool = False

    def step(self, text: str, weight: int = 1):
        """Report one finished step."""
        self.done += weight
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t0
        left = max(self.total - self.done, 0)
        eta = elapsed / self.done * left if self.done else float('nan')
        print(f'[{self.done:4d}/{self.total}] {_clock(elapsed)} elapsed, ETA {_clock(eta)}  '
              f'{text}', file=self.stream, flush=True)

    def note(self, text: str):
        """Print a line that is not a step."""
        if not self.quiet:
            print(f'           {text}', file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '--:--'
    seconds = int(round(seconds))
    return f'{seconds // 60}:{seconds % 60:02d}'


def _clear_planner_caches():
    """Forget what the core caches per obstacle set, so every method starts cold."""
    from cfs_planner.core.planner import clear_caches
    clear_caches()


def timed_run(method: Method, scene) -> (MethodResult, float):
    """One run, wall-clock timed; an exception inside a method becomes a failed result."""
    t0 = time.perf_counter()
    try:
        result = method.run(scene)
    except Exception as exc:  # noqa: BLE001 - a crash of a method is a recorded failure
        result = MethodResult(False, None, f'error: {type(exc).__name__}: {exc}')
    return result, time.perf_counter() - t0


def judge(bench: BenchScene, checker: CollisionChecker, result: MethodResult) -> Dict:
    """Judge a method's path with the exact segment check, the same for every method."""
    collision = None
    length = None
    if result.path is not None:
        collision = checker.first_collision(result.path)
        length = path_length(result.path)
    if bench.feasible:
        success = bool(result.claimed and result.path is not None and collision is None)
    else:
        success = not result.claimed
    return {'claimed': bool(result.claimed), 'collision': collision,
            'collision_free': (collision is None) if result.path is not None else None,
            'length': length, 'success': success}


def run_scene_method(bench: BenchScene, method: Method, settings: Settings,
                     checker: CollisionChecker) -> List[Dict]:
    """Run one method on one scene: the cold run plus the repeats, each judged."""
    slow = method.repeats is not None
    runs = method.repeats if slow else 1 + settings.repeats
    records = []
    # Collect now and keep the records out of later collections (no GC pause in a timing).
    gc.collect()
    gc.freeze()
    for i in range(runs):
        if slow or i == 0:     # the cold run: nothing cached from the judge or a scene before
            _clear_planner_caches()
        result, elapsed = timed_run(method, bench.scene)
        verdict = judge(bench, checker, result)
        extra = {k: v for k, v in result.extra.items() if i == 0 or k != 'final_iterate'}
        records.append({
            'scene': bench.name, 'kind': bench.kind, 'feasible': bench.feasible,
            'robot_radius': bench.scene.robot_radius, 'obstacles': len(bench.scene.obstacles),
            'method': method.name, 'run': i, 'cold': i == 0, 'time_s': elapsed,
            'status': result.status, 'iterations': result.iterations,
            'timed_out': bool(result.timed_out), 'extra': extra,
            'path': None if result.path is None else np.round(result.path, 6).tolist(),
            **verdict})
        if i == 0 and elapsed > settings.slow_after and not slow:
            break
    return records


def warm_up(methods: Sequence[Method], scene, progress: Optional[Progress] = None):
    """Run each method once on a small scene: imports, JIT compilation, solver set-up."""
    for m in methods:
        _, elapsed = timed_run(m, scene)
        if progress:
            progress.note(f'warm-up {m.name}: {elapsed:.2f} s')


def reference_lengths(suite: Sequence[BenchScene], records: List[Dict]) -> Dict[str, Dict]:
    """
    Return the optimum per scene: the exact visibility graph, else the core's own one.

    Also cross-checks the two where both exist (``check`` holds both lengths).
    """
    from cfs_planner.core.search.astar import shortest_polyline
    exact = {}
    for r in records:
        if r['method'] == 'exact_vg' and r['success'] and r['feasible'] and r['length']:
            exact.setdefault(r['scene'], r['length'])
    out = {}
    for bench in suite:
        if not bench.feasible:
            continue
        core = None
        try:
            poly = shortest_polyline(bench.scene, PlannerConfig(), margin=0.0)
            core = path_length(poly) if poly is not None else None
        except Exception as exc:  # noqa: BLE001 - recorded as a disagreement
            core = f'error: {type(exc).__name__}: {exc}'
        ref = exact.get(bench.name)
        entry = {'exact_vg': ref, 'core_visibility_graph': core,
                 'source': 'exact_vg' if ref else 'core_visibility_graph'}
        if ref is None and isinstance(core, float):
            entry['length'] = core
        else:
            entry['length'] = ref
        if ref and isinstance(core, float):
            entry['relative_difference'] = (core - ref) / ref
        out[bench.name] = entry
    return out


def run_suite(suite: Sequence[BenchScene], methods: Sequence[Method], settings: Settings,
              progress: Progress) -> List[Dict]:
    """Every available method on every scene."""
    records = []
    for bench in suite:
        checker = CollisionChecker(bench.scene)
        for m in methods:
            recs = run_scene_method(bench, m, settings, checker)
            records.extend(recs)
            first = recs[0]
            verdict = ('ok' if first['success'] else 'FAIL') + (
                '' if first['collision'] is None else ' (collides)')
            times = [r['time_s'] for r in recs]
            progress.step(f'{bench.name:<18} {m.name:<12} {verdict:<16} '
                          f'{1e3 * float(np.median(times)):9.1f} ms x{len(recs)} '
                          f'{first["status"][:40]}')
    return records


def run_scaling(methods: Sequence[Method], settings: Settings, progress: Progress,
                waypoint_scene, obstacle_scene: Callable[[int], object],
                make: Callable[[int], List[Method]]) -> Dict[str, List[Dict]]:
    """
    Time against waypoints (25..400) and against obstacles (5..200).

    A method that hits its cap (or fails to finish) at one size is not run at larger sizes.
    """
    out = {'waypoints': [], 'obstacles': []}
    stopped = set()
    for n in settings.waypoints:
        for m in make(n):
            if m.name == 'exact_vg':
                continue
            if m.name in stopped:
                progress.step(f'scaling waypoints={n:<4} {m.name:<12} not run: capped at a '
                              f'smaller size')
                continue
            out['waypoints'].append(_scaling_point(m, waypoint_scene, settings, n, 'waypoints',
                                                   stopped, progress))
    stopped = set()
    for count in settings.obstacle_counts:
        scene = obstacle_scene(count)
        for m in methods:
            if m.name in stopped:
                progress.step(f'scaling obstacles={count:<4} {m.name:<12} not run: capped at '
                              f'a smaller size')
                continue
            out['obstacles'].append(_scaling_point(m, scene, settings, count, 'obstacles',
                                                   stopped, progress))
    return out


def _scaling_point(m, scene, settings, size, axis, stopped, progress) -> Dict:
    checker = CollisionChecker(scene)
    runs = 1 if m.repeats is not None else 1 + settings.scaling_repeats
    times = []
    result = None
    for i in range(runs):
        if m.repeats is not None or i == 0:
            _clear_planner_caches()
        result, elapsed = timed_run(m, scene)
        times.append(elapsed)
        if i == 0 and elapsed > settings.slow_after:
            break
    collision = checker.first_collision(result.path) if result.path is not None else None
    if result.timed_out or (m.time_cap and times[0] >= m.time_cap):
        stopped.add(m.name)
    warm = times[1:] or times
    point = {'method': m.name, axis: size, 'cold_s': times[0],
             'median_s': float(np.median(warm)), 'runs': len(times), 'status': result.status,
             'claimed': bool(result.claimed), 'collision_free': (
                 collision is None if result.path is not None else None),
             'timed_out': bool(result.timed_out), 'iterations': result.iterations}
    progress.step(f'scaling {axis}={size:<4} {m.name:<12} {1e3 * point["median_s"]:9.1f} ms '
                  f'{result.status[:40]}')
    return point
