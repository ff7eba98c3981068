"""
One run of the CFS iteration: half-planes from the reference, one QP, the stop rule.

:class:`CfsLoop` starts from an initial path (the search's, a warm start, or the straight
line) and iterates as :mod:`cfs_planner.core.planner` describes: per iteration the feasible
sets of the reference (:mod:`cfs_planner.core.feasible_set`) within a trust region, one QP
over the whole path (:mod:`cfs_planner.core.qp`), and the stop rule; the best iterate that
passes the exact check is returned, and a path that fails it never as OK.
"""
from dataclasses import replace
import time

from cfs_planner.core.feasible_set import point_halfplanes, segment_halfplanes
from cfs_planner.core.objective import path_objective
from cfs_planner.core.qp import POOL
from cfs_planner.core.result import PlanResult, Status
import numpy as np

# Trust region half-width (per axis, per iteration) in waypoint spacings of the initial path.
# The global search's path (and a still-free previous plan) is already within a few
# millimetres of the shortest one: with the length objective the loop converges in one or
# two steps that move every point far less than this, and a small region keeps few pieces
# in reach (on a warehouse map 5x fewer QP rows than 1.5 spacings, same lengths).
TRUST_SPACINGS = 0.25
# The straight initialisation starts far from a solution: a wider trust region.
TRUST_SPACINGS_STRAIGHT = 3.0
# A point that must move farther than the trust region to reach its half-planes gets a wider
# one, up to this many times the normal one (a wider one brings more pieces into reach and
# makes the QP larger; the slack covers what is left).
MAX_TRUST_FACTOR = 2.0
# A point whose reference misses a half-plane by more than this many waypoint spacings gets
# a slack (an infeasible start); smaller misses are corrected exactly.
SOFT_SPACINGS = 0.1
# Points "stop moving" below this fraction of the scene size per iteration.
MOVE_TOLERANCE = 1e-7
# Relative slack of the reach test beyond the trust region (QP tolerance).
REACH_SLACK = 1e-6
# A segment shorter than this share of the mean spacing is weighted as if this long.
MIN_WEIGHTED_SPACING = 0.05
# The first step from the global search's path is judged at this many times the tolerance:
# it mostly takes back the search's own extra clearance and the excess of its polygonal
# round corners (0.1-0.5 % of the length on the maps), not progress still to come. On
# tb3_sandbox and smoothers_world the second step it saved shortened paths by at most
# 0.04 %, and cost a quarter of the plan.
FIRST_STEP_TOLERANCE_FACTOR = 10.0


class CfsLoop:
    """One run of the CFS iteration from ``init`` (state kept together for readability)."""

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
        # A start or goal closer than the margin to the bounds: let the points use that room.
        # (In Python floats: the ends are finite, the same minima and maxima as numpy's.)
        (sx, sy), (gx, gy) = init[0].tolist(), init[-1].tolist()
        self.lower = np.array([min(b.min_x + self.inflation, min(sx, gx)),
                               min(b.min_y + self.inflation, min(sy, gy))])
        self.upper = np.array([max(b.max_x - self.inflation, max(sx, gx)),
                               max(b.max_y - self.inflation, max(sy, gy))])
        self.box = (self.lower, self.upper)
        self.scale = max(b.max_x - b.min_x, b.max_y - b.min_y)
        n = init.shape[0] - 2
        self.n = n
        self._sized = None
        spacing = max(self._length(init) / (n + 1), 1e-3 * self.scale)
        self.spacing = spacing
        # The length weights need a reference that is already out of the pieces (the
        # search's path, a warm start); from the straight line the seed's squared lengths
        # lead the way out, and the weights take over once a step needed no slack.
        self.length_objective = config.objective == 'length'
        self.weighted = self.length_objective and how != 'straight line'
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
        self.first_tolerance = float(config.tolerance)
        if how == 'global search' and self.weighted:
            self.first_tolerance *= FIRST_STEP_TOLERANCE_FACTOR

    def _sizes(self, path) -> np.ndarray:
        """
        Return the segment lengths of ``path``, kept for the last path asked.

        An iterate's cost, the next step's length weights and the result's length all
        need the lengths of the same path: computed once.
        """
        if self._sized is None or self._sized[0] is not path:
            d = path[1:] - path[:-1]
            self._sized = (path, np.hypot(d[:, 0], d[:, 1]))
        return self._sized[1]

    def _length(self, path) -> float:
        """Return the length of ``path`` (as :func:`~cfs_planner.core.warm_start.path_length`)."""
        return float(self._sizes(path).sum())

    def _reach(self, lo, hi, ref):
        """Per segment: how far the next segment may be from the reference segment."""
        inner = ref[1:-1]
        move = np.abs(lo - inner)
        np.maximum(move, np.abs(hi - inner), out=move)
        radius = np.zeros(inner.shape[0] + 2)      # the fixed ends do not move
        np.sqrt((move * move).sum(axis=1), out=radius[1:-1])
        reach = np.maximum(radius[:-1], radius[1:])
        reach *= 1.0 + REACH_SLACK
        reach += REACH_SLACK * self.scale
        return reach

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
        if (viol > 0).any():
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

    def _weights(self, ref):
        """
        Length weights of the segments of ``ref`` (None: the seed's squared lengths).

        Each segment's squared length is weighted by the mean spacing over its own length
        in the reference (iteratively reweighted least squares): where the path stops
        moving, the QP's length term has the gradient of the path length itself, so the
        loop shortens the path instead of evening out its spacing.
        """
        if not self.weighted:
            return None
        size = self._sizes(ref)
        return self.spacing / np.maximum(size, MIN_WEIGHTED_SPACING * self.spacing)

    def _cost(self, path) -> float:
        """Return the objective the loop descends on (without the reference term)."""
        a, c = self.config.weight_length, self.config.weight_smoothness
        if not self.weighted:
            return path_objective(path, path, a, 0.0, c)
        return a * self.spacing * self._length(path) + path_objective(path, path, 0.0, 0.0, c)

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
        start, goal = self.init[0], self.init[-1]
        n = self.n
        ref = self.init       # never written: each step makes a new path
        costs = []
        candidates = [(self._cost(ref), 0, ref)]  # (cost, iteration, path)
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
            qp.set_length_weights(self._weights(ref))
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
            if not sol.usable or not np.isfinite(sol.x).all():
                return PlanResult(
                    status=Status.SOLVER_FAILED, iterations=iterations, costs=costs,
                    reason=f'The QP solver failed at iteration {iterations} '
                           f'(OSQP status: {sol.status}).', initial_path=self.init)
            new = np.concatenate((start[None, :], sol.x, goal[None, :]))
            if self.length_objective and not self.weighted and not sol.soft \
                    and not self.pointwise:
                # Out of the pieces: from here on the loop shortens the path, and its
                # costs are counted the new way (the last one again, for the stop rule).
                self.weighted = True
                prev_cost = self._cost(ref)
            cost = self._cost(new)
            costs.append(cost)
            moved = float(np.abs(new - ref).max())
            ref = new
            candidates.append((cost, iterations, ref))
            tolerance = self.first_tolerance if iterations == 1 else config.tolerance
            flat = abs(prev_cost - cost) <= tolerance * abs(prev_cost)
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
        return PlanResult(status=Status.OK, path=path.copy(), length=self._length(path),
                          iterations=iterations, costs=costs, reason=reason,
                          converged=converged, initial_path=self.init)

    def _finish(self, candidates, iterations, costs, why) -> PlanResult:
        """Return the best iterate that passes the exact check, after a limit stopped the loop."""
        first_problem = None
        last = candidates[-1]
        # Costs counted the same way for all (the loop may have switched to the lengths).
        order = [last] + sorted(candidates[:-1], key=lambda e: (self._cost(e[2]), -e[1]))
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
