"""
The seed scene's plans counted in OSQP solves: issue 12's machine-independent unit.

One unit is one solve of the 50-waypoint problem of the seed scene, captured from the
planner's own first iteration and solved again from the same start (a fresh warm start,
zero multipliers). The unit is a fixed amount of work, not the planner's current solve: the
problem in its full (soft) form with OSQP's own step size (rho 0.1), as the planner solved
it when the targets were set. The planner's own solve of the same problem (its hard form,
rho 1 since issue 12's sixth round: about a third cheaper) is measured too, and the counts
in it reported beside, so a faster QP shows as a faster plan rather than as a smaller
unit. A replan and a plan through the command line (the scene file read and
every cache cleared, as a new process would find them) are timed in the same run and
divided by it, so the counts hold when the machine's speed does not. The benchmark measures
them in a fresh interpreter (:func:`measure_in_child`), as the command line would run: in the
benchmark's own process, after the maps, a cold plan took twice as long (its heap, not the
planner).
"""
import os
import time
from typing import Dict

from cfs_planner.benchmark import fresh_process
import numpy as np

REPLAN_GOAL = 5.0      # solves
COMMAND_LINE_GOAL = 10.0
# The unit's OSQP step size: OSQP's default, the planner's until issue 12's sixth round.
UNIT_RHO = 0.1


def measure(scene_path: str, repeats: int = 30) -> Dict:
    """Return the solve's time and the replan and command-line plan in solves."""
    from cfs_planner.core import qp
    from cfs_planner.core.cache import clear_caches
    from cfs_planner.core.planner import plan
    from cfs_planner.core.scene_file import load_scene
    scene = load_scene(scene_path)
    captured = []
    real = qp.PathQP.solve

    def capture(self, ref, halfplanes, delta, soft_above=0.0):
        captured.append((self, np.array(ref, copy=True), halfplanes, delta, soft_above,
                         self._weights))
        return real(self, ref, halfplanes, delta, soft_above=soft_above)

    qp.PathQP.solve = capture
    try:
        plan(scene)
    finally:
        qp.PathQP.solve = real
    problem, ref, halfplanes, delta, soft_above, weights = captured[0]
    unit = qp.PathQP(problem.start, problem.goal, problem.n, problem.a, problem.b, problem.c,
                     problem.lower, problem.upper,
                     settings={**problem.settings, 'rho': UNIT_RHO}, soft_form=True)
    unit.set_length_weights(weights)
    one = _solve_time(unit, ref, halfplanes, delta, soft_above, repeats)
    own = _solve_time(problem, ref, halfplanes, delta, soft_above, repeats)
    replans = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        plan(scene)
        replans.append(time.perf_counter() - t0)
    command_line = []
    for _ in range(repeats):
        clear_caches()
        qp.POOL.clear()
        t0 = time.perf_counter()
        plan(load_scene(scene_path))
        command_line.append(time.perf_counter() - t0)
    replan, cli = float(np.median(replans)), float(np.median(command_line))
    return {'scene': os.path.basename(scene_path), 'solve_s': one, 'own_solve_s': own,
            'replan_s': replan, 'command_line_s': cli, 'replan_solves': replan / one,
            'command_line_solves': cli / one, 'replan_own_solves': replan / own,
            'command_line_own_solves': cli / own}


def _solve_time(problem, ref, halfplanes, delta, soft_above, repeats: int) -> float:
    """Return the median time of ``problem``'s solve of this step, each from a new plan's start."""
    problem.solve(ref, halfplanes, delta, soft_above=soft_above)   # set up, not timed
    times = []
    for _ in range(repeats):
        problem.set_ends(problem.start, problem.goal)   # a new plan's warm start, as the first
        t0 = time.perf_counter()
        problem.solve(ref, halfplanes, delta, soft_above=soft_above)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def measure_in_child(scene_path: str, repeats: int = 100, timeout: float = 300.0) -> Dict:
    """
    Run :func:`measure` in a new Python process (imports done before any timing).

    A hundred of each (about half a second): with ten cold plans, a loaded machine moved the
    command line's median from 8.8 to 13.3 solves for the same code.
    """
    units = fresh_process.call('cfs_planner.benchmark.solve_units', 'measure', scene_path,
                               repeats, timeout=timeout)
    units['process'] = 'fresh interpreter'
    return units


def targets(units: Dict) -> list:
    """Issue 12's two seed-scene targets, as the benchmark's target rows."""
    if not units:
        return []
    return [
        {'target': 'seed scene, 50 waypoints: a replan in OSQP solves of that problem',
         'goal': f'<= {REPLAN_GOAL:g}',
         'measured': f'{units["replan_solves"]:.1f} ({1e3 * units["replan_s"]:.2f} ms; one '
                     f'solve {1e3 * units["solve_s"]:.3f} ms; '
                     f'{units["replan_own_solves"]:.1f} of the planner\'s own solve, '
                     f'{1e3 * units["own_solve_s"]:.3f} ms)',
         'met': units['replan_solves'] <= REPLAN_GOAL},
        {'target': 'seed scene, 50 waypoints: a command-line plan (file read, caches cold) in '
                   'solves', 'goal': f'<= {COMMAND_LINE_GOAL:g}',
         'measured': f'{units["command_line_solves"]:.1f} '
                     f'({1e3 * units["command_line_s"]:.2f} ms; '
                     f'{units["command_line_own_solves"]:.1f} of its own solve)',
         'met': units['command_line_solves'] <= COMMAND_LINE_GOAL}]
