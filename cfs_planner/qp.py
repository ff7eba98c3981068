"""
The convex sub-problem of one CFS iteration, solved with OSQP.

Variables are the interior points ``x_1 .. x_N`` (interleaved ``[x1, y1, x2, y2, ...]``);
start ``x_0`` and goal ``x_{N+1}`` are fixed. The objective is

    a * sum_{i=1}^{N+1} ||x_i - x_{i-1}||^2 + b * sum_{i=1}^{N} ||x_i - ref_i||^2
    + c * sum_{i=1}^{N} ||x_{i+1} - 2 x_i + x_{i-1}||^2

and the constraints are, per interior point, a box (the bounds shrunk by the robot radius
and margin, intersected with the trust region around the reference) and the half-planes
of the two segments that meet at the point (:mod:`cfs_planner.feasible_set`).

The OSQP problem is set up once per plan with a fixed sparsity pattern: ``K`` half-plane
slots per (point, adjacent segment), unused slots inactive (``l = -inf``). Each iteration
updates ``q``, ``Ax``, ``l`` and ``u`` and warm-starts. In osqp 1.x ``l`` and ``u`` must be
updated together (one alone is silently not applied), so they always are. The problem is
rebuilt only when a segment needs more than ``K`` half-planes.
"""
from collections import OrderedDict
from dataclasses import dataclass
import threading

import numpy as np
import osqp
import scipy.sparse as sp

_OSQP_INFTY = float(osqp.constant('OSQP_INFTY'))
_DEFAULT_SETTINGS = {
    'verbose': False,
    'eps_abs': 1e-5,
    'eps_rel': 1e-5,
    'max_iter': 4000,
    'polishing': True,
    'warm_starting': True,
    'scaling': 0,
}


def _update(solver, q, lower, upper, ax):
    """
    Update q, l, u (always together: osqp 1.x drops a lone l or u) and A's values.

    ``OSQP.update`` looks its infinity constant up through an import on every call, which
    costs more than the update; with the pinned osqp 1.1.3 the extension object is called
    directly (bounds clipped to OSQP's infinity first), and the public method otherwise.
    """
    ext = getattr(solver, '_solver', None)
    if ext is None or not hasattr(ext, 'update_data_vec'):
        solver.update(q=q, l=lower, u=upper, Ax=ax)
        return
    ext.update_data_vec(q=q, l=np.maximum(lower, -_OSQP_INFTY),
                        u=np.minimum(upper, _OSQP_INFTY))
    ext.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)


@dataclass
class QPSolution:
    """One solve: the interior points (N, 2), OSQP's status text and whether it is usable."""

    x: np.ndarray
    status: str
    ok: bool
    objective: float
    iterations: int


def quadratic_bands(num_points: int, a: float, b: float, c: float) -> np.ndarray:
    """
    Bands of the per-coordinate quadratic form ``Q`` over the sequence (start, x, goal).

    The objective of one coordinate sequence ``z`` (length N + 2) without its linear
    reference part is ``z' Q z``; ``Q`` is symmetric with bandwidth 2 and includes ``b`` on
    the interior diagonal. Returns ``bands`` (3, N + 2) with ``bands[o, i] = Q[i, i + o]``
    (zero past the end).
    """
    n = num_points + 2
    bands = np.zeros((3, n))
    # a * sum (z_{i+1} - z_i)^2
    bands[0, :-1] += a
    bands[0, 1:] += a
    bands[1, :-1] -= a
    # c * sum (z_r - 2 z_{r+1} + z_{r+2})^2, r = 0 .. N - 1
    if c > 0 and num_points >= 1:
        w = (1.0, -2.0, 1.0)
        rows = n - 2
        for k in range(3):
            for o in range(3 - k):
                bands[o, k:k + rows] += c * w[k] * w[k + o]
    bands[0, 1:-1] += b
    return bands


def quadratic_form(num_points: int, a: float, b: float, c: float) -> sp.csc_matrix:
    """Return the full symmetric ``Q`` of :func:`quadratic_bands` as a sparse matrix."""
    bands = quadratic_bands(num_points, a, b, c)
    n = num_points + 2
    diags = [bands[0]] + [bands[o, :n - o] for o in (1, 2)]
    return sp.csc_matrix(sp.diags(diags + diags[1:], [0, 1, 2, -1, -2], shape=(n, n)))


def _upper_hessian(bands: np.ndarray) -> sp.csc_matrix:
    """Return OSQP's P (upper triangle, CSC) of the interior points, interleaved coordinates."""
    n = bands.shape[1] - 2
    inner = bands[:, 1:-1]                     # Q[i, i + o] for interior i (0-based)
    cols = 2 * n
    # Column of point i holds rows of points i - 2, i - 1, i (those that exist).
    offs = (2, 1, 0)
    counts = np.array([sum(1 for o in offs if i - o >= 0) for i in range(min(n, 3))]
                      + [3] * max(n - 3, 0), dtype=np.int64)
    per_col = np.repeat(counts, 2)
    indptr = np.concatenate([[0], np.cumsum(per_col)])
    indices = np.empty(indptr[-1], dtype=np.int64)
    data = np.empty(indptr[-1])
    for d in range(2):
        col = 2 * np.arange(n) + d
        pos = indptr[col].copy()
        for o in offs:
            i = np.arange(o, n)
            j = i - o                             # row point
            at = pos[i]
            indices[at] = 2 * j + d
            data[at] = 2.0 * inner[o, j]
            pos[i] += 1
    return sp.csc_matrix((data, indices, indptr), shape=(cols, cols))


def path_objective(path: np.ndarray, ref: np.ndarray, a: float, b: float, c: float) -> float:
    """Return the objective of a whole path (M, 2) against a reference of the same shape."""
    path = np.asarray(path, dtype=float)
    d1 = np.diff(path, axis=0)
    value = a * float(np.sum(d1 * d1))
    value += b * float(np.sum((path[1:-1] - ref[1:-1]) ** 2))
    if c > 0 and path.shape[0] >= 3:
        d2 = path[2:] - 2.0 * path[1:-1] + path[:-2]
        value += c * float(np.sum(d2 * d2))
    return value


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
        hessian = _upper_hessian(bands)
        # The slacks have a diagonal quadratic term (it keeps ADMM well conditioned).
        cols = 3 * self.n
        end = hessian.indptr[-1]
        indptr = np.concatenate([hessian.indptr, end + np.arange(1, self.n + 1)])
        indices = np.concatenate([hessian.indices, np.arange(2 * self.n, cols)])
        data = np.concatenate([hessian.data, np.full(self.n, self.penalty_quadratic)])
        self.P = sp.csc_matrix((data, indices, indptr), shape=(cols, cols))
        self._hessian_full = sp.csr_matrix(hessian + sp.triu(hessian, 1).T)
        self.set_ends(start, goal)
        self.slots = 0
        self.rebuilds = 0
        self.slack = np.zeros(self.n)
        self._solver = None
        self._build(max(1, int(slots)))

    # -- assembly ---------------------------------------------------------------------------

    def set_ends(self, start, goal):
        """Set the fixed start and goal (only the linear term and the constant change)."""
        self.start = np.asarray(start, dtype=float).reshape(2)
        self.goal = np.asarray(goal, dtype=float).reshape(2)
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
        self._fresh = True

    def _build(self, slots: int):
        """
        Set up OSQP with ``slots`` half-plane slots per (point, side).

        Variables: ``[x_1, y_1, ..., x_N, y_N, s_1, ..., s_N]``. Rows: the 2N coordinate
        boxes, the N slack bounds, then 2K half-plane rows per point. Every column holds
        its own box row and the 2K half-plane rows of its point, so the CSC data has a
        fixed (3N, 1 + 2K) layout.
        """
        n, k = self.n, slots
        self.slots = k
        per_col = 1 + 2 * k
        cols = 3 * n
        first_slot = 3 * n
        slot_rows = first_slot + np.arange(n)[:, None] * (2 * k) + np.arange(2 * k)[None, :]
        rows = np.empty((cols, per_col), dtype=np.int64)
        rows[:, 0] = np.arange(cols)
        rows[:2 * n, 1:] = np.repeat(slot_rows, 2, axis=0)
        rows[2 * n:, 1:] = slot_rows
        self._m = first_slot + 2 * n * k
        self._indices = rows.reshape(-1)
        self._indptr = np.arange(cols + 1, dtype=np.int64) * per_col
        self._data = np.zeros((cols, per_col))
        self._data[:, 0] = 1.0
        self._data[2 * n:, 1:] = 1.0            # the slack enters each of its point's rows
        A = sp.csc_matrix((self._data.reshape(-1).copy(), self._indices, self._indptr),
                          shape=(self._m, cols))
        row_lo = np.full(self._m, -np.inf)
        row_hi = np.full(self._m, np.inf)
        row_lo[:2 * n] = np.tile(self.lower, n)
        row_hi[:2 * n] = np.tile(self.upper, n)
        row_lo[2 * n:3 * n] = 0.0
        row_hi[2 * n:3 * n] = 0.0
        self._solver = osqp.OSQP()
        self._solver.setup(self.P, np.zeros(cols), A, row_lo, row_hi, **self.settings)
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
        flat = np.asarray(x, dtype=float).reshape(-1)
        qv = (self._fixed_q - 2.0 * self.b * ref).reshape(-1)
        return float(0.5 * flat @ (self._hessian_full @ flat)
                     + qv @ flat + self._const + self.b * np.sum(ref * ref))

    def solve(self, ref: np.ndarray, halfplanes, delta, soft_above: float = 0.0) -> QPSolution:
        """
        Solve one iteration around ``ref`` (N, 2 interior points) with ``halfplanes``.

        ``halfplanes`` (a :class:`cfs_planner.feasible_set.HalfPlanes`) refers to segments
        of the full path (segment ``s`` joins path points ``s`` and ``s + 1``, point 0 being
        the start). Points whose reference violates one of its half-planes by more than
        ``soft_above`` get a free slack (see the class). The solution's ``ok`` is False
        unless OSQP reports solved and every number is finite; ``self.slack`` holds the
        slacks used (N,).
        """
        ref = np.asarray(ref, dtype=float).reshape(self.n, 2)
        n = self.n
        seg = halfplanes.segment
        num = len(halfplanes)
        if num:
            first = np.searchsorted(seg, np.arange(n + 1))
            rank = np.arange(num) - first[seg]
            need = int(rank.max()) + 1
        else:
            rank = np.zeros(0, dtype=np.int64)
            need = 0
        if need > self.slots:
            self._build(max(need + 2, int(1.5 * need)))
        k = self.slots
        xdata = self._data[:2 * n].reshape(n, 2, 1 + 2 * k)
        xdata[:, :, 1:] = 0.0
        row_lo = np.full(self._m, -np.inf)
        row_hi = np.full(self._m, np.inf)
        lo, hi = self.move_limits(ref, delta)
        row_lo[:2 * n] = lo.reshape(-1)
        row_hi[:2 * n] = hi.reshape(-1)
        row_lo[2 * n:3 * n] = 0.0
        soft = np.zeros(n, dtype=bool)
        if num:
            normal = halfplanes.normal
            offset = halfplanes.offset
            for end in (0, 1):
                point = seg + end                   # path index
                inner = (point >= 1) & (point <= n)
                i = point[inner] - 1                # variable point index
                side = 1 - end                      # 1: segment starts at the point
                col = side * k + rank[inner]        # position among the point's 2K rows
                xdata[i, :, 1 + col] = normal[inner]
                row_lo[3 * n + i * 2 * k + col] = offset[inner]
                gap = offset[inner] - np.einsum('kd,kd->k', normal[inner], ref[i])
                soft[i[gap > soft_above]] = True
        row_hi[2 * n:3 * n] = np.where(soft, np.inf, 0.0)
        q = np.concatenate([(self._fixed_q - 2.0 * self.b * ref).reshape(-1),
                            np.full(n, self.penalty)])
        _update(self._solver, q, row_lo, row_hi, self._data.reshape(-1))
        solver = self._solver
        if self._fresh:
            solver.warm_start(x=np.concatenate([ref.reshape(-1), np.zeros(n)]))
            self._fresh = False
        res = solver.solve(raise_error=False)
        status = str(res.info.status)
        z = np.array(res.x, dtype=float)
        ok = (res.info.status_val == osqp.SolverStatus.OSQP_SOLVED and z.shape == (3 * n,)
              and bool(np.all(np.isfinite(z))))
        if z.shape == (3 * n,):
            x = z[:2 * n].reshape(n, 2)
            self.slack = np.maximum(z[2 * n:], 0.0)
        else:
            x = np.full((n, 2), np.nan)
            self.slack = np.zeros(n)
        obj = float('nan')
        if ok:
            obj = self.objective(x, ref)
        return QPSolution(x, status, ok, obj, int(res.info.iter))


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
