"""
The planner node's rules, in plain Python: what it holds, when it plans, what it may publish.

:class:`World` holds the obstacles (static layers, such as the scene file's, and the
dynamic ones from the ``obstacles`` topic, keyed by id), the start, the goal and its
sequence number, and the change versions. It decides when a burst of changes has settled
(``plan_quiet_period``) or waited long enough (``plan_max_delay``) on the clock it is given:
the node passes its own ROS clock (nanoseconds), so coalescing follows ``use_sim_time``.
It takes the :class:`Snapshot` a plan is made from, rules whether the finished plan may be
published (:meth:`World.finish`), and whether a published plan must be withdrawn because
an obstacle received since crosses it, the robot's radius included (:meth:`World.withdrawal`).

No rclpy here: the node wires these rules to topics and timers, and the tests drive them
with a fake clock. Every method may be called from any thread (one internal lock; the
collision checks of :meth:`World.withdrawal` run outside it).
"""
from dataclasses import dataclass
import threading
from typing import Callable, Dict, Optional, Tuple, TYPE_CHECKING

from cfs_planner.core.maps.layer import MapLayer
from cfs_planner.core.scene import Bounds, Obstacle
from cfs_planner.ros.planning import collision, Point, Quat, Snapshot
import numpy as np

if TYPE_CHECKING:  # parameters.py needs rclpy for its descriptors; the rules do not
    from cfs_planner.ros.parameters import NodeSettings

NS_PER_S = 1_000_000_000
# The static layers: the scene_file parameter's polygons, and the latest map.
SCENE_LAYER = 'scene_file'
MAP_LAYER = 'map'
# A map's obstacles are numbered from here, beyond every (int32) id of the obstacles topic.
MAP_FIRST_ID = 2 ** 32
# Settled a little early: the node's wake timer fires on the same clock, within this (ns).
SETTLE_SLACK_NS = 500_000

_EMPTY = np.zeros((0, 2))


class NotReady(ValueError):
    """A plan was asked for before a start or a goal is known (the message says which)."""


class IdTaken(ValueError):
    """A topic obstacle used the id of a static obstacle."""


@dataclass(frozen=True)
class Verdict:
    """Whether a finished plan may be published, and why not."""

    publish: bool
    reason: str = ''


def same_map(a: Optional[MapLayer], b: Optional[MapLayer]) -> bool:
    """Tell whether two map layers are the same grid converted by the same rule."""
    if a is None or b is None:
        return a is b
    return a is b or (a.grid.fingerprint == b.grid.fingerprint
                      and a.allow_unknown == b.allow_unknown
                      and a.occupied_threshold == b.occupied_threshold)


def map_obstacles(layer: Optional[MapLayer]) -> Tuple[Obstacle, ...]:
    """Return the obstacles of a map layer as the World holds them (none for None)."""
    return () if layer is None else layer.obstacles(MAP_FIRST_ID)


class World:
    """The node's state and its rules; ``clock()`` gives the node's time in nanoseconds."""

    def __init__(self, settings: 'NodeSettings', clock: Callable[[], int]):
        self._clock = clock
        self._lock = threading.Lock()
        self._settings = settings
        self._layers: Dict[str, Tuple[Obstacle, ...]] = {SCENE_LAYER: settings.scene_obstacles}
        self._static_ids = frozenset(ob.id for ob in settings.scene_obstacles)
        self._dynamic: Dict[int, Obstacle] = {}
        self._start: Optional[Point] = None
        self._goal: Optional[Point] = None
        self._goal_orientation: Optional[Quat] = None
        self._goal_seq = 0
        self._version = 0            # bumped by every change that calls for a plan
        self._planned_version = 0    # the version the last snapshot was taken at
        self._first_change: Optional[int] = None   # ns of the first unplanned change
        self._last_change = 0
        # The newest change's arrival in the node (ns) and, when it is a map, the time its
        # conversion took: a plan's age as it goes out counts from there.
        self._newest_change = 0
        self._newest_conversion: Optional[float] = None
        self._static_version = 0
        self._added_during_plan: Dict[int, Obstacle] = {}
        self._added_since_check: Dict[int, Obstacle] = {}
        self._published = _EMPTY
        self._warm: Optional[np.ndarray] = None
        self._map: Optional[MapLayer] = None
        self._map_bounds: Optional[Bounds] = None
        if settings.scene_map is not None:
            self._put_map(settings.scene_map, settings.bounds)

    # ---- what it holds ----------------------------------------------------------------

    @property
    def settings(self) -> 'NodeSettings':
        """Return the settings plans are made with."""
        return self._settings

    @property
    def bounds(self) -> Bounds:
        """Return the planning region: the held map's, else the settings' bounds."""
        return self._map_bounds or self._settings.bounds

    @property
    def map_layer(self) -> Optional[MapLayer]:
        """Return the map layer held (its grid and polygons), or None."""
        return self._map

    @property
    def start(self) -> Optional[Point]:
        """Return the current pose (the start of the next plan), or None."""
        return self._start

    @property
    def goal(self) -> Optional[Point]:
        """Return the newest goal, or None."""
        return self._goal

    @property
    def obstacles(self) -> Dict[int, Obstacle]:
        """Return a copy of the dynamic obstacles, by id."""
        with self._lock:
            return dict(self._dynamic)

    @property
    def static_obstacles(self) -> Tuple[Obstacle, ...]:
        """Return every static layer's obstacles."""
        with self._lock:
            return self._static()

    def layer(self, name: str) -> Tuple[Obstacle, ...]:
        """Return the obstacles of the static layer ``name`` (empty when there is none)."""
        with self._lock:
            return self._layers.get(name, ())

    def obstacle_count(self) -> int:
        """Count the static and dynamic obstacles together."""
        with self._lock:
            return sum(len(v) for v in self._layers.values()) + len(self._dynamic)

    def is_static_id(self, oid: int) -> bool:
        """Tell whether ``oid`` is a static obstacle's (topic obstacles may not take it)."""
        return oid in self._static_ids

    @property
    def planned(self) -> bool:
        """Tell whether every change so far is in the last snapshot taken."""
        with self._lock:
            return self._version == self._planned_version

    @property
    def version(self) -> int:
        """Count the changes that called for a plan."""
        return self._version

    @property
    def published(self) -> np.ndarray:
        """Return the path that went out last (empty after a failure or a withdrawal)."""
        return self._published

    def backlog(self) -> Tuple[int, int]:
        """Count the obstacles awaiting the withdrawal check and the end of the plan."""
        with self._lock:
            return len(self._added_since_check), len(self._added_during_plan)

    # ---- changes (each returns True when it calls for a plan) --------------------------

    def put_obstacle(self, obstacle: Obstacle) -> bool:
        """Add or replace a dynamic obstacle by id; False when it is the same again."""
        if obstacle.id in self._static_ids:
            raise IdTaken(f'obstacle {obstacle.id}: the id belongs to a static obstacle')
        with self._lock:
            old = self._dynamic.get(obstacle.id)
            if old is not None and old.polygon.equals_exact(obstacle.polygon, 0.0):
                return False
            self._dynamic[obstacle.id] = obstacle
            self._added_during_plan[obstacle.id] = obstacle
            self._added_since_check[obstacle.id] = obstacle
            self._touch()
            return True

    def remove_obstacle(self, oid: int) -> bool:
        """Remove a dynamic obstacle; False when the id is not held."""
        with self._lock:
            if self._dynamic.pop(oid, None) is None:
                return False
            self._added_during_plan.pop(oid, None)
            self._added_since_check.pop(oid, None)
            self._touch()
            return True

    def clear_obstacles(self) -> int:
        """Drop every dynamic obstacle (the static layers stay); return how many."""
        with self._lock:
            count = len(self._dynamic)
            self._dynamic.clear()
            self._added_during_plan.clear()
            self._added_since_check.clear()
            if count:
                self._touch()
            return count

    def set_start(self, xy: Point, plan: bool = True) -> bool:
        """Move the current pose; with ``plan`` False (odometry) it waits for the next plan."""
        with self._lock:
            self._start = (float(xy[0]), float(xy[1]))
            if plan:
                self._touch()
            return plan

    def set_goal(self, xy: Point, orientation: Optional[Quat] = None) -> bool:
        """Set a new goal: it supersedes the previous one, also a plan running for it."""
        with self._lock:
            self._goal = (float(xy[0]), float(xy[1]))
            self._goal_orientation = orientation
            self._goal_seq += 1
            self._touch()
            return True

    def clashes(self, settings: 'NodeSettings') -> list:
        """Ids of dynamic obstacles that the scene layer of ``settings`` would take."""
        ids = {ob.id for ob in settings.scene_obstacles}
        with self._lock:
            return sorted(ids & self._dynamic.keys())

    def apply_settings(self, settings: 'NodeSettings') -> list:
        """Plan with ``settings`` from now on; return the dynamic ids its static layer took."""
        with self._lock:
            previous, self._settings = self._settings, settings
            taken = self._set_layer(SCENE_LAYER, settings.scene_obstacles)
            if settings.scene_map is not previous.scene_map:   # a scene file was read
                if settings.scene_map is not None:
                    self._put_map(settings.scene_map, settings.bounds)
                elif self._map is previous.scene_map:   # the old file's map goes with it
                    self._put_map(None)
            self._warm = None  # a different problem: do not warm-start from the old plan
            self._touch()
            return taken

    def set_map(self, layer: Optional[MapLayer], bounds: Optional[Bounds] = None,
                arrived_ns: Optional[int] = None, conversion_s: Optional[float] = None,
                obstacles: Optional[Tuple[Obstacle, ...]] = None) -> bool:
        """
        Replace the map layer (None drops it); False when it is the same map again.

        The planning region becomes ``bounds``, by default the map's extent. ``arrived_ns``
        (the clock's) is when the map reached the node, before ``conversion_s`` seconds of
        converting it: the plan's ``changed_ns`` counts from there. ``obstacles`` are
        :func:`map_obstacles` of ``layer`` when the caller made them (and timed them as
        part of the conversion); else they are made here, outside the lock.
        """
        if same_map(layer, self._map):
            return False
        if obstacles is None:
            obstacles = map_obstacles(layer)
        with self._lock:
            if same_map(layer, self._map):
                return False
            self._put_map(layer, bounds, obstacles)
            self._warm = None
            self._touch(arrived_ns, conversion_s)
            return True

    def set_layer(self, name: str, obstacles: Tuple[Obstacle, ...]) -> list:
        """Replace the static layer ``name``; return the dynamic ids it took (they go)."""
        with self._lock:
            taken = self._set_layer(name, tuple(obstacles))
            self._touch()
            return taken

    # ---- when to plan -----------------------------------------------------------------

    def ready(self) -> bool:
        """Tell whether a start and a goal are known."""
        return self._start is not None and self._goal is not None

    def due(self) -> bool:
        """Tell whether an unplanned change has settled or waited ``plan_max_delay``."""
        with self._lock:
            if self._version == self._planned_version or not self.ready():
                return False
            now = self._clock()
            quiet = int(self._settings.quiet_period * NS_PER_S)
            settled = now - self._last_change >= quiet - SETTLE_SLACK_NS
            first = self._first_change if self._first_change is not None else now
            overdue = now - first >= int(self._settings.max_delay * NS_PER_S)
            return settled or overdue

    def quiet_left_ns(self) -> int:
        """Return how long until the changes have been quiet ``plan_quiet_period`` (ns)."""
        with self._lock:
            quiet = int(self._settings.quiet_period * NS_PER_S)
            return quiet - (self._clock() - self._last_change)

    # ---- planning and publishing ------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """Take what the next plan needs and mark every change so far planned."""
        with self._lock:
            if self._start is None:
                raise NotReady('no start yet: publish start_pose, initialpose or odom')
            if self._goal is None:
                raise NotReady('no goal yet: publish goal_pose')
            self._planned_version = self._version
            self._first_change = None
            self._added_during_plan.clear()
            return Snapshot(self._goal_seq, self._start, self._goal, self._goal_orientation,
                            self.bounds, self._static(), tuple(self._dynamic.values()),
                            self._settings, self._warm, self._newest_change or None,
                            self._newest_conversion, self._static_version)

    def query(self, start: Optional[Point], goal: Point) -> Snapshot:
        """
        Take a snapshot for a plan between ``start`` (None: the current pose) and ``goal``.

        For a one-off answer (GetPlan): nothing is marked planned, and it may not be
        passed to :meth:`finish`.
        """
        with self._lock:
            start = self._start if start is None else start
            if start is None:
                raise NotReady('no start given and no current pose yet')
            return Snapshot(-1, tuple(start), tuple(goal), None, self.bounds, self._static(),
                            tuple(self._dynamic.values()), self._settings, None,
                            static_version=self._static_version)

    def finish(self, snap: Snapshot, path: np.ndarray) -> Verdict:
        """
        Rule whether the plan made from ``snap`` may be published, and record it if so.

        Dropped when a newer goal arrived meanwhile, or when an obstacle received during
        the plan comes within the robot radius of it (its replan is already due).
        """
        with self._lock:
            if self._goal_seq != snap.goal_seq:
                return Verdict(False, 'superseded by a newer goal before the plan was '
                               'published')
            late = tuple(self._added_during_plan.values())
            if len(path) and late:
                problem = collision(path, late, snap.start, snap.goal, snap.settings,
                                    snap.bounds)
                if problem is not None:
                    self._added_since_check.update(self._added_during_plan)
                    return Verdict(False, f'superseded by a new obstacle: {problem}')
            self._published = path
            self._added_since_check.clear()   # the late ones, if any, were checked above
            if len(path):
                self._warm = path
            return Verdict(True)

    def withdrawal(self) -> Optional[str]:
        """
        Withdraw the published plan if an obstacle received since crosses it.

        Returns the reason (the plan is then empty until the next one), or None.
        """
        with self._lock:
            added = tuple(self._added_since_check.values())
            self._added_since_check.clear()
            path, start, goal = self._published, self._start, self._goal
            settings, bounds = self._settings, self.bounds
        if not added or len(path) == 0:
            return None
        problem = collision(path, added, start, goal, settings, bounds)
        if problem is None:
            return None
        with self._lock:
            if self._published is not path:   # a newer plan was published meanwhile
                return None
            self._published = _EMPTY
        return problem

    # ---- internals (lock held) --------------------------------------------------------

    def _put_map(self, layer: Optional[MapLayer], bounds: Optional[Bounds] = None,
                 obstacles: Optional[Tuple[Obstacle, ...]] = None) -> None:
        self._map = layer
        self._map_bounds = None if layer is None else (bounds or layer.grid.extent)
        self._set_layer(MAP_LAYER, map_obstacles(layer) if obstacles is None else obstacles)

    def _static(self) -> Tuple[Obstacle, ...]:
        return tuple(ob for layer in self._layers.values() for ob in layer)

    def _set_layer(self, name: str, obstacles: Tuple[Obstacle, ...]) -> list:
        self._layers[name] = obstacles
        self._static_version += 1
        self._static_ids = frozenset(ob.id for layer in self._layers.values() for ob in layer)
        taken = sorted(self._static_ids & self._dynamic.keys())
        for oid in taken:   # arrived between validation and now: the static layer wins
            del self._dynamic[oid]
            self._added_during_plan.pop(oid, None)
            self._added_since_check.pop(oid, None)
        return taken

    def _touch(self, arrived_ns: Optional[int] = None,
               conversion_s: Optional[float] = None) -> None:
        now = self._clock()
        self._version += 1
        if self._first_change is None:
            self._first_change = now
        self._last_change = now
        if arrived_ns is None:
            self._newest_change, self._newest_conversion = now, None
        elif arrived_ns >= self._newest_change:
            self._newest_change = min(int(arrived_ns), now)
            self._newest_conversion = conversion_s
        # else a change that arrived during the conversion stays the newest
