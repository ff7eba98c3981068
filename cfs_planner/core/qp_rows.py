"""
The fixed sparsity of the QP's constraints: rows per interior point, with and without slacks.

:class:`cfs_planner.core.qp.PathQP` keeps the pattern of OSQP's ``A`` fixed while only its
values change: every interior point owns a number of half-plane rows (its capacity),
unused ones inactive. The problem comes in two forms over the same rows: the soft one, with
one slack per point that relaxes its half-planes (a reference that violates them), and the
hard one, whose slacks are all fixed at zero: it keeps only the first, so that its bound
row is always active (OSQP prints a line when it polishes without any active row). The
soft form's variables, rows and stored entries extend the hard one's (the other slack
columns and rows come last), so the hard form's arrays are prefixes of the soft form's and
one set of arrays serves both.
"""
from dataclasses import dataclass

from cfs_planner.core.osqp_backend import Csc
import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class Rows:
    """
    The constraint pattern of ``n`` interior points with ``capacity[i]`` half-plane rows each.

    Variables ``[x_1, y_1, ..., x_N, y_N]`` (hard) and then ``s_1 .. s_N`` (soft). Rows: the
    2N coordinate boxes, the half-plane rows of point 1, point 2, ... (``first_row[i]`` the
    first of point i), then (soft) the N slack bounds. Column by column (CSC), x and y hold
    their box row and their point's half-plane rows (the normal goes at ``xptr[i] + r`` and
    ``yptr[i] + r`` for point i's r-th row), a slack its point's half-plane rows and its own
    bound row (all ones). ``data`` holds the values with every normal zero; the hard form
    is the first ``2N + 1`` columns, ``hard_rows`` rows and ``hard_entries`` entries.
    """

    n: int
    capacity: np.ndarray
    first_row: np.ndarray
    hard_rows: int
    rows: int
    indptr: np.ndarray
    indices: np.ndarray
    xptr: np.ndarray
    yptr: np.ndarray
    data: np.ndarray
    hard_entries: int

    def matrix(self, data: np.ndarray, soft: bool) -> sp.csc_matrix:
        """Return ``A`` of one form with the values ``data`` (of the soft form's length)."""
        n = self.n
        if soft:
            return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.rows, 3 * n))
        end = self.hard_entries
        return sp.csc_matrix((data[:end], self.indices[:end], self.indptr[:2 * n + 2]),
                             shape=(self.hard_rows, 2 * n + 1))

    def arrays(self, data: np.ndarray, soft: bool) -> Csc:
        """Return :meth:`matrix` as the arrays OSQP reads (no scipy matrix made)."""
        n = self.n
        if soft:
            return Csc(data, self.indices, self.indptr, (self.rows, 3 * n))
        end = self.hard_entries
        return Csc(data[:end], self.indices[:end], self.indptr[:2 * n + 2],
                   (self.hard_rows, 2 * n + 1))


def rows_for(n: int, capacity) -> Rows:
    """
    Return the :class:`Rows` of ``n`` points with ``capacity`` (N,) rows each (at least 1).

    ``capacity`` may be one int, the same for every point (a new problem's layout).
    """
    if isinstance(capacity, int) and n > 0:
        return _uniform_rows(n, max(capacity, 1))
    cap = np.maximum(np.asarray(capacity, dtype=np.int64).reshape(n), 1)
    ends = np.cumsum(cap)
    first = 2 * n + ends - cap
    slots = 2 * n + int(ends[-1])         # the rows before the slack bounds
    # Every column: its point's half-plane rows plus one more (a box row first, a slack
    # bound row last).
    per_col = np.empty(3 * n, dtype=np.int64)
    per_col[0:2 * n:2] = per_col[1:2 * n:2] = per_col[2 * n:] = cap + 1
    indptr = np.zeros(3 * n + 1, dtype=np.int64)
    np.cumsum(per_col, out=indptr[1:])
    # An entry's row is its place in the column plus where its point's rows begin (one
    # before, in a coordinate's column: its box row comes first); then the box rows and
    # the slack bound rows themselves.
    start = np.empty(3 * n, dtype=np.int64)
    start[0:2 * n:2] = start[1:2 * n:2] = first - 1
    start[2 * n:] = first
    indices = np.arange(indptr[-1], dtype=np.int64) + np.repeat(start - indptr[:-1], per_col)
    indices[indptr[:2 * n]] = np.arange(2 * n)
    indices[indptr[2 * n + 1:] - 1] = slots + np.arange(n)
    data = np.zeros(indptr[-1])
    data[indptr[:2 * n]] = 1.0           # the boxes
    data[indptr[2 * n]:] = 1.0           # a slack enters its point's rows and its bound
    return Rows(n=n, capacity=cap, first_row=first, hard_rows=slots + 1,
                rows=slots + n, indptr=indptr, indices=indices,
                xptr=indptr[0:2 * n:2] + 1, yptr=indptr[1:2 * n:2] + 1, data=data,
                hard_entries=int(indptr[2 * n + 1]))


def _uniform_rows(n: int, c: int) -> Rows:
    """
    Return :func:`rows_for` of ``c`` rows for every point, in closed form.

    Every column has ``c + 1`` entries: a coordinate's box row, then its point's rows; a
    slack's point's rows, then its bound row. The same arrays as the general form (its
    sums and repeats cost a new problem's set-up more than these rows).
    """
    per = c + 1
    slots = 2 * n + c * n
    indptr = np.arange(0, 3 * n * per + 1, per, dtype=np.int64)
    own = np.arange(2 * n, slots, dtype=np.int64).reshape(n, c)    # point i's rows
    block = np.empty((3 * n, per), dtype=np.int64)
    block[:2 * n, 0] = np.arange(2 * n)
    block[0:2 * n:2, 1:] = own
    block[1:2 * n:2, 1:] = own
    block[2 * n:, :c] = own
    block[2 * n:, c] = np.arange(slots, slots + n)
    data = np.zeros(3 * n * per)
    ones = data.reshape(3 * n, per)
    ones[:2 * n, 0] = 1.0              # the boxes
    ones[2 * n:] = 1.0                 # a slack enters its point's rows and its bound
    return Rows(n=n, capacity=np.full(n, c, dtype=np.int64),
                first_row=own[:, 0].copy(), hard_rows=slots + 1, rows=slots + n,
                indptr=indptr, indices=block.reshape(-1), xptr=indptr[0:2 * n:2] + 1,
                yptr=indptr[1:2 * n:2] + 1, data=data, hard_entries=(2 * n + 1) * per)
