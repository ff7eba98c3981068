"""
The path objective of the QP: its quadratic form over the point sequence, and OSQP's P.

``a * sum w_i ||x_i - x_{i-1}||^2 + b * ||x - ref||^2 + c * sum ||x_{i+1} - 2 x_i +
x_{i-1}||^2`` per coordinate, banded (bandwidth 2); the start and goal are fixed.
"""
from functools import lru_cache

import numpy as np
import scipy.sparse as sp


def quadratic_bands(num_points: int, a: float, b: float, c: float,
                    weights=None) -> np.ndarray:
    """
    Bands of the per-coordinate quadratic form ``Q`` over the sequence (start, x, goal).

    The objective of one coordinate sequence ``z`` (length N + 2) without its linear
    reference part is ``z' Q z``; ``Q`` is symmetric with bandwidth 2 and includes ``b`` on
    the interior diagonal. ``weights`` (N + 1,) scale the length term of each segment
    (default 1). Returns ``bands`` (3, N + 2) with ``bands[o, i] = Q[i, i + o]`` (zero past
    the end).
    """
    n = num_points + 2
    bands = np.zeros((3, n))
    # a * sum w_i (z_{i+1} - z_i)^2
    aw = a if weights is None else a * np.asarray(weights, dtype=float).reshape(n - 1)
    bands[0, :-1] += aw
    bands[0, 1:] += aw
    bands[1, :-1] -= aw
    # c * sum (z_r - 2 z_{r+1} + z_{r+2})^2, r = 0 .. N - 1
    if c > 0 and num_points >= 1:
        w = (1.0, -2.0, 1.0)
        rows = n - 2
        for k in range(3):
            for o in range(3 - k):
                bands[o, k:k + rows] += c * w[k] * w[k + o]
    bands[0, 1:-1] += b
    return bands


@lru_cache(maxsize=32)
def _hessian_pattern(n: int):
    """
    Sparsity of :func:`upper_hessian` for ``n`` interior points, and where its values come from.

    Returns ``(indptr, indices, band, point)``: entry ``k`` holds ``2 * Q[point + o, ...]``,
    read as ``2 * bands[band[k], point[k] + 1]``. Cached: a plan changes only the values.
    """
    # Column of point i holds rows of points i - 2, i - 1, i (those that exist).
    offs = (2, 1, 0)
    counts = np.array([sum(1 for o in offs if i - o >= 0) for i in range(min(n, 3))]
                      + [3] * max(n - 3, 0), dtype=np.int64)
    per_col = np.repeat(counts, 2)
    indptr = np.concatenate([[0], np.cumsum(per_col)])
    indices = np.empty(indptr[-1], dtype=np.int64)
    band = np.empty(indptr[-1], dtype=np.int64)
    point = np.empty(indptr[-1], dtype=np.int64)
    for d in range(2):
        col = 2 * np.arange(n) + d
        pos = indptr[col].copy()
        for o in offs:
            i = np.arange(o, n)
            j = i - o                             # row point
            at = pos[i]
            indices[at] = 2 * j + d
            band[at] = o
            point[at] = j
            pos[i] += 1
    for a in (indptr, indices, band, point):
        a.setflags(write=False)
    return indptr, indices, band, point


@lru_cache(maxsize=32)
def _hessian_sources(n: int) -> np.ndarray:
    """Return where each value of :func:`upper_hessian` comes from in the flat bands."""
    _, _, band, point = _hessian_pattern(n)
    flat = band * (n + 2) + point + 1
    flat.setflags(write=False)
    return flat


def hessian_values(bands: np.ndarray) -> np.ndarray:
    """Return the values of :func:`upper_hessian` (its fixed order) without the matrix."""
    values = bands.reshape(-1).take(_hessian_sources(bands.shape[1] - 2))
    values *= 2.0
    return values


def hessian_pattern(num_points: int):
    """Return ``(indices, indptr)`` of :func:`upper_hessian` for ``num_points`` (read-only)."""
    indptr, indices, _, _ = _hessian_pattern(num_points)
    return indices, indptr


def hessian_arrays(bands: np.ndarray):
    """Return ``(data, indices, indptr)`` of :func:`upper_hessian` (the pattern read-only)."""
    indices, indptr = hessian_pattern(bands.shape[1] - 2)
    return hessian_values(bands), indices, indptr


def upper_hessian(bands: np.ndarray) -> sp.csc_matrix:
    """Return OSQP's P (upper triangle, CSC) of the interior points, interleaved coordinates."""
    n = bands.shape[1] - 2
    data, indices, indptr = hessian_arrays(bands)
    return sp.csc_matrix((data, indices.copy(), indptr.copy()), shape=(2 * n, 2 * n))


def banded_form(bands: np.ndarray, z: np.ndarray) -> float:
    """Return ``sum over coordinates of z' Q z`` for a whole sequence ``z`` (N + 2, 2)."""
    x, y = z[:, 0], z[:, 1]
    # Per band, the products of the two coordinates summed, then one dot with the band.
    value = float(bands[0] @ (x * x + y * y))
    value += 2.0 * float(bands[1, :-1] @ (x[:-1] * x[1:] + y[:-1] * y[1:]))
    value += 2.0 * float(bands[2, :-2] @ (x[:-2] * x[2:] + y[:-2] * y[2:]))
    return value


def path_objective(path: np.ndarray, ref: np.ndarray, a: float, b: float, c: float) -> float:
    """
    Return the objective of a whole path (M, 2) against a reference of the same shape.

    A term whose weight is zero is not computed (the CFS loop's own cost has no reference
    term, and with the length weights no squared lengths either).
    """
    path = np.asarray(path, dtype=float)
    value = 0.0
    if a:
        d1 = path[1:] - path[:-1]
        value += a * float(np.sum(d1 * d1))
    if b:
        value += b * float(np.sum((path[1:-1] - ref[1:-1]) ** 2))
    if c > 0 and path.shape[0] >= 3:
        d2 = path[2:] - 2.0 * path[1:-1] + path[:-2]
        value += c * float(np.sum(d2 * d2))
    return value
