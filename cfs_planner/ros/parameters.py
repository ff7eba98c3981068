"""
The planner node's parameters: the schema, and the settings they make, validated once.

A change is validated by building the whole :class:`NodeSettings` from the new values (the
scene file is read here, once per change that names it); the node's post-set callback then
applies the very object validation built (:class:`Validated`), so nothing is read or
checked twice. Doubles are declared with ``dynamic_typing`` so that an integer given for
one (``-p robot_radius:=1``, ``robot_radius: 1`` in a params file, ``ros2 param set ... 1``)
is accepted and stored as a double (:func:`coerce_parameters`), which rclpy's static
typing alone refuses; any other type is refused by the validation, naming the parameter.
"""
from dataclasses import dataclass
import math
import threading
from typing import Dict, Iterable, List, Optional, Tuple

from cfs_planner.core.config import INITIALIZATIONS, OBJECTIVES, OBSTACLE_MODELS, PlannerConfig
from cfs_planner.core.maps.grid import DEFAULT_OCCUPIED_THRESHOLD
from cfs_planner.core.maps.layer import MapLayer
from cfs_planner.core.path_density import NAV2_PATH_RESOLUTION
from cfs_planner.core.scene import Bounds, Obstacle, SceneError
from cfs_planner.core.scene_file import load_scene_file
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.parameter import Parameter

# Largest plan_quiet_period / plan_max_delay accepted (s).
MAX_DELAY = 60.0

# The planner's own defaults, so the node and the library cannot drift apart.
_DEFAULT = PlannerConfig()

# name: (default, description, range or None, descriptor extras). The range is checked by
# rclpy for values of the declared type and again by build_settings for all of them.
PARAMETERS = {
    'frame_id': ('map', 'Planning frame. Messages whose non-empty header.frame_id differs are '
                 'refused (no TF lookup); the Path and markers are stamped with it.', None, {}),
    'bounds': ([0.0, 0.0, 10.0, 6.0], 'The closed rectangle the robot stays in, [min_x, '
               'min_y, max_x, max_y] (m); min below max. Ignored when scene_file is set '
               "(the file's bounds are used) and while a map is held (its extent is).", None,
               {}),
    'scene_file': ('', 'Optional scene YAML (cfs_planner.core.scene_file format) giving the '
                   'bounds and static obstacles, and a map if it names one; they stay through '
                   '~/clear_obstacles. Its start, goal and robot_radius are ignored. Empty: '
                   'none.', None, {}),
    'robot_radius': (0.0, 'Radius of the disc robot (m).', (0.0, 100.0), {}),
    'num_waypoints': (_DEFAULT.num_waypoints, 'Interior waypoints between start and goal.',
                      (1, 10000), {}),
    'weight_length': (_DEFAULT.weight_length,
                      'Objective weight a of the path length term (> 0).', (0.0, 1e6), {}),
    'weight_reference': (_DEFAULT.weight_reference,
                         'Objective weight b of the distance to the reference path.',
                         (0.0, 1e6), {}),
    'weight_smoothness': (_DEFAULT.weight_smoothness,
                          'Objective weight c of the second differences (smoothness).',
                          (0.0, 1e6), {}),
    'obstacle_model': (_DEFAULT.obstacle_model,
                       'How obstacles enter the CFS loop: polygon (exact convex '
                       "pieces) or circle (the seed paper's circles).", None,
                       {'additional_constraints': 'one of ' + ', '.join(OBSTACLE_MODELS)}),
    'initialization': (_DEFAULT.initialization,
                       'Initial path: global (visibility graph, finds the way '
                       "around obstacles) or straight (the seed paper's straight line).", None,
                       {'additional_constraints': 'one of ' + ', '.join(INITIALIZATIONS)}),
    'objective': (_DEFAULT.objective,
                  "What each QP minimises: length (the segments' squared lengths weighted so "
                  "that the loop shortens the path) or squared (the seed paper's sum of "
                  'squared segment lengths).', None,
                  {'additional_constraints': 'one of ' + ', '.join(OBJECTIVES)}),
    'path_resolution': (NAV2_PATH_RESOLUTION,
                        'Longest segment of the published Path (m): points are added along '
                        'the planned segments after the optimisation, one map cell by '
                        "default as Nav2's planners return; 0 publishes the waypoints as "
                        'planned.', (0.0, 100.0), {}),
    'max_iterations': (_DEFAULT.max_iterations, 'CFS iterations (one QP each) per plan.',
                       (1, 10000), {}),
    'tolerance': (_DEFAULT.tolerance, 'Stop when the relative cost decrease falls below this.',
                  (0.0, 1.0), {}),
    'time_budget': (0.0, 'Time budget of one plan (s); 0 means none.', (0.0, 3600.0), {}),
    'plan_quiet_period': (0.05, 'Plan once no change has arrived for this long (s), so a '
                          'burst of messages gives one plan.', (0.0, MAX_DELAY), {}),
    'plan_max_delay': (0.5, 'Plan at the latest this long after the first unplanned change '
                       '(s), even while a storm of messages goes on.', (0.0, MAX_DELAY), {}),
    'publish_markers': (True, 'Publish ~/markers (RViz) after every plan, and '
                        '~/static_markers (the scene file and map outlines) when they change.',
                        None, {}),
    'occupied_threshold': (65, 'An occupancy grid cell at or above this value (1..100) is '
                           'an obstacle (maps from map_topic and ~/load_map).', (1, 100), {}),
    'allow_unknown': (False, 'Unknown cells (-1) of a map are free; by default they are '
                      'obstacles (maps from map_topic and ~/load_map).', None, {}),
    'map_topic': ('map', 'nav_msgs/OccupancyGrid topic (reliable, transient local) whose map '
                  'is a static layer; empty disables it. Read at start-up only.', None,
                  {'read_only': True}),
    'odom_topic': ('odom', 'nav_msgs/Odometry topic tracking the current pose (must be in '
                   'frame_id); empty disables it. Read at start-up only.', None,
                   {'read_only': True}),
    'obstacles_qos_depth': (100, 'Keep-last depth of the reliable obstacles subscription: the '
                            'largest burst absorbed while the node is busy. Read at start-up '
                            'only.', (1, 1000000), {'read_only': True}),
}


def _is_double(name: str) -> bool:
    default = PARAMETERS[name][0]
    return isinstance(default, float) or (isinstance(default, list)
                                          and all(isinstance(v, float) for v in default))


def descriptor(name: str) -> ParameterDescriptor:
    """Return the descriptor ``name`` is declared with (doubles dynamically typed)."""
    default, description, limits, extras = PARAMETERS[name]
    extras = dict(extras)
    if limits is not None and isinstance(default, float):
        extras['floating_point_range'] = [FloatingPointRange(
            from_value=float(limits[0]), to_value=float(limits[1]), step=0.0)]
    elif limits is not None:
        extras['integer_range'] = [IntegerRange(
            from_value=int(limits[0]), to_value=int(limits[1]), step=1)]
    # Dynamic typing is what lets an integer reach coerce_parameters (see the module text).
    return ParameterDescriptor(name=name, description=description,
                               dynamic_typing=_is_double(name), **extras)


def coerce_parameters(params: Iterable[Parameter]) -> List[Parameter]:
    """Return ``params`` with integers given to double parameters turned into doubles."""
    out = []
    for p in params:
        if p.name in PARAMETERS and _is_double(p.name):
            if p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            elif p.type_ == Parameter.Type.INTEGER_ARRAY:
                p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in p.value])
        out.append(p)
    return out


def declare(node) -> Dict[str, object]:
    """
    Declare every parameter on ``node`` and return their start-up values.

    Integers given for doubles are stored as doubles here, before the node registers its
    callbacks (so rclpy checks the range and nothing is validated twice). Raises ValueError
    naming the parameter when rclpy refuses one.
    """
    for name, (default, _, _, _) in PARAMETERS.items():
        node.declare_parameter(name, default, descriptor(name))
    current = [node.get_parameter(name) for name in PARAMETERS]
    fixed = [q for p, q in zip(current, coerce_parameters(current)) if q.type_ != p.type_]
    for p, result in zip(fixed, node.set_parameters(fixed) if fixed else []):
        if not result.successful:
            raise ValueError(f'{p.name}: {result.reason}')
    return {name: node.get_parameter(name).value for name in PARAMETERS}


@dataclass(frozen=True)
class NodeSettings:
    """Everything the parameters decide, validated together."""

    frame_id: str
    bounds: Bounds
    robot_radius: float
    config: PlannerConfig
    quiet_period: float
    max_delay: float
    publish_markers: bool
    scene_obstacles: Tuple[Obstacle, ...] = ()
    scene_file: str = ''
    scene_frame: str = ''   # the scene file's own frame_id, '' when it names none
    scene_map: Optional[MapLayer] = None   # the scene file's map, converted
    occupied_threshold: int = DEFAULT_OCCUPIED_THRESHOLD
    allow_unknown: bool = False


def _number(values, name: str) -> float:
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name}: expected a number, got {value!r}')
    value = float(value)
    limits = PARAMETERS[name][2]
    if not math.isfinite(value) or (limits and not limits[0] <= value <= limits[1]):
        where = f'[{limits[0]:g}, {limits[1]:g}]' if limits else 'finite'
        raise ValueError(f'{name}: must be in {where}, got {value}')
    return value


def _integer(values, name: str) -> int:
    value = values[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f'{name}: expected an integer, got {value!r}')
    lo, hi = PARAMETERS[name][2]
    if not lo <= value <= hi:
        raise ValueError(f'{name}: must be in [{lo}, {hi}], got {value}')
    return value


def _path_resolution(values) -> float:
    value = _number(values, 'path_resolution')
    if 0 < value < 1e-3:
        raise ValueError(f'path_resolution: must be 0 (off) or at least 0.001 m, got {value}')
    return value


def _bounds(values) -> Bounds:
    raw = values['bounds']
    try:
        raw = [float(v) for v in raw if not isinstance(v, bool)]
    except (TypeError, ValueError):
        raise ValueError(f'bounds: expected [min_x, min_y, max_x, max_y], got {raw!r}') from None
    if len(raw) != 4:
        raise ValueError(f'bounds: expected [min_x, min_y, max_x, max_y], got {raw}')
    try:
        return Bounds(*raw)
    except SceneError as err:
        raise ValueError(str(err)) from None


def build_settings(values: Dict[str, object],
                   previous: Optional[NodeSettings] = None) -> NodeSettings:
    """
    Build the settings from parameter values; raise ValueError naming the parameter.

    The scene file is read unless ``previous`` was built from the same file (pass None to
    read it again, as a change that names scene_file does).
    """
    frame_id = str(values['frame_id'])
    if not frame_id.strip('/'):
        raise ValueError('frame_id: must not be empty')
    frame_id = frame_id.lstrip('/')
    scene_file = str(values['scene_file'])
    static: Tuple[Obstacle, ...] = ()
    scene_frame, scene_map = '', None
    if scene_file and previous is not None and previous.scene_file == scene_file:
        bounds, static = previous.bounds, previous.scene_obstacles
        scene_frame, scene_map = previous.scene_frame, previous.scene_map
    elif scene_file:
        loaded = load_scene_file(scene_file, repair=True)
        bounds, static = loaded.bounds, tuple(loaded.obstacles)
        scene_frame = (loaded.frame_id or '').lstrip('/')
        scene_map = loaded.map_layer
    else:
        bounds = _bounds(values)
    if scene_frame and scene_frame != frame_id:
        raise ValueError(f'scene_file: {scene_file} is in frame {scene_frame!r}, '
                         f'but frame_id is {frame_id!r}')
    budget = _number(values, 'time_budget')
    try:
        config = PlannerConfig(
            num_waypoints=_integer(values, 'num_waypoints'),
            weight_length=_number(values, 'weight_length'),
            weight_reference=_number(values, 'weight_reference'),
            weight_smoothness=_number(values, 'weight_smoothness'),
            obstacle_model=str(values['obstacle_model']),
            initialization=str(values['initialization']),
            objective=str(values['objective']),
            max_iterations=_integer(values, 'max_iterations'),
            tolerance=_number(values, 'tolerance'),
            time_budget=budget if budget > 0 else None,
            path_resolution=_path_resolution(values),
        ).validate()
    except TypeError as err:
        raise ValueError(str(err)) from None
    return NodeSettings(frame_id, bounds, _number(values, 'robot_radius'), config,
                        _number(values, 'plan_quiet_period'), _number(values, 'plan_max_delay'),
                        bool(values['publish_markers']), static, scene_file, scene_frame,
                        scene_map, _integer(values, 'occupied_threshold'),
                        bool(values['allow_unknown']))


def settings_for_change(current: Dict[str, object], params,
                        settings: NodeSettings) -> NodeSettings:
    """
    Build the settings a change of ``params`` would make from the ``current`` values.

    A change that names scene_file reads the file again; any other keeps what ``settings``
    read. Raises ValueError naming the parameter.
    """
    values = dict(current)
    values.update({p.name: p.value for p in params})
    names = {p.name for p in params}
    return build_settings(values, None if 'scene_file' in names else settings)


def scene_file_summary(settings: NodeSettings) -> str:
    """Return the log line about the scene file's static obstacles ('' without one)."""
    if not settings.scene_file:
        return ''
    repaired = [ob.id for ob in settings.scene_obstacles if ob.repaired]
    return (f'scene_file {settings.scene_file}: bounds {settings.bounds.as_list()}, '
            f'{len(settings.scene_obstacles)} static obstacles'
            + (f' (repaired self-intersecting: {repaired})' if repaired else ''))


def _key(params) -> Tuple:
    return tuple((p.name, repr(p.value)) for p in params)


class Validated:
    """The settings the validate callback built, held for the post-set callback to apply."""

    def __init__(self):
        self._lock = threading.Lock()
        self._held: Optional[Tuple[Tuple, NodeSettings]] = None

    def hold(self, params, settings: NodeSettings) -> None:
        """Keep ``settings``, built for the change ``params``."""
        with self._lock:
            self._held = (_key(params), settings)

    def take(self, params) -> NodeSettings:
        """Return the settings built for ``params``; raise LookupError if there are none."""
        with self._lock:
            held, self._held = self._held, None
        if held is None or held[0] != _key(params):
            raise LookupError('no validated settings for this change')
        return held[1]
