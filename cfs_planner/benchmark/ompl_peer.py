"""
OMPL on a map: RRTConnect with ``simplifySolution``, and BIT* with a time budget.

OMPL is what a ROS/MoveIt user reaches for next; PyPI has its Python wheels (``ompl``
2.0.1, nanobind API). The state space is the map's extent; a state is valid when its
distance to every blocked square (exactly) and to the extent's edges is at least
:func:`~cfs_planner.benchmark.grid_peers.move_threshold` of the radius and OMPL's motion
step, so every straight motion OMPL checks at that step keeps the radius. The checker is a
Python callable, as a Python user would write it: a cell lookup answers far from obstacles,
an exact look at the nearby blocked squares answers near them.
"""
import math
import time
from typing import Optional, Tuple

from cfs_planner.benchmark.grid_peers import Grid, move_threshold, SQRT2
import numpy as np

PLANNERS = ('rrtconnect', 'bitstar')


def available() -> Tuple[bool, str]:
    """Return (True, '') when ``ompl`` imports, else (False, why)."""
    try:
        from ompl import base, geometric, util  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means unavailable
        return False, f'ompl is not installed ({type(exc).__name__}: {exc})'
    return True, ''


class PointChecker:
    """Exact clearance test of a point against a grid's blocked squares and edges."""

    def __init__(self, grid: Grid, clear: np.ndarray, threshold: float):
        self.grid = grid
        self.clear = clear
        self.threshold = float(threshold)
        self.res = float(grid.resolution)
        self.x0, self.y0 = (float(v) for v in grid.origin)
        self.h, self.w = grid.blocked.shape
        self.extent = grid.extent
        # clear[] is a lower bound on a centre's distance, conservative by < 0.21 cells.
        self.slack = (SQRT2 / 2.0 - 0.5) * self.res
        self.window = int(math.ceil(self.threshold / self.res)) + 1

    def __call__(self, x: float, y: float) -> bool:
        """Tell whether (x, y) keeps the threshold from every blocked square and edge."""
        t = self.threshold
        min_x, min_y, max_x, max_y = self.extent
        if x - min_x < t or max_x - x < t or y - min_y < t or max_y - y < t:
            return False
        res = self.res
        col = int((x - self.x0) / res)
        row = int((y - self.y0) / res)
        c = float(self.clear[row, col])
        off = math.hypot(x - (self.x0 + (col + 0.5) * res), y - (self.y0 + (row + 0.5) * res))
        if c - off >= t:
            return True
        if c + self.slack + off < t:
            return False
        return bool(self._exact(x, y, row, col) >= t)

    def _exact(self, x, y, row, col) -> float:
        k = self.window
        r0, r1 = max(row - k, 0), min(row + k + 1, self.h)
        c0, c1 = max(col - k, 0), min(col + k + 1, self.w)
        rows, cols = np.nonzero(self.grid.blocked[r0:r1, c0:c1])
        if len(rows) == 0:
            return math.inf
        res = self.res
        cx = self.x0 + (cols + c0 + 0.5) * res
        cy = self.y0 + (rows + r0 + 0.5) * res
        dx = np.maximum(np.abs(cx - x) - res / 2.0, 0.0)
        dy = np.maximum(np.abs(cy - y) - res / 2.0, 0.0)
        return float(np.sqrt(np.min(dx * dx + dy * dy)))


class OmplPeer:
    """One OMPL planner on one map; :meth:`plan` runs it on a start/goal pair."""

    def __init__(self, grid: Grid, clear: np.ndarray, radius: float, planner: str,
                 budget: float, seed: int = 1):
        if planner not in PLANNERS:
            raise ValueError(f'planner: one of {", ".join(PLANNERS)}, got {planner!r}')
        from ompl import util as ou
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(seed)         # only takes effect before OMPL's first random draw
        self.grid = grid
        self.planner = planner
        self.budget = float(budget)
        self.step = grid.resolution / 2.0
        self.checker = PointChecker(grid, clear, move_threshold(radius, self.step))

    def plan(self, start, goal) -> Tuple[Optional[np.ndarray], float, str]:
        """Return (path or None, seconds: set-up, solve and simplification, OMPL's status)."""
        from ompl import base as ob, geometric as og
        t0 = time.perf_counter()
        space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        min_x, min_y, max_x, max_y = self.grid.extent
        bounds.setLow(0, min_x)
        bounds.setLow(1, min_y)
        bounds.setHigh(0, max_x)
        bounds.setHigh(1, max_y)
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        check = self.checker
        ss.setStateValidityChecker(lambda s: check(s[0], s[1]))
        si = ss.getSpaceInformation()
        si.setStateValidityCheckingResolution(self.step / space.getMaximumExtent())
        a, b = space.allocState(), space.allocState()
        a[0], a[1] = float(start[0]), float(start[1])
        b[0], b[1] = float(goal[0]), float(goal[1])
        ss.setStartAndGoalStates(a, b)
        if self.planner == 'bitstar':
            ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
            ss.setPlanner(og.BITstar(si))
        else:
            ss.setPlanner(og.RRTConnect(si))
        status = ss.solve(self.budget)
        exact = ss.haveExactSolutionPath()
        if exact and self.planner == 'rrtconnect':
            ss.simplifySolution()
        path = None
        if exact:
            p = ss.getSolutionPath()
            path = np.array([[p.getState(i)[0], p.getState(i)[1]]
                             for i in range(p.getStateCount())])
        return path, time.perf_counter() - t0, status.asString()
