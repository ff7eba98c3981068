"""
The convex sub-problem of one CFS iteration, solved with OSQP.

Variables are the interior points ``x_1 .. x_N`` (interleaved ``[x1, y1, x2, y2, ...]``);
start ``x_0`` and goal ``x_{N+1}`` are fixed. The objective is

    a * sum_{i=1}^{N+1} w_i ||x_i - x_{i-1}||^2 + b * sum_{i=1}^{N} ||x_i - ref_i||^2
    + c * sum_{i=1}^{N} ||x_{i+1} - 2 x_i + x_{i-1}||^2

(:mod:`cfs_planner.core.objective`; the length weights ``w_i`` are 1 unless set with
:meth:`PathQP.set_length_weights`) and the constraints are, per interior point, a box
(the bounds shrunk by the robot radius and margin, intersected with the trust region
around the reference) and the half-planes of the two segments that meet at the point
(:mod:`cfs_planner.core.feasible_set`).

The OSQP problem is set up once and then only its values change (``q``, ``Ax``, ``l``,
``u``) with a warm start: every interior point owns a fixed number of half-plane rows,
unused rows inactive (``l = -inf``). In osqp 1.x ``l`` and ``u`` must be updated together
(one alone is silently not applied), so they always are. The problem is set up again only
when a point needs more rows than it has (or far fewer: inactive rows still cost in every
factorisation). It comes in two forms over the same rows (:mod:`cfs_planner.core.qp_rows`):
the soft one has a slack per point, the hard one (every step from a collision-free
reference) does without. Set-up problems are pooled for later plans
(:mod:`cfs_planner.core.qp_pool`).
"""
from typing import Optional

from cfs_planner.core.objective import banded_form, hessian_pattern, hessian_values, \
    quadratic_bands
from cfs_planner.core.osqp_backend import Csc, OSQP_INFTY, setup, solve_once, update
from cfs_planner.core.qp_pool import QPPool
from cfs_planner.core.qp_rows import rows_for
import numpy as np
import osqp

# The problem is set up again, smaller, when it has this many times more half-plane rows
# than needed (inactive rows still cost in every factorisation).
SHRINK_FACTOR = 4.0
# ADMM iterations allowed for a soft problem (an infeasible reference).
SOFT_MAX_ITER = 1000
_APPROXIMATE = (osqp.SolverStatus.OSQP_SOLVED_INACCURATE, osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
_DEFAULT_SETTINGS = {
    'verbose': False,
    'eps_abs': 1e-5,
    'eps_rel': 1e-5,
    # Past this many ADMM iterations a hard step's approximate answer becomes the next
    # reference (no path is returned without the exact check). Only a few steps of dense
    # fields (thousands of half-planes) get there; letting them run to 4000 cost seconds.
    'max_iter': 1000,
    'polishing': True,
    'warm_starting': True,
    'scaling': 0,
    # ADMM's step size (OSQP's default 0.1). The plans' QPs converge in fewer iterations
    # at 1: a map's single step from the search's path in 50 instead of 87 on average, the
    # seed scenes' in 61 instead of 106, a 3000-obstacle field's in 183 instead of 250;
    # the straight line's steps take about as many either way.
    'rho': 1.0,
}


class QPSolution:
    """
    One solve: the interior points (N, 2), OSQP's status text and whether it is usable.

    ``ok`` means OSQP reported solved and every number is finite. ``soft`` tells that some
    slack was free (the reference violated its half-planes); ``usable`` additionally
    accepts a finite but inaccurate answer (iteration limit, solved inaccurate) of such a
    soft problem, good enough as the next reference of an infeasible start (it is never
    returned without the exact check). ``objective`` is the path objective at ``x`` (NaN
    unless ok); given None with the ``terms`` it comes from (bands, b, start, goal, ref),
    it is computed when first asked (the loop never asks).
    """

    def __init__(self, x: np.ndarray, status: str, ok: bool, objective: Optional[float],
                 iterations: int, soft: bool = False, usable: bool = False,
                 terms: Optional[tuple] = None):
        self.x = x
        self.status = status
        self.ok = ok
        self._objective = objective
        self.iterations = iterations
        self.soft = soft
        self.usable = bool(usable or ok)
        self._terms = terms

    @property
    def objective(self) -> float:
        """Return the path objective at ``x`` (NaN unless ok)."""
        if self._objective is None:
            if self.ok and self._terms is not None:
                bands, b, start, goal, ref = self._terms
                self._objective = _objective(bands, b, start, goal, self.x, ref)
            else:
                self._objective = float('nan')
        return self._objective

    def __repr__(self) -> str:
        return (f'QPSolution(status={self.status!r}, ok={self.ok}, '
                f'iterations={self.iterations}, soft={self.soft}, usable={self.usable})')


def _objective(bands, b, start, goal, x, ref) -> float:
    """Return the path objective at interior points ``x`` (N, 2) for ``ref`` (N, 2)."""
    z = np.vstack([start[None, :], x, goal[None, :]])
    # z' Q z holds b * |x|^2; the reference term adds b * (|ref|^2 - 2 ref . x).
    return banded_form(bands, z) + b * float(np.vdot(ref, ref - 2.0 * x))


def _incidences(halfplanes, n: int):
    """
    Return ``(point, which, need, rank)``: every (half-plane, interior endpoint) incidence.

    ``point`` is the interior index (0 .. N - 1) of the endpoint, ``which`` the half-plane,
    ``rank`` the incidence's place among its point's rows (in half-plane order, first ends
    first) and ``need`` (N,) the number of rows of each point.
    """
    both, which = halfplanes.incidences()            # path index of the endpoint
    inner = (both >= 1) & (both <= n)
    point = both[inner] - 1
    which = which[inner]
    order = np.argsort(point, kind='stable')
    point, which = point[order], which[order]
    need = np.bincount(point, minlength=n)
    starts = np.cumsum(need) - need
    rank = np.arange(point.shape[0]) - starts[point]
    return point, which, need, rank


class PathQP:
    """
    OSQP problem for one plan: fixed start, goal, weights, bounds and slot count.

    ``lower`` / ``upper`` (2,) are the box every interior point must stay in. Call
    :meth:`solve` once per CFS iteration with the reference, its half-planes and the trust
    region size.

    Each interior point ``i`` also has a slack ``s_i >= 0`` that relaxes all its half-planes
    (``n . x_i + s_i >= h``) at a cost ``penalty * s_i + penalty_quadratic / 2 * s_i^2``
    (defaults ``a`` and ``1000 a``: the quadratic part keeps ADMM well conditioned, a
    purely linear exact penalty needed thousands of ADMM iterations). The slack is fixed
    to 0 (the half-planes are hard) at every point whose reference satisfies its
    half-planes (or misses them by at most ``soft_above``), and free only where the
    reference violates them more (an infeasible start such as the straight line): then the
    problem stays feasible and the penalty pushes the path out, while a feasible reference
    keeps every constraint exact. A plan's steps take the hard form, without the slacks,
    until one needs a slack (see :meth:`solve`); ``soft_form`` keeps every step in the soft
    form.
    """

    def __init__(self, start, goal, num_points: int, a: float, b: float, c: float,
                 lower, upper, slots: int = 1, settings=None, penalty: float = None,
                 penalty_quadratic: float = None, soft_form: bool = False):
        self.n = int(num_points)
        # Every step in the soft form (the problem's full form, as before the hard form
        # existed): the benchmark's fixed unit of work, and tests.
        self.soft_form = bool(soft_form)
        self.a, self.b, self.c = float(a), float(b), float(c)
        self.lower = np.asarray(lower, dtype=float).reshape(2)
        self.upper = np.asarray(upper, dtype=float).reshape(2)
        self.penalty = self.a if penalty is None else float(penalty)
        self.penalty_quadratic = (1e3 * self.a if penalty_quadratic is None
                                  else float(penalty_quadratic))
        self.settings = dict(_DEFAULT_SETTINGS)
        if settings:
            self.settings.update(settings)
        h_indices, h_indptr = hessian_pattern(self.n)
        # The slacks have a diagonal quadratic term (it keeps ADMM well conditioned).
        cols = 3 * self.n
        end = int(h_indptr[-1])
        indptr = np.concatenate([h_indptr, end + np.arange(1, self.n + 1)])
        indices = np.concatenate([h_indices, np.arange(2 * self.n, cols)])
        data = np.empty(end + self.n)
        data[end:] = self.penalty_quadratic
        self.P = Csc(data, indices, indptr, (cols, cols))
        self._hessian_size = end
        # The objective's bands and P's values of the points, computed when a solve (or
        # the objective) first needs them: a plan sets its length weights before that.
        self._bands = None
        self._weights = None
        self._solvers = {False: None, True: None}    # by softness, set up when first needed
        self._stale_p = set()                         # solvers that have not got P's values
        self.set_ends(start, goal)
        self.slots = 0
        self.rebuilds = 0
        self.slack = np.zeros(self.n)
        self._q = np.concatenate([np.zeros(2 * self.n), np.full(self.n, self.penalty)])
        # OSQP is set up by the first solve, with that solve's values: set up here (with
        # no half-plane yet) it would factorise once more when they arrive, and a plan whose
        # first step takes the soft form never uses the hard one.
        self._build(2 * max(1, int(slots)))         # the same rows for every point

    @property
    def _solver(self):
        """Return the hard form's OSQP solver (None before a solve needs it)."""
        return self._solvers[False]

    # -- assembly ---------------------------------------------------------------------------

    def set_ends(self, start, goal):
        """Set the fixed start and goal (only the linear term and the constant change)."""
        self.start = np.asarray(start, dtype=float).reshape(2)
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self._fixed_q = None      # the ends' linear terms, computed at the next solve
        self._fresh = True
        self._soft_plan = False

    def set_length_weights(self, weights) -> None:
        """
        Weight the length term of each segment (N + 1,); None or all ones: unweighted.

        Only P's values and the terms of the fixed ends change (same sparsity), so the
        solver keeps its set-up and its warm start.
        """
        w = None if weights is None else np.asarray(weights, dtype=float).reshape(self.n + 1)
        if w is None and self._weights is None:
            return
        if w is not None and self._weights is not None and np.array_equal(w, self._weights):
            return
        self._weights = w
        self._bands = None        # and P's values: made again when next needed
        self._fixed_q = None
        # OSQP gets the new values with the next solve's A: one factorisation, not two.
        self._stale_p = {soft for soft, solver in self._solvers.items() if solver is not None}

    def _quadratic(self) -> np.ndarray:
        """Return the objective's bands for the current weights (P's values made with them)."""
        if self._bands is None:
            bands = quadratic_bands(self.n, self.a, self.b, self.c, self._weights)
            self.P.data[:self._hessian_size] = hessian_values(bands)
            self._bands = bands
        return self._bands

    def _end_terms(self) -> np.ndarray:
        """Return the linear term (N, 2) that the fixed start and goal give (cached)."""
        if self._fixed_q is not None:
            return self._fixed_q
        bands, n = self._quadratic(), self.n
        start, goal = self.start, self.goal
        if n >= 4:
            # Each end reaches its two neighbours only (the general case below, row by row:
            # the same numbers, in Python floats, without its arrays of zeros).
            fixed = np.zeros((n, 2))
            (sx, sy), (gx, gy) = start.tolist(), goal.tolist()
            s1, s2 = float(bands[1, 0]), float(bands[2, 0])
            g2, g1 = float(bands[2, n - 1]), float(bands[1, n])
            # (Element by element: a fancy assignment of the rows converts them first.)
            row = fixed.reshape(-1)
            row[0], row[1] = 2.0 * (s1 * sx), 2.0 * (s1 * sy)
            row[2], row[3] = 2.0 * (s2 * sx), 2.0 * (s2 * sy)
            row[2 * n - 4], row[2 * n - 3] = 2.0 * (g2 * gx), 2.0 * (g2 * gy)
            row[2 * n - 2], row[2 * n - 1] = 2.0 * (g1 * gx), 2.0 * (g1 * gy)
        else:
            # Q[i, 0] for interior i = 1, 2 and Q[i, N + 1] for i = N, N - 1.
            q_xs = np.zeros(n)
            q_xg = np.zeros(n)
            for o in (1, 2):
                if o <= n:
                    q_xs[o - 1] += bands[o, 0]
                    q_xg[n - o] += bands[o, n + 1 - o]
            fixed = 2.0 * (q_xs[:, None] * start + q_xg[:, None] * goal)
        self._fixed_q = fixed
        return fixed

    def _build(self, capacity):
        """
        Lay out ``capacity[i]`` half-plane rows for interior point ``i`` (see qp_rows).

        ``capacity`` may be one int, the same for every point.

        The pattern is fixed while no point needs more rows; unused rows are inactive
        (``l = -inf``). Each form's OSQP solver is set up when a solve first needs it.
        """
        rows = rows_for(self.n, capacity)
        self._rows = rows
        self.capacity = rows.capacity
        self.slots = int(rows.capacity.max())
        self._m = rows.rows
        self._data = rows.data.copy()
        # Each solve's bounds start from these (OSQP's own infinity; every solve writes
        # its boxes over the first 2N rows): the slack rows are 0 <= s <= 0 until a
        # solve frees a slack.
        lo = np.full(rows.rows, -OSQP_INFTY)
        hi = np.full(rows.rows, OSQP_INFTY)
        lo[rows.hard_rows - 1:] = 0.0
        hi[rows.hard_rows - 1:] = 0.0
        self._row_lo_base, self._row_hi_base = lo, hi
        self._solvers = {False: None, True: None}
        self._stale_p = set()
        self._last = None
        self._broken = False
        self._fresh = True
        self.rebuilds += 1

    def _set_up(self, soft: bool, q, row_lo, row_hi):
        """Set up the hard or soft form's solver with these values (their form's sizes)."""
        n, size = self.n, self._hessian_size
        self._quadratic()         # P's values
        if soft:
            P = self.P
        else:
            P = Csc(self.P.data[:size + 1], self.P.indices[:size + 1],
                    self.P.indptr[:2 * n + 2], (2 * n + 1, 2 * n + 1))
        solver = setup(P, q, self._rows.arrays(self._data, soft), row_lo, row_hi,
                       self.settings)
        self._solvers[soft] = solver
        self._stale_p.discard(soft)
        if soft:
            self._run_settings = (bool(self.settings['polishing']), self.settings['max_iter'])
        return solver

    def move_limits(self, ref: np.ndarray, delta) -> tuple:
        """
        Per interior point box ``(lo, hi)`` (N, 2): bounds intersected with the trust region.

        ``delta`` is a scalar or (N,) half-width. Where the reference lies outside the
        bounds the box is the nearest bound (the point must come back inside).
        """
        lo, hi = np.empty(ref.shape), np.empty(ref.shape)
        self._limits(ref, delta, lo, hi)
        return lo, hi

    def _limits(self, ref, delta, lo, hi) -> None:
        """Write :meth:`move_limits` into ``lo`` and ``hi`` (N, 2)."""
        delta = np.asarray(delta, dtype=float)
        if delta.ndim == 1:
            delta = delta[:, None]
        # np.clip's own steps (the maximum, then the minimum: the same numbers) without
        # its checks, into the arrays given.
        np.subtract(ref, delta, out=lo)
        np.maximum(lo, self.lower, out=lo)
        np.minimum(lo, self.upper, out=lo)
        np.add(ref, delta, out=hi)
        np.maximum(hi, self.lower, out=hi)
        np.minimum(hi, self.upper, out=hi)

    def objective(self, x: np.ndarray, ref: np.ndarray) -> float:
        """Return the path objective at interior points ``x`` (N, 2) for ``ref`` (N, 2)."""
        x = np.asarray(x, dtype=float).reshape(self.n, 2)
        ref = np.asarray(ref, dtype=float).reshape(self.n, 2)
        return _objective(self._quadratic(), self.b, self.start, self.goal, x, ref)

    def solve(self, ref: np.ndarray, halfplanes, delta, soft_above: float = 0.0) -> QPSolution:
        """
        Solve one iteration around ``ref`` (N, 2 interior points) with ``halfplanes``.

        ``halfplanes`` (a :class:`cfs_planner.core.feasible_set.HalfPlanes`) refers to segments
        of the full path (segment ``s`` joins path points ``s`` and ``s + 1``, point 0 being
        the start). Points whose reference violates one of its half-planes by more than
        ``soft_above`` get a free slack (see the class). The solution's ``ok`` is False
        unless OSQP reports solved and every number is finite; ``self.slack`` holds the
        slacks used (N,).
        """
        ref = np.asarray(ref, dtype=float).reshape(self.n, 2)
        n = self.n
        num = len(halfplanes)
        # Every (half-plane, interior endpoint) incidence becomes one row of that point.
        if num:
            point, which, need, rank = _incidences(halfplanes, n)
        else:
            point = which = rank = np.zeros(0, dtype=np.int64)
            need = np.zeros(n, dtype=np.int64)
        # (Every incidence is one row: their count is the rows needed; the rows laid out
        # are the bound rows less the boxes and the one slack row.)
        limit = SHRINK_FACTOR * max(point.shape[0], 2 * n)
        if self._broken or (need > self.capacity).any() \
                or self._rows.hard_rows - 1 - 2 * n > limit:
            want = need + np.maximum(2, need // 2)
            # A pooled problem serves plan after plan: keep the room the earlier ones
            # needed elsewhere on the path (where it is not too much for this one), or
            # plans that alternate between two places set OSQP up again every time.
            kept = np.maximum(want, self.capacity)
            self._build(kept if not self._broken and kept.sum() <= limit else want)
        rows = self._rows
        hard_rows = rows.hard_rows
        data = self._data
        data[:] = rows.data
        # Rows of OSQP's own infinity (update takes them as they are).
        row_lo = self._row_lo_base.copy()
        row_hi = self._row_hi_base.copy()
        self._limits(ref, delta, row_lo[:2 * n].reshape(n, 2), row_hi[:2 * n].reshape(n, 2))
        is_soft = False
        if num:
            normal = halfplanes.normal[which]
            offset = halfplanes.offset[which]
            data[rows.xptr[point] + rank] = normal[:, 0]
            data[rows.yptr[point] + rank] = normal[:, 1]
            row_lo[rows.first_row[point] + rank] = offset
            freed = offset - np.einsum('kd,kd->k', normal, ref[point]) > soft_above
            if freed.any():
                is_soft = True
                soft = np.zeros(n, dtype=bool)
                soft[point[freed]] = True
                row_hi[hard_rows - 1:] = np.where(soft, OSQP_INFTY, 0.0)
        q = self._q
        # (The end terms make the bands, and P's values, when the weights have changed.)
        np.subtract(self._end_terms(), (2.0 * self.b) * ref, out=q[:2 * n].reshape(n, 2))
        # Without a free slack the slacks are all zero: the hard form, without them but
        # the first (a third fewer variables and rows for ADMM: a map's step from the
        # search's path 15 % faster), takes the step, until a plan needs a slack: the soft
        # form from then on, each step warm-started from the one before. The seed's
        # point-wise sets come from the straight line, whose steps soon need slacks and
        # take more ADMM iterations in the hard form (about a third more on the seed
        # scenes): the soft form from its first step.
        self._soft_plan = form = (self.soft_form or self._soft_plan or is_soft
                                  or getattr(halfplanes, 'ends', None) is not None)
        cols = 3 * n if form else 2 * n + 1
        m = self._m if form else hard_rows
        entries = data.shape[0] if form else rows.hard_entries
        try:
            solver = self._solvers[form]
            if solver is None:
                solver = self._set_up(form, q[:cols], row_lo[:m], row_hi[:m])
            else:
                update(solver, q[:cols], row_lo[:m], row_hi[:m], data[:entries],
                       self.P.data[:self.P.nnz if form else self._hessian_size + 1]
                       if form in self._stale_p else None, finite=True)
                self._stale_p.discard(form)
            if form:
                # A soft step only has to lead the way out: no polishing, fewer
                # iterations. A hard step is polished (also with only the trust-region
                # boxes active): the ADMM tolerance is loose, polishing makes the active
                # constraints exact.
                wanted = (bool(self.settings['polishing'] and not is_soft),
                          min(SOFT_MAX_ITER, self.settings['max_iter']) if is_soft
                          else self.settings['max_iter'])
                if wanted != self._run_settings:
                    solver.update_settings(polishing=wanted[0], max_iter=wanted[1])
                    self._run_settings = wanted
            last = self._last
            if self._fresh:
                # A new plan (a pooled problem may come from another scene): start from
                # the reference, and from zero multipliers rather than another problem's.
                solver.warm_start(x=np.concatenate([ref.reshape(-1), np.zeros(cols - 2 * n)]),
                                  y=np.zeros(m))
                self._fresh = False
            elif last is not None and last[0] != form:
                # From the other form's last answer: the points, and the multipliers of
                # the rows both forms have (no slack, no slack multiplier).
                x, y = last[1][:2 * n + 1], last[2][:hard_rows]
                solver.warm_start(x=np.concatenate([x, np.zeros(cols - 2 * n - 1)]),
                                  y=np.concatenate([y, np.zeros(m - hard_rows)]))
            status_val, status, iterations, z, y = solve_once(solver)
        except Exception as exc:  # OSQP raising is a solver failure, not a crash
            self._broken = True
            return QPSolution(np.full((n, 2), np.nan), f'OSQP raised {type(exc).__name__}: '
                              f'{exc}', False, float('nan'), 0, is_soft, False)
        z = np.array(z, dtype=float)
        finite = z.shape == (cols,) and bool(np.isfinite(z).all())
        ok = finite and status_val == osqp.SolverStatus.OSQP_SOLVED
        # An approximate answer is a usable next reference (every path is checked exactly
        # before it is returned): of a soft problem always, of a hard one (a large scene
        # where ADMM converges slowly) after a real effort of at least SOFT_MAX_ITER
        # iterations. A non-finite answer or an error is a failure.
        usable = ok or (finite and status_val in _APPROXIMATE
                        and (is_soft or iterations >= SOFT_MAX_ITER))
        if z.shape == (cols,):
            x = z[:2 * n].reshape(n, 2)
            self.slack = np.maximum(z[2 * n:], 0.0) if form else np.zeros(n)
            self._last = (form, z, np.array(y, dtype=float))
        else:
            x = np.full((n, 2), np.nan)
            self.slack = np.zeros(n)
            self._last = None
        return QPSolution(x, status, ok, None, iterations, is_soft, usable,
                          (self._quadratic(), self.b, self.start, self.goal, ref))


POOL = QPPool()
