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
factorisation).
"""
from collections import OrderedDict
from dataclasses import dataclass
import threading

from cfs_planner.core.objective import banded_form, hessian_values, quadratic_bands, \
    upper_hessian
from cfs_planner.core.osqp_backend import setup, update
import numpy as np
import osqp
import scipy.sparse as sp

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


@dataclass
class QPSolution:
    """
    One solve: the interior points (N, 2), OSQP's status text and whether it is usable.

    ``ok`` means OSQP reported solved and every number is finite. ``soft`` tells that some
    slack was free (the reference violated its half-planes); ``usable`` additionally
    accepts a finite but inaccurate answer (iteration limit, solved inaccurate) of such a
    soft problem, good enough as the next reference of an infeasible start (it is never
    returned without the exact check).
    """

    x: np.ndarray
    status: str
    ok: bool
    objective: float
    iterations: int
    soft: bool = False
    usable: bool = False

    def __post_init__(self):
        self.usable = bool(self.usable or self.ok)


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
    keeps every constraint exact.
    """

    def __init__(self, start, goal, num_points: int, a: float, b: float, c: float,
                 lower, upper, slots: int = 1, settings=None, penalty: float = None,
                 penalty_quadratic: float = None):
        self.n = int(num_points)
        self.a, self.b, self.c = float(a), float(b), float(c)
        self.lower = np.asarray(lower, dtype=float).reshape(2)
        self.upper = np.asarray(upper, dtype=float).reshape(2)
        self.penalty = self.a if penalty is None else float(penalty)
        self.penalty_quadratic = (1e3 * self.a if penalty_quadratic is None
                                  else float(penalty_quadratic))
        self.settings = dict(_DEFAULT_SETTINGS)
        if settings:
            self.settings.update(settings)
        bands = quadratic_bands(self.n, self.a, self.b, self.c)
        self._bands = bands
        hessian = upper_hessian(bands)
        # The slacks have a diagonal quadratic term (it keeps ADMM well conditioned).
        cols = 3 * self.n
        end = hessian.indptr[-1]
        indptr = np.concatenate([hessian.indptr, end + np.arange(1, self.n + 1)])
        indices = np.concatenate([hessian.indices, np.arange(2 * self.n, cols)])
        data = np.concatenate([hessian.data, np.full(self.n, self.penalty_quadratic)])
        self.P = sp.csc_matrix((data, indices, indptr), shape=(cols, cols))
        self._hessian_size = hessian.indptr[-1]
        self._weights = None
        self._solver = None
        self._new_p = False
        self.set_ends(start, goal)
        self.slots = 0
        self.rebuilds = 0
        self.slack = np.zeros(self.n)
        self._solver = None
        self._build(np.full(self.n, 2 * max(1, int(slots))))

    # -- assembly ---------------------------------------------------------------------------

    def set_ends(self, start, goal):
        """Set the fixed start and goal (only the linear term and the constant change)."""
        self.start = np.asarray(start, dtype=float).reshape(2)
        self.goal = np.asarray(goal, dtype=float).reshape(2)
        self._end_terms()
        self._fresh = True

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
        self._bands = quadratic_bands(self.n, self.a, self.b, self.c, w)
        self.P.data[:self._hessian_size] = hessian_values(self._bands)
        self._end_terms()
        # OSQP gets the new values with the next solve's A: one factorisation, not two.
        self._new_p = True

    def _end_terms(self):
        """Compute the linear term and the constant that the fixed start and goal give."""
        bands, n = self._bands, self.n
        # Q[i, 0] for interior i = 1, 2 and Q[i, N + 1] for i = N, N - 1.
        q_xs = np.zeros(n)
        q_xg = np.zeros(n)
        for o in (1, 2):
            if o <= n:
                q_xs[o - 1] += bands[o, 0]
                q_xg[n - o] += bands[o, n + 1 - o]
        self._fixed_q = 2.0 * (q_xs[:, None] * self.start + q_xg[:, None] * self.goal)
        q_sg = bands[n + 1, 0] if n + 1 <= 2 else 0.0
        self._const = float(bands[0, 0] * self.start @ self.start
                            + bands[0, n + 1] * self.goal @ self.goal
                            + 2.0 * q_sg * self.start @ self.goal)

    def _build(self, capacity):
        """
        Set up OSQP with ``capacity[i]`` half-plane rows for interior point ``i``.

        Variables: ``[x_1, y_1, ..., x_N, y_N, s_1, ..., s_N]``. Rows: the 2N coordinate
        boxes, the N slack bounds, then the half-plane rows of point 1, point 2, ... Every
        column holds its own box row and the half-plane rows of its point (x and y get the
        normal, the slack a 1), so the pattern is fixed while no point needs more rows.
        Unused rows are inactive (``l = -inf``).
        """
        n = self.n
        cap = np.maximum(np.asarray(capacity, dtype=np.int64).reshape(n), 1)
        self.capacity = cap
        self.slots = int(cap.max())
        cols = 3 * n
        first = 3 * n + np.concatenate([[0], np.cumsum(cap)[:-1]])     # first row per point
        self._first_row = first
        self._m = 3 * n + int(cap.sum())
        per_col = np.concatenate([np.repeat(cap, 2), cap]) + 1
        indptr = np.concatenate([[0], np.cumsum(per_col)]).astype(np.int64)
        point_of_col = np.concatenate([np.repeat(np.arange(n), 2), np.arange(n)])
        # Row index of every stored entry, column by column.
        col_of_entry = np.repeat(np.arange(cols), per_col)
        pos = np.arange(indptr[-1]) - indptr[col_of_entry]          # 0 = the box row
        pt = point_of_col[col_of_entry]
        indices = np.where(pos == 0, col_of_entry, first[pt] + pos - 1)
        self._indices = indices.astype(np.int64)
        self._indptr = indptr
        # Where the normal of point i's r-th row goes: x at xptr[i] + r, y at yptr[i] + r.
        self._xptr = indptr[0:2 * n:2] + 1
        self._yptr = indptr[1:2 * n:2] + 1
        self._slack_entries = pos[col_of_entry >= 2 * n] > 0
        data = np.zeros(indptr[-1])
        data[pos == 0] = 1.0
        data[(col_of_entry >= 2 * n) & (pos > 0)] = 1.0   # the slack enters its point's rows
        self._data = data
        self._data_reset = data.copy()
        A = sp.csc_matrix((data.copy(), self._indices, self._indptr), shape=(self._m, cols))
        row_lo = np.full(self._m, -np.inf)
        row_hi = np.full(self._m, np.inf)
        row_lo[:2 * n] = np.tile(self.lower, n)
        row_hi[:2 * n] = np.tile(self.upper, n)
        row_lo[2 * n:3 * n] = 0.0
        row_hi[2 * n:3 * n] = 0.0
        self._solver = setup(self.P, np.zeros(cols), A, row_lo, row_hi, self.settings)
        self._new_p = False
        self._run_settings = (bool(self.settings['polishing']), self.settings['max_iter'])
        self._broken = False
        self._fresh = True
        self.rebuilds += 1

    def move_limits(self, ref: np.ndarray, delta) -> tuple:
        """
        Per interior point box ``(lo, hi)`` (N, 2): bounds intersected with the trust region.

        ``delta`` is a scalar or (N,) half-width. Where the reference lies outside the
        bounds the box is the nearest bound (the point must come back inside).
        """
        delta = np.asarray(delta, dtype=float)
        if delta.ndim == 1:
            delta = delta[:, None]
        lo = np.clip(ref - delta, self.lower, self.upper)
        hi = np.clip(ref + delta, self.lower, self.upper)
        return lo, hi

    def objective(self, x: np.ndarray, ref: np.ndarray) -> float:
        """Return the path objective at interior points ``x`` (N, 2) for ``ref`` (N, 2)."""
        x = np.asarray(x, dtype=float).reshape(self.n, 2)
        ref = np.asarray(ref, dtype=float).reshape(self.n, 2)
        z = np.vstack([self.start[None, :], x, self.goal[None, :]])
        # z' Q z holds b * |x|^2; the reference term adds b * (|ref|^2 - 2 ref . x).
        return banded_form(self._bands, z) + self.b * float(np.vdot(ref, ref - 2.0 * x))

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
            both, which = halfplanes.incidences()            # path index of the endpoint
            inner = (both >= 1) & (both <= n)
            point = both[inner] - 1
            which = which[inner]
            order = np.argsort(point, kind='stable')
            point, which = point[order], which[order]
            need = np.bincount(point, minlength=n)
            starts = np.concatenate([[0], np.cumsum(need)[:-1]])
            rank = np.arange(point.shape[0]) - starts[point]
        else:
            point = which = rank = np.zeros(0, dtype=np.int64)
            need = np.zeros(n, dtype=np.int64)
        limit = SHRINK_FACTOR * max(need.sum(), 2 * n)
        if self._broken or np.any(need > self.capacity) or self.capacity.sum() > limit:
            want = need + np.maximum(2, need // 2)
            # A pooled problem serves plan after plan: keep the room the earlier ones
            # needed elsewhere on the path (where it is not too much for this one), or
            # plans that alternate between two places set OSQP up again every time.
            kept = np.maximum(want, self.capacity)
            self._build(kept if not self._broken and kept.sum() <= limit else want)
        data = self._data
        data[:] = self._data_reset
        row_lo = np.full(self._m, -np.inf)
        row_hi = np.full(self._m, np.inf)
        lo, hi = self.move_limits(ref, delta)
        row_lo[:2 * n] = lo.reshape(-1)
        row_hi[:2 * n] = hi.reshape(-1)
        row_lo[2 * n:3 * n] = 0.0
        soft = np.zeros(n, dtype=bool)
        if num:
            normal = halfplanes.normal[which]
            offset = halfplanes.offset[which]
            data[self._xptr[point] + rank] = normal[:, 0]
            data[self._yptr[point] + rank] = normal[:, 1]
            row_lo[self._first_row[point] + rank] = offset
            gap = offset - np.einsum('kd,kd->k', normal, ref[point])
            soft[point[gap > soft_above]] = True
        row_hi[2 * n:3 * n] = np.where(soft, np.inf, 0.0)
        q = np.concatenate([(self._fixed_q - 2.0 * self.b * ref).reshape(-1),
                            np.full(n, self.penalty)])
        is_soft = bool(soft.any())
        try:
            update(self._solver, q, row_lo, row_hi, data,
                   self.P.data if self._new_p else None)
            self._new_p = False
            solver = self._solver
            # A soft step only has to lead the way out: no polishing, fewer iterations.
            # A hard step is polished (also with only the trust-region boxes active): the
            # ADMM tolerance is loose, polishing makes the active constraints exact.
            wanted = (bool(self.settings['polishing'] and not is_soft),
                      min(SOFT_MAX_ITER, self.settings['max_iter']) if is_soft
                      else self.settings['max_iter'])
            if wanted != self._run_settings:
                solver.update_settings(polishing=wanted[0], max_iter=wanted[1])
                self._run_settings = wanted
            if self._fresh:
                # A new plan (a pooled problem may come from another scene): start from
                # the reference, and from zero multipliers rather than another problem's.
                solver.warm_start(x=np.concatenate([ref.reshape(-1), np.zeros(n)]),
                                  y=np.zeros(self._m))
                self._fresh = False
            res = solver.solve(raise_error=False)
        except Exception as exc:  # OSQP raising is a solver failure, not a crash
            self._broken = True
            return QPSolution(np.full((n, 2), np.nan), f'OSQP raised {type(exc).__name__}: '
                              f'{exc}', False, float('nan'), 0, is_soft, False)
        status = str(res.info.status)
        z = np.array(res.x, dtype=float)
        finite = z.shape == (3 * n,) and bool(np.all(np.isfinite(z)))
        ok = finite and res.info.status_val == osqp.SolverStatus.OSQP_SOLVED
        # An approximate answer is a usable next reference (every path is checked exactly
        # before it is returned): of a soft problem always, of a hard one (a large scene
        # where ADMM converges slowly) after a real effort of at least SOFT_MAX_ITER
        # iterations. A non-finite answer or an error is a failure.
        usable = ok or (finite and res.info.status_val in _APPROXIMATE
                        and (is_soft or int(res.info.iter) >= SOFT_MAX_ITER))
        if z.shape == (3 * n,):
            x = z[:2 * n].reshape(n, 2)
            self.slack = np.maximum(z[2 * n:], 0.0)
        else:
            x = np.full((n, 2), np.nan)
            self.slack = np.zeros(n)
        obj = float('nan')
        if ok:
            obj = self.objective(x, ref)
        return QPSolution(x, status, ok, obj, int(res.info.iter), is_soft, usable)


class QPPool:
    """
    Set-up OSQP problems kept for reuse by later plans with the same size and weights.

    Setting up OSQP (and its sparse matrices) costs about as much as a whole plan of a
    small scene; a replan with the same configuration takes a problem from the pool and
    only changes start, goal and bounds. Thread-safe; a problem is used by one plan at a
    time.
    """

    def __init__(self, max_keys: int = 8, per_key: int = 2):
        self.max_keys = max_keys
        self.per_key = per_key
        self._free = OrderedDict()
        self._lock = threading.Lock()

    @staticmethod
    def _key(num_points, a, b, c, settings):
        return (int(num_points), float(a), float(b), float(c),
                tuple(sorted((settings or {}).items())))

    def acquire(self, start, goal, num_points, a, b, c, lower, upper, settings=None) -> PathQP:
        """Return a PathQP for these ends, size, weights and bounds (pooled or new)."""
        key = self._key(num_points, a, b, c, settings)
        qp = None
        with self._lock:
            free = self._free.get(key)
            if free:
                qp = free.pop()
                self._free.move_to_end(key)
        if qp is None:
            return PathQP(start, goal, num_points, a, b, c, lower, upper, settings=settings)
        qp.set_ends(start, goal)
        qp.lower = np.asarray(lower, dtype=float).reshape(2)
        qp.upper = np.asarray(upper, dtype=float).reshape(2)
        return qp

    def release(self, qp: PathQP, settings=None):
        """Give a problem back for reuse."""
        key = self._key(qp.n, qp.a, qp.b, qp.c, settings)
        with self._lock:
            free = self._free.setdefault(key, [])
            if len(free) < self.per_key:
                free.append(qp)
            self._free.move_to_end(key)
            while len(self._free) > self.max_keys:
                self._free.popitem(last=False)

    def clear(self):
        """Drop every pooled problem."""
        with self._lock:
            self._free.clear()


POOL = QPPool()
