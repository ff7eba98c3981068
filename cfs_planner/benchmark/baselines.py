"""
The baselines a user would reach for, each behind one small interface.

* :class:`~cfs_planner.benchmark.seed_cvxpy.SeedCvxpy`: the seed paper's method as
  written, in cvxpy with Clarabel;
* :class:`~cfs_planner.benchmark.slsqp.Slsqp`: scipy's SLSQP on the original non-convex
  problem;
* :class:`~cfs_planner.benchmark.exact_vg.ExactVisibility`: the exact Euclidean shortest
  path among the polygons (extremitypathfinder's visibility graph).

Every method returns a :class:`MethodResult`; the runner judges its path with the same
exact check as the planner's. A method whose package is missing reports itself unavailable
(:meth:`Method.availability`) instead of failing.
"""
from dataclasses import dataclass, field
import importlib
from typing import Optional, Tuple

import numpy as np

# Added to the robot radius when growing obstacles: float noise of paths that run along
# the grown boundary (the exact check allows 1e-9).
GROW_NOISE = 1e-7


@dataclass
class MethodResult:
    """
    What one run of one method produced.

    ``claimed`` is the method's own word that it found a path (it may still collide);
    ``path`` is (M, 2) with start and goal, or None; ``status`` is the method's own status.
    """

    claimed: bool
    path: Optional[np.ndarray]
    status: str
    iterations: int = 0
    timed_out: bool = False
    extra: dict = field(default_factory=dict)


class TimeCap(Exception):
    """Raised inside a baseline when its per-scene time cap has run out."""


class Method:
    """A planning method under test."""

    name = 'method'
    label = 'method'
    requires: Tuple[str, ...] = ()
    time_cap: Optional[float] = None     # seconds per run; None: no cap
    repeats: Optional[int] = None        # None: the runner's default

    def availability(self) -> Tuple[bool, str]:
        """Return (True, '') when every required package imports, else (False, why)."""
        for module in self.requires:
            try:
                importlib.import_module(module)
            except Exception as exc:  # noqa: BLE001 - any import failure means unavailable
                return False, f'{module} is not installed ({type(exc).__name__}: {exc})'
        return True, ''

    def run(self, scene) -> MethodResult:
        """Plan on one scene."""
        raise NotImplementedError


def straight_points(scene, n: int) -> np.ndarray:
    """Start, ``n`` evenly spaced interior points, goal: (n + 2, 2)."""
    t = np.linspace(0.0, 1.0, n + 2)[:, None]
    return (1.0 - t) * np.asarray(scene.start) + t * np.asarray(scene.goal)


def inner_box(scene) -> Tuple[float, float, float, float]:
    """Return the bounds shrunk by the robot radius (where the robot centre may be)."""
    b, r = scene.bounds, scene.robot_radius
    return b.min_x + r, b.min_y + r, b.max_x - r, b.max_y - r
