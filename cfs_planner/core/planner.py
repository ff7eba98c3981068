"""
The CFS loop: initial path, convex feasible sets, one QP per iteration, exact final check.

:func:`plan` is the one entry point of the planning core (the node, the command line, the
benchmark and the tests all call it). Each iteration builds, from the reference path, one
half-plane per (segment, nearby piece) with both endpoints of the segment constrained to it
(:mod:`cfs_planner.core.feasible_set`), and a trust region that bounds how far every point may
move; pieces out of reach of the trust region cannot be hit and are left out. The QP
(:mod:`cfs_planner.core.qp`) returns the next reference. From a collision-free reference (the
global initialisation, a warm start) every QP solution is free of every piece by
construction; from an infeasible one (the straight line) the points that violate their
half-planes get a penalised slack until they are out; from the straight line the loop
first runs the seed's own point-wise sets (feasible from points out of the pieces) and keeps
their answer when it passes the exact check. The loop stops when the cost stops
decreasing or the points stop moving (and the path passes the exact check), or at the
iteration limit or the time budget. The best iterate that passes the exact shapely check
(:class:`cfs_planner.core.collision.CollisionChecker`) is returned; a path that fails it is never
returned as OK.
"""
from dataclasses import replace
import time
from typing import Optional

from cfs_planner.core import collision, feasible_set, geometry, initialization, obstacle_model
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.feasible_set import point_halfplanes, segment_halfplanes
from cfs_planner.core.obstacle_model import build_obstacle_model
from cfs_planner.core.path_density import densify, drop_collinear
from cfs_planner.core.qp import path_objective, POOL
from cfs_planner.core.result import PlanResult, Status
import numpy as np

# Trust region half-width (per axis, per iteration) in waypoint spacings of the initial path.
TRUST_SPACINGS = 1.5
# The straight initialisation starts far from a solution: a wider trust region.
TRUST_SPACINGS_STRAIGHT = 3.0
# A point that must move farther than the trust region to reach its half-planes gets a wider
# one, up to this many times the normal one (a wider one brings more pieces into reach and
# makes the QP larger; the slack covers what is left).
MAX_TRUST_FACTOR = 2.0
# Iterations of the straight-line attempt made when the global search finds no path.
FALLBACK_ITERATIONS = 30
# A point whose reference misses a half-plane by more than this many waypoint spacings gets
# a slack (an infeasible start); smaller misses are corrected exactly.
SOFT_SPACINGS = 0.1
# Points "stop moving" below this fraction of the scene size per iteration.
MOVE_TOLERANCE = 1e-7
# Relative slack of the reach test beyond the trust region (QP tolerance).
REACH_SLACK = 1e-6
# A warm start is dropped for the global search when the search is shorter by more than this
# fraction (a new, shorter homotopy class, e.g. after an obstacle was removed).
WARM_START_SLACK = 1e-3


def clear_caches():
    """
    Forget everything cached per obstacle set, so the next plan is a first plan.

    Convex pieces, shrunk polygons, the search's free space and visibility graph, the
    obstacles' remembered WKB keys. The pooled QP problems stay: they depend only on the
    waypoint count and the weights.
    """
    for module in (geometry, obstacle_model, collision, initialization, feasible_set):
        module.clear_caches()


def path_length(path: np.ndarray) -> float:
    """Sum of segment lengths of an (M, 2) path."""
    path = np.asarray(path, dtype=float)
    if path.shape[0] < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def _failure(status: Status, reason: str, t0: float, **extra) -> PlanResult:
    return PlanResult(status=status, reason=reason, time_s=time.perf_counter() - t0, **extra)


def trim_warm_start(previous, start, goal, goal_tolerance: float = 1e-6) -> Optional[np.ndarray]:
    """
    Cut a previous path to start at ``start``: drop what lies behind its closest point.

    Returns ``[start, remaining points..., goal]`` or None when ``previous`` is unusable
    (not an (M, 2) finite array with M >= 2, or not ending at ``goal``).
    """
    try:
        w = np.asarray(previous, dtype=float)
    except (TypeError, ValueError):
        return None
    if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 2 or not np.all(np.isfinite(w)):
        return None
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if np.linalg.norm(w[-1] - goal) > goal_tolerance * (1.0 + np.abs(goal).max()):
        return None
    a, b = w[:-1], w[1:]
    d = b - a
    dd = np.einsum('kd,kd->k', d, d)
    t = np.clip(np.einsum('kd,kd->k', start - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    closest = a + t[:, None] * d
    j = int(np.argmin(np.einsum('kd,kd->k', closest - start, closest - start)))
    rest = w[j + 1:]
    out = np.vstack([start[None, :], rest])
    out[-1] = goal
    # Drop points that coincide with their predecessor (e.g. the start itself).
    keep = np.concatenate([[True], np.any(np.diff(out, axis=0) != 0.0, axis=1)])
    keep[-1] = True
    out = out[keep]
    if out.shape[0] < 2:
        out = np.vstack([start, goal])
    return out


class Planner:
    """
    Plans with one configuration; :meth:`plan` may be called for many scenes.

    ``qp_settings`` are passed to OSQP (tests, experiments).
    """

    def __init__(self, config: Optional[PlannerConfig] = None, qp_settings=None):
        self.config = (config if config is not None else PlannerConfig()).validate()
        self.qp_settings = qp_settings

    # -- initialisation -------------------------------------------------------------------

    def _initial_path(self, scene, model, checker, warm_start):
        """Return ``(path, how)``; ``path`` is None when no path exists."""
        config = self.config
        n = config.num_waypoints
        if warm_start is not None:
            # A dense previous path (path_resolution) is its corners again, in the same place.
            trimmed = trim_warm_start(drop_collinear(warm_start), scene.start, scene.goal)
            if trimmed is not None and checker.path_is_free(trimmed):
                # Exactly n points when dropping the flattest corners keeps it free, else
                # as few more as the obstacles allow (still free).
                path = initialization.resample_keep_corners(
                    initialization.reduce_corners(trimmed, n, checker), n)
                if config.initialization == 'straight':
                    return path, 'warm start'
                # A removed or moved obstacle may have opened a shorter way that the old
                # plan's homotopy class cannot reach; the (cached, cheap) global search
                # tells, and the warm start is kept only when it is as short.
                searched = initialization.global_init(scene, n, config, checker=checker)
                if (searched is None or path_length(searched)
                        >= path_length(path) * (1.0 - WARM_START_SLACK)):
                    return path, 'warm start'
                return searched, 'global search'
        if config.initialization == 'straight':
            return initialization.straight_init(scene, n, config, model=model), 'straight line'
        path = initialization.global_init(scene, n, config, checker=checker)
        return path, 'global search'

    # -- the loop -----------------------------------------------------------------------

    def plan(self, scene, warm_start=None) -> PlanResult:
        """Plan a collision-free path for ``scene`` (see :func:`plan`)."""
        t0 = time.perf_counter()
        config = self.config
        deadline = None if config.time_budget is None else t0 + float(config.time_budget)
        start = np.asarray(scene.start, dtype=float)
        goal = np.asarray(scene.goal, dtype=float)
        checker = CollisionChecker(scene)
        problem = checker.point_collision(start)
        if problem is not None:
            return _failure(Status.START_IN_COLLISION, f'The start is not free: {problem}.', t0)
        problem = checker.point_collision(goal)
        if problem is not None:
            return _failure(Status.GOAL_IN_COLLISION, f'The goal is not free: {problem}.', t0)
        model = build_obstacle_model(scene, config)
        init, how = self._initial_path(scene, model, checker, warm_start)
        if init is None and initialization.provably_disconnected(scene):
            return _failure(Status.NO_PATH, 'No collision-free path joins the start and the '
                            'goal: they lie in different free regions (obstacles grown by '
                            'the robot radius cut them apart).', t0)
        if init is None:
            # The search keeps a little more than the radius from obstacles: a start or
            # goal wedged in a corner, or a gap just wider than the robot, can defeat it.
            # The straight initialisation may still get through; if not, there is no path.
            result = self._run(scene, model, checker, deadline, t0, how='straight line',
                               init=initialization.straight_init(
                                   scene, config.num_waypoints, config, model=model),
                               max_iterations=min(config.max_iterations,
                                                  FALLBACK_ITERATIONS))
            if result.ok:
                result.reason += (' The global search found no path with its extra '
                                  'clearance; the straight initialisation did.')
                return result
            margin = initialization.search_margin(config)
            return _failure(Status.NO_PATH, 'No collision-free path joins the start and the '
                            'goal: they lie in different free regions (the global search '
                            f'keeps the robot radius plus {margin:g} from every obstacle, '
                            'and the straight initialisation found none either).', t0)
        return self._run(scene, model, checker, deadline, t0, how, init)

    def _run(self, scene, model, checker, deadline, t0, how, init, max_iterations=None):
        init = np.asarray(init, dtype=float).copy()
        init[0] = scene.start
        init[-1] = scene.goal
        loop = _Loop(scene, self.config, model, checker, init, how, deadline, self.qp_settings)
        if max_iterations is not None:
            loop.max_iterations = max_iterations
        result = loop.run()
        if result.ok and self.config.path_resolution:   # after the loop: not in the QP
            result.path = densify(result.path, self.config.path_resolution)
        result.time_s = time.perf_counter() - t0
        return result


class _Loop:
    """One run of the CFS iteration (state kept together for readability)."""

    def __init__(self, scene, config, model, checker, init, how, deadline, qp_settings):
        self.scene = scene
        self.config = config
        self.model = model
        self.checker = checker
        self.init = init
        self.how = how
        self.deadline = deadline
        r = float(scene.robot_radius)
        self.radius = r
        self.inflation = r + float(config.safety_margin)
        b = scene.bounds
        self.lower = np.array([b.min_x, b.min_y]) + self.inflation
        self.upper = np.array([b.max_x, b.max_y]) - self.inflation
        # A start or goal closer than the margin to the bounds: let the points use that room.
        self.lower = np.minimum(self.lower, np.minimum(init[0], init[-1]))
        self.upper = np.maximum(self.upper, np.maximum(init[0], init[-1]))
        self.box = (self.lower, self.upper)
        self.scale = max(b.max_x - b.min_x, b.max_y - b.min_y)
        n = init.shape[0] - 2
        self.n = n
        spacing = max(path_length(init) / (n + 1), 1e-3 * self.scale)
        factor = TRUST_SPACINGS_STRAIGHT if how == 'straight line' else TRUST_SPACINGS
        self.delta = factor * spacing
        self.qp_settings = qp_settings
        self.max_iterations = config.max_iterations
        # Points that miss their half-planes by less than this stay hard (a slack would
        # keep them a slack's width short of the half-plane for ever).
        self.soft_above = max(0.5 * float(config.safety_margin), SOFT_SPACINGS * spacing)
        # Half-planes missed by less than this are not re-aimed (QP tolerance).
        self.violated_above = 0.5 * float(config.safety_margin)
        # From the straight line, the seed's point-wise sets first (always feasible from
        # points out of the pieces: a monotone descent to a path of free points); then
        # the segment sets from there, which only have to fix the corners it cuts.
        self.pointwise = how == 'straight line'

    def _reach(self, lo, hi, ref):
        """Per segment: how far the next segment may be from the reference segment."""
        move = np.maximum(np.abs(lo - ref[1:-1]), np.abs(hi - ref[1:-1]))
        radius = np.sqrt(np.sum(move * move, axis=1))
        radius = np.concatenate([[0.0], radius, [0.0]])
        reach = np.maximum(radius[:-1], radius[1:])
        return reach * (1.0 + REACH_SLACK) + REACH_SLACK * self.scale

    def _relax_ends(self, hp, ref):
        """
        Relax the half-planes of the first and last segment to what the start/goal allow.

        A start (or goal) closer than the safety margin to a piece cannot satisfy the full
        offset; its neighbour then only has to be as far along the normal as the fixed
        end itself (never closer than the radius): both ends on the safe side keep the
        segment free, and the QP stays feasible in a narrow corner.
        """
        if not len(hp):
            return hp
        last = ref.shape[0] - 2
        ends = (hp.segment == 0) | (hp.segment == last)
        if not ends.any():
            return hp
        fixed = np.where(hp.segment == 0, 0, ref.shape[0] - 1)
        along = np.einsum('kd,kd->k', hp.normal, ref[fixed])
        margin = self.inflation - self.radius
        relax = ends & (along < hp.offset) & (along >= hp.offset - margin)
        if not relax.any():
            return hp
        offset = np.where(relax, along, hp.offset)
        return replace(hp, offset=offset)

    def _halfplanes(self, qp, ref, delta):
        """Half-planes of ``ref`` for a trust region ``delta`` (per point), sound reach."""
        if self.pointwise:
            lo, hi = qp.move_limits(ref[1:-1], delta)
            move = np.maximum(np.abs(lo - ref[1:-1]), np.abs(hi - ref[1:-1]))
            reach = np.sqrt(np.sum(move * move, axis=1)) * (1.0 + REACH_SLACK) \
                + REACH_SLACK * self.scale
            return point_halfplanes(ref, self.model, self.inflation, reach, self.box,
                                    self.violated_above), delta
        lo, hi = qp.move_limits(ref[1:-1], delta)
        hp = self._relax_ends(segment_halfplanes(ref, self.model, self.inflation,
                                                 self._reach(lo, hi, ref), self.box,
                                                 self.violated_above), ref)
        viol = hp.violation(ref) if len(hp) else np.zeros(0)
        if np.any(viol > 0):
            # Points that must move farther than the trust region to satisfy their
            # half-planes get a wider one, and the half-planes are rebuilt for that reach.
            need = np.zeros(self.n + 2)
            np.maximum.at(need, hp.segment, viol)
            np.maximum.at(need, hp.segment + 1, viol)
            need = np.minimum(1.2 * need[1:-1], MAX_TRUST_FACTOR * delta)
            if np.any(need > delta):
                delta = np.maximum(delta, need)
                lo, hi = qp.move_limits(ref[1:-1], delta)
                hp = self._relax_ends(segment_halfplanes(
                    ref, self.model, self.inflation, self._reach(lo, hi, ref), self.box,
                    self.violated_above), ref)
        return hp, delta

    def run(self) -> PlanResult:
        """Iterate to a result (a pooled QP is taken for the run and given back)."""
        config = self.config
        qp = POOL.acquire(self.init[0], self.init[-1], self.n, config.weight_length,
                          config.weight_reference, config.weight_smoothness, self.lower,
                          self.upper, settings=self.qp_settings)
        try:
            return self._iterate(qp)
        finally:
            POOL.release(qp, settings=self.qp_settings)

    def _iterate(self, qp) -> PlanResult:
        config = self.config
        a, c = config.weight_length, config.weight_smoothness
        start, goal = self.init[0], self.init[-1]
        n = self.n
        ref = self.init.copy()
        costs = []
        candidates = [(path_objective(ref, ref, a, 0.0, c), 0, ref)]  # (cost, iteration, path)
        base = np.full(n, self.delta)
        prev_cost = candidates[0][0]
        iterations = 0
        while True:
            if iterations >= self.max_iterations:
                return self._finish(candidates, iterations, costs,
                                    f'the iteration limit ({self.max_iterations}) was reached')
            if self.deadline is not None and time.perf_counter() > self.deadline:
                return self._finish(candidates, iterations, costs,
                                    f'the time budget ({config.time_budget:g} s) ran out')
            hp, delta = self._halfplanes(qp, ref, base)
            sol = qp.solve(ref[1:-1], hp, delta, soft_above=self.soft_above)
            if not sol.usable and sol.status.startswith('primal infeasible'):
                # Hard half-planes that conflict (small misses kept exact, a piece's
                # normal pointing out of the bounds): soften every miss from now on
                # (detecting infeasibility costs OSQP many iterations, so do not try
                # again), and this time every point, so only the boxes are hard and the
                # problem is feasible whatever the half-planes.
                self.soft_above = 0.0
                sol = qp.solve(ref[1:-1], hp, delta, soft_above=-np.inf)
            iterations += 1
            if not sol.usable or not np.all(np.isfinite(sol.x)):
                return PlanResult(
                    status=Status.SOLVER_FAILED, iterations=iterations, costs=costs,
                    reason=f'The QP solver failed at iteration {iterations} '
                           f'(OSQP status: {sol.status}).', initial_path=self.init)
            new = np.vstack([start[None, :], sol.x, goal[None, :]])
            cost = path_objective(new, new, a, 0.0, c)
            costs.append(cost)
            moved = float(np.max(np.abs(new - ref)))
            ref = new
            candidates.append((cost, iterations, ref))
            flat = abs(prev_cost - cost) <= config.tolerance * abs(prev_cost)
            still = moved <= MOVE_TOLERANCE * self.scale
            if (flat or still) and self.pointwise:
                # The seed's answer: kept when its segments pass the exact check too
                # (the pieces over-approximate the obstacles), else the segment sets
                # take it from here.
                if self.checker.path_is_free(ref):
                    why = ('the cost stopped decreasing' if flat
                           else 'the points stopped moving')
                    return self._ok(ref, iterations, iterations, costs,
                                    why + ' (point-wise sets, as in the seed)',
                                    converged=True)
                self.pointwise = False
                prev_cost = cost
                continue
            if (flat or still) and self.checker.path_is_free(ref):
                why = 'the cost stopped decreasing' if flat else 'the points stopped moving'
                return self._ok(ref, iterations, iterations, costs, why, converged=True)
            prev_cost = cost

    def _ok(self, path, it, iterations, costs, why, converged) -> PlanResult:
        reason = f'Planned from the {self.how} in {iterations} iterations: {why}.'
        if it != iterations:
            reason += f' Returned iteration {it}, the best collision-free one.'
        return PlanResult(status=Status.OK, path=path.copy(), length=path_length(path),
                          iterations=iterations, costs=costs, reason=reason,
                          converged=converged, initial_path=self.init)

    def _finish(self, candidates, iterations, costs, why) -> PlanResult:
        """Return the best iterate that passes the exact check, after a limit stopped the loop."""
        first_problem = None
        last = candidates[-1]
        order = [last] + sorted(candidates[:-1], key=lambda e: (e[0], -e[1]))
        for cost, it, path in order:
            problem = self.checker.first_collision(path)
            if problem is None:
                return self._ok(path, it, iterations, costs, why, converged=False)
            if first_problem is None:
                first_problem = problem
        reason = (f'No collision-free path after {iterations} iterations from the '
                  f'{self.how}: {why}; the last iterate fails the exact check: '
                  f'{first_problem}.')
        return PlanResult(status=Status.NOT_CONVERGED, iterations=iterations, costs=costs,
                          reason=reason, converged=False, initial_path=self.init)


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
