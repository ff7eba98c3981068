"""
OSQP through its extension: set-up and updates without the public wrapper's overhead.

With the pinned osqp 1.1.3 the public ``OSQP()`` and ``update`` re-check and convert what
this project already builds in OSQP's form, several times the cost of the C calls on small
problems; these two functions call the extension directly and fall back to the public way
for anything they do not know. Re-check them when osqp is bumped.
"""
import numpy as np
import osqp
import scipy.sparse as sp

OSQP_INFTY = float(osqp.constant('OSQP_INFTY'))
# The public solve method, to tell it from a replaced one.
_PUBLIC_SOLVE = osqp.OSQP.solve


class Csc:
    """
    A CSC matrix as the arrays OSQP's extension reads (``data``, ``indices``, ``indptr``).

    Making a scipy matrix checks and converts its arrays (tens of microseconds each, a
    plan's set-up made four); the extension reads these attributes of any object.
    Indices are kept as int32 (OSQP's integer); :meth:`tocsc` gives the scipy matrix.
    """

    __slots__ = ('data', 'indices', 'indptr', 'shape', 'nnz')

    def __init__(self, data, indices, indptr, shape):
        self.data = data
        self.indices = np.asarray(indices, dtype=np.int32)
        self.indptr = np.asarray(indptr, dtype=np.int32)
        self.shape = (int(shape[0]), int(shape[1]))
        self.nnz = int(self.indptr[-1])

    def tocsc(self) -> sp.csc_matrix:
        """Return the matrix as a scipy CSC matrix (the same arrays)."""
        return sp.csc_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def _scipy(matrix):
    return matrix.tocsc() if isinstance(matrix, Csc) else matrix


def _ext_csc(ext, matrix, dtype):
    """Return the extension's CSC of a :class:`Csc` or scipy matrix."""
    if isinstance(matrix, Csc):
        if dtype == np.float64:
            try:
                return ext.CSC(matrix)
            except TypeError:      # an extension that wants other arrays: through scipy
                pass
        matrix = matrix.tocsc()
    return ext.CSC(matrix.astype(dtype, copy=False))


def update(solver, q, lower, upper, ax, px=None, finite=False):
    """
    Update q, l, u (always together: osqp 1.x drops a lone l or u), A's and P's values.

    ``px`` None keeps P; new values of both matrices in one call cost one factorisation.
    ``finite``: the bounds are already within OSQP's infinity (not clipped again).

    ``OSQP.update`` looks its infinity constant up through an import on every call, which
    costs more than the update; with the pinned osqp 1.1.3 the extension object is called
    directly (bounds clipped to OSQP's infinity first), and the public method otherwise.
    """
    ext = getattr(solver, '_solver', None)
    if ext is None or not hasattr(ext, 'update_data_vec'):
        if px is None:
            solver.update(q=q, l=lower, u=upper, Ax=ax)
        else:
            solver.update(q=q, l=lower, u=upper, Ax=ax, Px=px)
        return
    if not finite:
        lower, upper = np.maximum(lower, -OSQP_INFTY), np.minimum(upper, OSQP_INFTY)
    ext.update_data_vec(q, lower, upper)           # (q, l, u, P_x, P_i, A_x, A_i)
    ext.update_data_mat(px, None, ax, None)


def solve_once(solver) -> tuple:
    """
    Solve once; return ``(status_val, status, iterations, x, y)``.

    ``OSQP.solve`` gathers every field of the solver's info and both infeasibility
    certificates into new namespaces on every call (7 us; a map's later plan solves once).
    With the pinned osqp 1.1.3 and its own method the extension solves directly and only
    what the planner reads is read; otherwise (another osqp, or a method replaced, as the
    tests replace it to make OSQP fail) the public way.
    """
    ext = getattr(solver, '_solver', None)
    if type(solver).solve is _PUBLIC_SOLVE and hasattr(ext, 'solution'):
        ext.solve()
        info, solution = ext.info, ext.solution
        return info.status_val, str(info.status), int(info.iter), solution.x, solution.y
    res = solver.solve(raise_error=False)
    info = res.info
    return info.status_val, str(info.status), int(info.iter), res.x, res.y


def setup(P, q, A, lower, upper, settings) -> osqp.OSQP:
    """
    Return an OSQP solver set up for ``P`` (upper triangle), ``q``, ``A``, ``l``, ``u``.

    ``P`` and ``A`` are scipy CSC matrices or :class:`Csc`.

    ``OSQP()`` picks its algebra by trying to import the CUDA and MKL backends on every
    construction, and ``setup`` checks and converts matrices this module already builds in
    OSQP's form (CSC, sorted indices, P upper triangular); together several times the cost
    of the C set-up itself. With the pinned osqp 1.1.3 the builtin algebra is named and the
    extension's solver is made directly, as ``setup`` would (bounds clipped to OSQP's
    infinity); otherwise, or for a setting the extension does not know, the public way.
    """
    solver = osqp.OSQP(algebra='builtin')
    ext = getattr(solver, 'ext', None)
    known = getattr(getattr(ext, 'OSQPSettings', None), '__dict__', {})
    direct = (ext is not None and hasattr(ext, 'OSQPSolver') and hasattr(ext, 'CSC')
              and hasattr(solver, 'raises_error') and all(k in known for k in settings))
    if not direct:
        solver.setup(_scipy(P), q, _scipy(A), lower, upper, **settings)
        return solver
    dtype = getattr(solver, '_dtype', np.float64)
    m, n = A.shape
    solver.m, solver.n = m, n
    options = ext.OSQPSettings()
    ext.osqp_set_default_settings(options)
    for key, value in settings.items():
        setattr(options, key, value)
    solver.settings = options
    solver._solver = solver.raises_error(
        ext.OSQPSolver, _ext_csc(ext, P, dtype), q.astype(dtype, copy=False),
        _ext_csc(ext, A, dtype),
        np.maximum(lower, -OSQP_INFTY).astype(dtype, copy=False),
        np.minimum(upper, OSQP_INFTY).astype(dtype, copy=False), m, n, options)
    return solver
