"""
One plan of the node, as plain Python: what it is made from, the core call, its outcome.

A :class:`Snapshot` is taken by :meth:`cfs_planner.ros.world.World.snapshot` (or
``query``); :func:`run_plan` plans from it with the core and never raises;
:func:`collision` is the exact check (the robot radius included) of a finished path against
obstacles that arrived since, used for the late-obstacle and the withdrawal rules. No rclpy.
"""
from dataclasses import dataclass, field
import time
from typing import Optional, Tuple, TYPE_CHECKING

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.planner import plan
from cfs_planner.core.result import PlanResult
from cfs_planner.core.scene import Bounds, Obstacle, Scene, SceneError
import numpy as np

if TYPE_CHECKING:  # parameters.py needs rclpy for its descriptors; planning does not
    from cfs_planner.ros.parameters import NodeSettings

Point = Tuple[float, float]
Quat = Tuple[float, float, float, float]
_EMPTY = np.zeros((0, 2))


@dataclass(frozen=True)
class Snapshot:
    """What one plan is made from."""

    goal_seq: int
    start: Point
    goal: Point
    goal_orientation: Optional[Quat]
    bounds: Bounds
    static: Tuple[Obstacle, ...]
    dynamic: Tuple[Obstacle, ...]
    settings: 'NodeSettings'
    warm_start: Optional[np.ndarray]
    changed_ns: Optional[int] = None   # the node's clock at the last change it accounts for
    # When that change is a new map: the time spent converting it (s), from its arrival.
    map_conversion_s: Optional[float] = None
    static_version: int = 0            # bumped whenever a static layer is replaced

    @property
    def obstacles(self) -> Tuple[Obstacle, ...]:
        """Return every obstacle the plan must avoid."""
        return self.static + self.dynamic


@dataclass(frozen=True)
class Outcome:
    """A finished plan: the core's result, or why there is none; the path to publish."""

    status: str
    reason: str
    path: np.ndarray
    elapsed_s: float
    result: Optional[PlanResult] = None
    scene: Optional[Scene] = None
    error: bool = field(default=False)   # the planner raised (a core bug)

    @property
    def ok(self) -> bool:
        """Tell whether the path has poses (it passed the core's exact check)."""
        return self.result is not None and self.result.ok


def run_plan(snap: Snapshot) -> Outcome:
    """Plan from ``snap`` with the core; never raises (a core exception is an outcome)."""
    settings = snap.settings
    began = time.monotonic()
    result = scene = None
    error = False
    try:
        scene = Scene(snap.bounds, snap.start, snap.goal, snap.obstacles,
                      settings.robot_radius, settings.frame_id)
        result = plan(scene, settings.config, warm_start=snap.warm_start)
        status, reason = str(result.status), result.reason
    except SceneError as err:
        status, reason = 'invalid_scene', str(err)
    except Exception as err:  # a core bug must not take the node down
        status, reason, error = 'planner_error', f'{type(err).__name__}: {err}', True
    path = result.path if result is not None and result.ok else _EMPTY
    return Outcome(status, reason, path, time.monotonic() - began, result, scene, error)


def collision(path, obstacles, start, goal, settings: 'NodeSettings',
              bounds: Bounds) -> Optional[str]:
    """Return why ``path`` comes within the robot radius of ``obstacles``, or None."""
    try:
        scene = Scene(bounds, start, goal, tuple(obstacles), settings.robot_radius,
                      settings.frame_id)
    except SceneError:  # the start or goal moved out of the bounds: check the path alone
        scene = Scene(bounds, path[0], path[-1], tuple(obstacles), settings.robot_radius,
                      settings.frame_id)
    return CollisionChecker(scene).first_collision(path)
