"""Planner configuration: every knob of one CFS plan, validated in one place."""
from dataclasses import dataclass, fields
import math
from typing import Optional

from cfs_planner.core.cache import bounded_cache

OBSTACLE_MODELS = ('polygon', 'circle')
INITIALIZATIONS = ('global', 'straight')
OBJECTIVES = ('length', 'squared')

# Configs found valid (BoundedCache.check_once: by identity).
_valid_configs = bounded_cache('valid planner configs', 8)


@dataclass(frozen=True)
class PlannerConfig:
    """
    How to plan.

    The objective of each QP is ``a * sum w_i ||x_i - x_{i-1}||^2 + b * ||x - x_ref||^2
    + c * sum ||x_{i+1} - 2 x_i + x_{i-1}||^2`` with ``a = weight_length``,
    ``b = weight_reference`` and ``c = weight_smoothness``. With ``objective='squared'``
    (the seed's) every ``w_i`` is 1; with ``'length'`` ``w_i`` is the reference's mean
    spacing over its segment's length, so a path that stops moving minimises its length.
    """

    num_waypoints: int = 50            # interior points between start and goal
    weight_length: float = 1.0         # a
    weight_reference: float = 0.01     # b (proximal term: small keeps iterations few)
    weight_smoothness: float = 0.0     # c
    obstacle_model: str = 'polygon'    # 'polygon' (exact convex pieces) or 'circle' (the seed's)
    initialization: str = 'global'     # 'global' (visibility graph) or 'straight' (the seed's)
    max_iterations: int = 50           # CFS iterations (one QP each)
    tolerance: float = 1e-3            # stop when the relative cost decrease falls below this
    time_budget: Optional[float] = None  # seconds; None means no budget
    safety_margin: float = 1e-3        # planned clearance beyond the radius (absorbs QP tolerance)
    circle_max_edge: float = math.sqrt(2.0) / 2.0  # the seed's piece size for the circle model
    objective: str = 'length'          # 'length' (reweighted: shortest) or 'squared' (the seed's)
    # Metres: the returned path gets points added along its segments, after the CFS loop,
    # so that no segment is longer. None (or 0): the waypoints as planned. The node and the
    # command line on map scenes default to a map cell (0.05 m), as Nav2's planners return.
    path_resolution: Optional[float] = None

    def validate(self) -> 'PlannerConfig':
        """Raise ValueError naming the field and the problem; return self when valid."""
        # The config is frozen and its fields are numbers, strings or None: once valid, it
        # stays valid (a map's later plans pass the same object; the checks took 1 us).
        # By identity: an equal config may not be valid (50.0 == 50 waypoints).
        _valid_configs.check_once(self, PlannerConfig._check)
        return self

    def _check(self) -> None:
        """Raise ValueError naming the first bad field."""
        if not isinstance(self.num_waypoints, int) or isinstance(self.num_waypoints, bool):
            raise ValueError(f'num_waypoints: must be an integer, got {self.num_waypoints!r}')
        if not 1 <= self.num_waypoints <= 10000:
            raise ValueError(f'num_waypoints: must be in [1, 10000], got {self.num_waypoints}')
        for name in ('weight_length', 'weight_reference', 'weight_smoothness', 'tolerance',
                     'safety_margin', 'circle_max_edge'):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ValueError(f'{name}: must be a finite number >= 0, got {value!r}')
        if self.weight_length <= 0:
            raise ValueError(f'weight_length: must be > 0, got {self.weight_length}')
        if self.circle_max_edge <= 0:
            raise ValueError(f'circle_max_edge: must be > 0, got {self.circle_max_edge}')
        if self.obstacle_model not in OBSTACLE_MODELS:
            raise ValueError(f'obstacle_model: must be one of {", ".join(OBSTACLE_MODELS)}, '
                             f'got {self.obstacle_model!r}')
        if self.initialization not in INITIALIZATIONS:
            raise ValueError(f'initialization: must be one of {", ".join(INITIALIZATIONS)}, '
                             f'got {self.initialization!r}')
        if self.objective not in OBJECTIVES:
            raise ValueError(f'objective: must be one of {", ".join(OBJECTIVES)}, '
                             f'got {self.objective!r}')
        if (not isinstance(self.max_iterations, int) or isinstance(self.max_iterations, bool)
                or not 1 <= self.max_iterations <= 10000):
            raise ValueError(f'max_iterations: must be an integer in [1, 10000], '
                             f'got {self.max_iterations!r}')
        if self.time_budget is not None and (
                not isinstance(self.time_budget, (int, float))
                or not math.isfinite(self.time_budget) or self.time_budget <= 0):
            raise ValueError(
                f'time_budget: must be a number > 0 or None, got {self.time_budget!r}')
        if self.path_resolution is not None and (
                isinstance(self.path_resolution, bool)
                or not isinstance(self.path_resolution, (int, float))
                or not math.isfinite(self.path_resolution)
                or not (self.path_resolution == 0 or self.path_resolution >= 1e-3)):
            raise ValueError(f'path_resolution: must be None, 0 (off) or a number >= 0.001 '
                             f'(metres), got {self.path_resolution!r}')

    @classmethod
    def field_names(cls):
        """Names of all configuration fields, in declaration order."""
        return [f.name for f in fields(cls)]
