"""
The pool of set-up QPs that later plans reuse (:data:`cfs_planner.core.qp.POOL`).

Keyed by the number of points, the weights and the OSQP settings: a plan with the same
configuration takes a problem whose OSQP solvers are set up and changes only its start,
goal and bounds.
"""
from collections import OrderedDict
import threading

import numpy as np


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

    def acquire(self, start, goal, num_points, a, b, c, lower, upper, settings=None):
        """Return a PathQP for these ends, size, weights and bounds (pooled or new)."""
        key = self._key(num_points, a, b, c, settings)
        qp = None
        with self._lock:
            free = self._free.get(key)
            if free:
                qp = free.pop()
                self._free.move_to_end(key)
        if qp is None:
            from cfs_planner.core.qp import PathQP   # qp makes the pool: no import cycle
            return PathQP(start, goal, num_points, a, b, c, lower, upper, settings=settings)
        qp.set_ends(start, goal)
        qp.lower = np.asarray(lower, dtype=float).reshape(2)
        qp.upper = np.asarray(upper, dtype=float).reshape(2)
        return qp

    def release(self, qp, settings=None):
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
