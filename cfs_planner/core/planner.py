"""
The CFS loop: initial path, convex feasible sets, one QP per iteration, exact final check.

:func:`plan` is the one entry point of the planning core (the node, the command line, the
benchmark and the tests all call it); this module picks the initial path and the status,
and :class:`cfs_planner.core.cfs_loop.CfsLoop` runs the iteration. Each iteration builds,
from the reference path, one half-plane per (segment, nearby piece) with both endpoints of
the segment constrained to it (:mod:`cfs_planner.core.feasible_set`), and a trust region
that bounds how far every point may move; pieces out of reach of the trust region cannot be
hit and are left out. Each QP weights the segments' squared lengths by the reference's mean
spacing over their own length (``objective='length'``, iteratively reweighted least
squares), so the loop shortens the path rather than evening out its spacing; ``'squared'``
keeps the seed's unweighted sum. The QP (:mod:`cfs_planner.core.qp`) returns the next
reference. From a collision-free reference (the global initialisation, a warm start) every
QP solution is free of every piece by construction; from an infeasible one (the straight
line) the points that violate their half-planes get a penalised slack until they are out;
from the straight line the loop first runs the seed's own point-wise sets (feasible from
points out of the pieces) and keeps their answer when it passes the exact check. The loop
stops when the cost stops decreasing or the points stop moving (and the path passes the
exact check), or at the iteration limit or the time budget; the first step from the
search's path is judged at ten times the tolerance (it mostly takes back the search's own
extra clearance). The best iterate that passes the exact shapely check
(:class:`cfs_planner.core.collision.CollisionChecker`) is returned; a path that fails it is
never returned as OK. A free straight line (radius plus safety margin from every obstacle)
is the plan at once, without the loop: it is what the first QP would return
(:meth:`Planner._straight_line`).
"""
import math
import time
from typing import Optional

from cfs_planner.core.cache import clear_caches  # noqa: F401 (part of the core's entry API)
from cfs_planner.core.cfs_loop import CfsLoop
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.init.global_path import global_init
from cfs_planner.core.init.straight import evenly_spaced, straight_init
from cfs_planner.core.obstacles.model import build_obstacle_model, plan_starts
from cfs_planner.core.path_density import dense_line, densify
from cfs_planner.core.result import PlanResult, Status
from cfs_planner.core.search.disconnection import provably_disconnected
from cfs_planner.core.search.margins import search_margin
from cfs_planner.core.warm_start import warm_start_path
import numpy as np

# Iterations of the straight-line attempt made when the global search finds no path.
FALLBACK_ITERATIONS = 30
# The configuration of a plan given none: one object for all (it is frozen; making and
# checking a new one for every plan cost a plan without a config 5 of Planner's 8 us).
DEFAULT_CONFIG = PlannerConfig()


def _failure(status: Status, reason: str, t0: float, **extra) -> PlanResult:
    return PlanResult(status=status, reason=reason, time_s=time.perf_counter() - t0, **extra)


class Planner:
    """
    Plans with one configuration; :meth:`plan` may be called for many scenes.

    ``qp_settings`` are passed to OSQP (tests, experiments).
    """

    def __init__(self, config: Optional[PlannerConfig] = None, qp_settings=None):
        self.config = (config if config is not None else DEFAULT_CONFIG).validate()
        self.qp_settings = qp_settings

    # -- initialisation -------------------------------------------------------------------

    def _initial_path(self, scene, model, checker, warm_start):
        """Return ``(path, how)``; ``path`` is None when no path exists."""
        config = self.config
        n = config.num_waypoints
        if warm_start is not None:
            kept = warm_start_path(scene, config, checker, warm_start)
            if kept is not None:
                return kept
        if config.initialization == 'straight':
            return straight_init(scene, n, config, model=model), 'straight line'
        return global_init(scene, n, config, checker=checker), 'global search'

    # -- the loop -----------------------------------------------------------------------

    def plan(self, scene, warm_start=None) -> PlanResult:
        """Plan a collision-free path for ``scene`` (see :func:`plan`)."""
        t0 = time.perf_counter()
        config = self.config
        checker = CollisionChecker(scene)
        line = self._straight_line(scene, checker, t0)
        if line is not None:
            return line
        deadline = None if config.time_budget is None else t0 + float(config.time_budget)
        start = np.asarray(scene.start, dtype=float)
        goal = np.asarray(scene.goal, dtype=float)
        problem, goal_problem = checker.points_collision((start, goal))
        if problem is not None:
            return _failure(Status.START_IN_COLLISION, f'The start is not free: {problem}.', t0)
        if goal_problem is not None:
            return _failure(Status.GOAL_IN_COLLISION,
                            f'The goal is not free: {goal_problem}.', t0)
        model = build_obstacle_model(scene, config)
        plan_starts(model)
        init, how = self._initial_path(scene, model, checker, warm_start)
        if init is None and provably_disconnected(scene):
            return _failure(Status.NO_PATH, 'No collision-free path joins the start and the '
                            'goal: they lie in different free regions (obstacles grown by '
                            'the robot radius cut them apart).', t0)
        if init is None:
            # The search keeps a little more than the radius from obstacles: a start or
            # goal wedged in a corner, or a gap just wider than the robot, can defeat it.
            # The straight initialisation may still get through; if not, there is no path.
            result = self._run(scene, model, checker, deadline, t0, how='straight line',
                               init=straight_init(
                                   scene, config.num_waypoints, config, model=model),
                               max_iterations=min(config.max_iterations,
                                                  FALLBACK_ITERATIONS))
            if result.ok:
                result.reason += (' The global search found no path with its extra '
                                  'clearance; the straight initialisation did.')
                return result
            margin = search_margin(config)
            return _failure(Status.NO_PATH, 'No collision-free path joins the start and the '
                            'goal: they lie in different free regions (the global search '
                            f'keeps the robot radius plus {margin:g} from every obstacle, '
                            'and the straight initialisation found none either).', t0)
        return self._run(scene, model, checker, deadline, t0, how, init)

    def _straight_line(self, scene, checker, t0) -> Optional[PlanResult]:
        """
        Return the straight line as the plan when it is the CFS's answer, else None.

        A straight line with evenly spaced points is where the QP's objective is least
        (every segment as long as the others, no turn, no step from the reference); when
        it keeps the robot radius plus the safety margin from every obstacle, it also meets
        every half-plane built from it, so the first QP would return it and the loop would
        stop there. It is also the shortest path. The one exact test of the whole segment
        covers every piece of it. Only for the exact pieces and the global initialisation:
        the seed's circles and straight start are kept as the seed has them. The output at
        ``path_resolution`` is the densified line in closed form (:func:`dense_line`: the
        waypoints bit for bit, the points between within rounding), and the length is the
        distance from start to goal.
        """
        config = self.config
        if config.obstacle_model != 'polygon' or config.initialization != 'global':
            return None
        x0, y0 = float(scene.start[0]), float(scene.start[1])
        x1, y1 = float(scene.goal[0]), float(scene.goal[1])
        if not math.isfinite(x0 + y0 + x1 + y1) or (x0 == x1 and y0 == y1):
            return None
        lo_x, lo_y, hi_x, hi_y = checker.inner
        if not (lo_x <= x0 <= hi_x and lo_y <= y0 <= hi_y
                and lo_x <= x1 <= hi_x and lo_y <= y1 <= hi_y):
            return None
        if not checker.segment_clear((x0, y0), (x1, y1), extra=float(config.safety_margin)):
            return None
        spacing = config.path_resolution
        line = dense_line((x0, y0), (x1, y1), config.num_waypoints, spacing) \
            if spacing else None
        if line is not None:
            path, pieces = line
            waypoints = path[::pieces].copy()
        else:
            waypoints = evenly_spaced((x0, y0), (x1, y1), config.num_waypoints)
            path = densify(waypoints, spacing) if spacing else waypoints.copy()
        return PlanResult(
            status=Status.OK, path=path, length=math.hypot(x1 - x0, y1 - y0), iterations=0,
            reason='Planned as the straight line: it keeps the robot radius plus the '
                   'safety margin from every obstacle, so it is the shortest path and the '
                   'optimum of the first QP; no iteration was needed.',
            converged=True, initial_path=waypoints, time_s=time.perf_counter() - t0)

    def _finished(self, result: PlanResult, t0: float) -> PlanResult:
        """Densify an OK result's path to ``path_resolution`` (after the loop) and time it."""
        if result.ok and self.config.path_resolution:   # after the loop: not in the QP
            result.path = densify(result.path, self.config.path_resolution)
        result.time_s = time.perf_counter() - t0
        return result

    def _run(self, scene, model, checker, deadline, t0, how, init, max_iterations=None):
        init = np.asarray(init, dtype=float).copy()
        init[0] = scene.start
        init[-1] = scene.goal
        loop = CfsLoop(scene, self.config, model, checker, init, how, deadline, self.qp_settings)
        if max_iterations is not None:
            loop.max_iterations = max_iterations
        return self._finished(loop.run(), t0)


def plan(scene, config: Optional[PlannerConfig] = None, warm_start=None) -> PlanResult:
    """
    Plan a collision-free path from ``scene.start`` to ``scene.goal``.

    ``config`` defaults to :class:`PlannerConfig` (validated; a bad field raises ValueError).
    ``warm_start`` is a previous path (M, 2): when it still ends at the goal and its part
    after the point closest to the new start is collision-free, it replaces the configured
    initialisation. Returns a :class:`PlanResult`; only an OK result carries a path, and
    that path has passed the exact collision check.
    """
    return Planner(config).plan(scene, warm_start=warm_start)
