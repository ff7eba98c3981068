"""
The seed paper's method as written (sections III-V), in cvxpy with Clarabel.

The objective ``a * sum ||x_i - x_{i-1}|| + b * ||x - ref||`` (norms, not squares), the
seed's circles, one tangent half-plane per (point, circle), straight initialisation with
points moved vertically out of the circles, and the stop rule of
:mod:`cfs_planner.core.planner` (relative decrease of the optimal value below the
tolerance).
"""
import time
from typing import Optional

from cfs_planner.benchmark.baselines import inner_box, Method, MethodResult, straight_points
from cfs_planner.core.config import PlannerConfig
import numpy as np
import scipy.sparse


class SeedCvxpy(Method):
    """The seed paper's method as written, in cvxpy (Clarabel)."""

    name = 'seed_cvxpy'
    label = 'seed method in cvxpy (Clarabel)'
    requires = ('cvxpy', 'clarabel')

    def __init__(self, config: Optional[PlannerConfig] = None, time_cap: float = 20.0):
        self.config = (config or PlannerConfig(obstacle_model='circle',
                                               initialization='straight',
                                               objective='squared')).validate()
        self.time_cap = time_cap

    def circles(self, scene):
        """Return the seed's circles, centres (M, 2) and radii (M,), from the circle model."""
        from cfs_planner.core.obstacles.model import build_obstacle_model
        config = self.config
        if config.obstacle_model != 'circle':
            config = PlannerConfig(**{**config.__dict__, 'obstacle_model': 'circle'})
        model = build_obstacle_model(scene, config)
        return (np.asarray(model.vertices[:, 0, :], dtype=float).reshape(-1, 2),
                np.asarray(model.radii, dtype=float).reshape(-1))

    @staticmethod
    def seed_init(scene, n, centres, radii, clearance) -> np.ndarray:
        """Initialise as the seed does: a straight line, points moved vertically out of circles."""
        path = straight_points(scene, n)
        lo_x, lo_y, hi_x, hi_y = inner_box(scene)
        for i in range(1, n + 1):
            x, y = path[i]
            best = None
            for direction in (1.0, -1.0):
                yy = y
                for _ in range(10000):
                    d = np.hypot(centres[:, 0] - x, centres[:, 1] - yy) if len(radii) else []
                    inside = np.flatnonzero(d < radii + clearance) if len(radii) else []
                    if len(inside) == 0:
                        break
                    # jump to the far side of the highest (lowest) circle that holds the point
                    k = inside
                    dx = np.minimum(np.abs(centres[k, 0] - x), radii[k] + clearance)
                    half = np.sqrt(np.maximum((radii[k] + clearance) ** 2 - dx ** 2, 0.0))
                    yy = (np.max(centres[k, 1] + half) + 1e-9 if direction > 0
                          else np.min(centres[k, 1] - half) - 1e-9)
                if lo_y <= yy <= hi_y and (best is None or abs(yy - y) < abs(best - y)):
                    best = yy
            if best is not None:
                path[i, 1] = best
        path[:, 0] = np.clip(path[:, 0], lo_x, hi_x)
        return path

    def run(self, scene) -> MethodResult:
        """Iterate the seed's convex problem until its optimal value stops decreasing."""
        import cvxpy as cp
        t0 = time.perf_counter()
        cfg = self.config
        n = cfg.num_waypoints
        a, b = cfg.weight_length, cfg.weight_reference
        clearance = scene.robot_radius + cfg.safety_margin
        centres, radii = self.circles(scene)
        m = len(radii)
        ref = self.seed_init(scene, n, centres, radii, clearance)
        lo_x, lo_y, hi_x, hi_y = inner_box(scene)
        start = np.asarray(scene.start, dtype=float)
        goal = np.asarray(scene.goal, dtype=float)

        x = cp.Variable((n, 2))
        flat = cp.vec(x, order='C')          # [x_1, y_1, x_2, y_2, ...]
        full = cp.vstack([start[None, :], x, goal[None, :]])
        length = a * cp.sum(cp.norm(full[1:] - full[:-1], 2, axis=1))
        box = [x[:, 0] >= lo_x, x[:, 0] <= hi_x, x[:, 1] >= lo_y, x[:, 1] <= hi_y]
        rows = np.repeat(np.arange(n * m), 2)
        cols = (2 * np.repeat(np.arange(n), m)[:, None] + np.arange(2)[None, :]).reshape(-1)

        def tangents(points):
            """One tangent half-plane per (point, circle): n_ij . x_i >= n_ij . c_j + R_j."""
            diff = points[:, None, :] - centres[None, :, :]          # (n, m, 2)
            dist = np.linalg.norm(diff, axis=2)
            degenerate = dist < 1e-12
            diff[degenerate] = (0.0, 1.0)                            # the seed's vertical move
            dist[degenerate] = 1.0
            unit = diff / dist[:, :, None]
            off = np.einsum('nmk,mk->nm', unit, centres) + radii[None, :] + clearance
            matrix = scipy.sparse.csr_matrix((unit.reshape(-1), (rows, cols)),
                                             shape=(n * m, 2 * n))
            return matrix, off.reshape(-1)

        prev = None
        path = None
        status = 'not started'
        iterations = 0
        converged = False
        timed_out = False
        while iterations < cfg.max_iterations:
            left = self.time_cap - (time.perf_counter() - t0) if self.time_cap else None
            if left is not None and left <= 0:
                timed_out = True
                status = f'time cap {self.time_cap:g} s'
                break
            # the seed's problem, built afresh from the reference as CVX would be
            objective = length + b * cp.norm(flat - ref[1:-1].reshape(-1), 2)
            constraints = list(box)
            if m:
                matrix, off = tangents(ref[1:-1])
                constraints.append(matrix @ flat >= off)
            problem = cp.Problem(cp.Minimize(objective), constraints)
            opts = {'time_limit': max(left, 0.01)} if left is not None else {}
            try:
                problem.solve(solver=cp.CLARABEL, **opts)
            except cp.error.SolverError as exc:
                status = f'solver error: {exc}'
                break
            iterations += 1
            status = str(problem.status)
            if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
                path = None
                timed_out = status == 'user_limit'     # Clarabel's time limit (the cap)
                if timed_out:
                    status = f'time cap {self.time_cap:g} s (inside the solver)'
                break
            value = float(problem.value)
            ref = np.vstack([start[None, :], x.value, goal[None, :]])
            path = ref
            if prev is not None and prev - value <= cfg.tolerance * abs(prev):
                converged = True
                break
            prev = value
        claimed = path is not None and not timed_out
        return MethodResult(claimed=claimed, path=path if claimed else None, status=status,
                            iterations=iterations, timed_out=timed_out,
                            extra={'converged': converged, 'circles': m})
