"""The outcome of one plan: a status, and a path only when the status is ok."""
from dataclasses import dataclass, field
import enum
from typing import List, Optional

import numpy as np


class Status(str, enum.Enum):
    """Why a plan ended. Only OK carries a path."""

    OK = 'ok'
    START_IN_COLLISION = 'start_in_collision'
    GOAL_IN_COLLISION = 'goal_in_collision'
    NO_PATH = 'no_path'                # start and goal lie in different free components
    NOT_CONVERGED = 'not_converged'    # iteration limit or time budget, and no safe iterate
    SOLVER_FAILED = 'solver_failed'    # OSQP failed or returned non-finite numbers

    def __str__(self):
        return self.value


@dataclass
class PlanResult:
    """
    What :func:`cfs_planner.core.planner.plan` returns.

    ``path`` is an (M, 2) array from start to goal (start, interior points, goal) when
    ``status`` is OK, and an empty (0, 2) array otherwise. An OK path has passed the exact
    shapely check: every segment against every obstacle inflated by the robot radius, and
    the bounds.
    """

    status: Status
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    length: float = float('nan')
    iterations: int = 0
    costs: List[float] = field(default_factory=list)   # objective after each iteration
    time_s: float = 0.0
    reason: str = ''                                   # one readable sentence, always set
    converged: bool = False                            # the stop rule fired (not a limit)
    initial_path: Optional[np.ndarray] = None          # the first reference, for pictures

    @property
    def ok(self) -> bool:
        """Tell whether the result carries a collision-free path."""
        return self.status is Status.OK
