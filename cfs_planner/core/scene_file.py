"""
Scene files: the YAML form of a planning problem shared by tests, command line and node.

The format::

    frame_id: map                                # optional, default 'map'
    map: ../maps/depot.yaml                      # optional: a map_server map (see below)
    allow_unknown: false                         # optional, with map: unknown cells free?
    bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}  # required without map
    start: [0.0, 0.0]                            # required by load_scene
    goal: [10.0, 0.0]                            # required by load_scene
    robot_radius: 0.0                            # optional, default 0
    name: seed                                   # optional, default the file's stem
    obstacles:                                   # optional, default none
      - {id: 1, points: [[2, 0], [3, 4], [4, 4], [5, 0]]}   # id optional: index + 1

``map`` names a map_server YAML, relative to the scene file's folder. Its blocked cells
(occupied, and unknown unless ``allow_unknown``) become obstacles (see
:mod:`cfs_planner.core.maps`), numbered after the largest id of the file's own
``obstacles``, which add to them; ``bounds`` defaults to the map's extent. A map is read
through a :class:`~cfs_planner.core.maps.layer.MapCache` when one is given, so that
several scenes on one map convert it once.

:func:`load_scene_file` reads a file where start, goal and radius are optional (the node's
static map); :func:`load_scene` requires start and goal and returns a validated
:class:`~cfs_planner.core.scene.Scene`. Every problem raises
:class:`~cfs_planner.core.scene.SceneError` with one line naming the file, the field
(``obstacles[2].points``, ``bounds.min``) and the problem. Unknown keys are errors (they
are usually typos), and so are duplicate keys.
No ROS here.
"""
from dataclasses import dataclass, field
import difflib
import json
import math
import os
import re
from typing import Any, Mapping, Optional, Tuple

from cfs_planner.core.maps.layer import MapCache, MapLayer
from cfs_planner.core.scene import Bounds, make_obstacle, Obstacle, Point, Scene, SceneError, \
    try_make_obstacles
from cfs_planner.core.yaml_file import load_yaml_text, one_line, read_yaml

TOP_KEYS = ('frame_id', 'map', 'allow_unknown', 'bounds', 'start', 'goal', 'robot_radius',
            'name', 'obstacles')
BOUNDS_KEYS = ('min', 'max')
OBSTACLE_KEYS = ('id', 'points')
_PLAIN = (int, float)   # number types read without further checks (bool is not one)


@dataclass(frozen=True)
class SceneFile:
    """
    What a scene file holds; start, goal, radius and frame are None when absent.

    ``obstacles`` are the file's own polygons; with a ``map``, ``map_file`` is its path,
    ``map_layer`` the grid and its polygons, ``map_obstacles`` those polygons as Obstacles
    (ids after the own ones) and ``map_time_s`` the seconds spent reading and converting
    the map for this file (0 when a cache had it).
    """

    source: str
    bounds: Bounds
    obstacles: Tuple[Obstacle, ...]
    start: Optional[Point] = None
    goal: Optional[Point] = None
    robot_radius: Optional[float] = None
    frame_id: Optional[str] = None
    name: Optional[str] = None
    map_file: Optional[str] = None
    allow_unknown: bool = False
    map_layer: Optional[MapLayer] = field(default=None, compare=False)
    map_obstacles: Tuple[Obstacle, ...] = field(default=(), compare=False)
    map_time_s: float = field(default=0.0, compare=False)

    @property
    def all_obstacles(self) -> Tuple[Obstacle, ...]:
        """Return the map's obstacles, then the file's own."""
        return self.map_obstacles + self.obstacles

    def to_scene(self, start=None, goal=None, robot_radius=None) -> Scene:
        """Build a validated Scene; arguments override the file's start, goal and radius."""
        start = self.start if start is None else start
        goal = self.goal if goal is None else goal
        for what, value in (('start', start), ('goal', goal)):
            if value is None:
                raise SceneError(f'{self.source}: {what}: missing field '
                                 f'(expected {what}: [x, y])')
        radius = self.robot_radius if robot_radius is None else robot_radius
        try:
            return Scene(self.bounds, start, goal, self.all_obstacles,
                         0.0 if radius is None else radius,
                         self.frame_id or 'map', self.name)
        except SceneError as err:
            raise SceneError(f'{self.source}: {err}') from None


def _type_name(value) -> str:
    if value is None:
        return 'nothing (null)'
    return {bool: 'a boolean', str: 'a string', list: 'a list', dict: 'a mapping',
            int: 'an integer', float: 'a number'}.get(type(value), type(value).__name__)


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


class _Reader:
    """Checks one parsed document, naming fields relative to the file."""

    def __init__(self, source: str, folder: Optional[str] = '.',
                 maps: Optional[MapCache] = None):
        self.source = source
        self._folder = folder   # None: the folder of ``source`` (found when a map needs it)
        self.maps = maps

    @property
    def folder(self) -> str:
        """Return the folder a ``map:`` path is relative to."""
        if self._folder is None:
            self._folder = os.path.dirname(os.path.abspath(self.source))
        return self._folder

    def error(self, where: str, problem: str) -> SceneError:
        return SceneError(one_line(f'{self.source}: {where}: {problem}' if where
                                   else f'{self.source}: {problem}'))

    def mapping(self, value, where: str, keys) -> Mapping:
        if not isinstance(value, dict):
            raise self.error(where, f'expected a mapping, got {_type_name(value)} '
                                    f'{_short(value)}')
        for key in value:
            if key not in keys:
                close = difflib.get_close_matches(str(key), keys, n=1)
                hint = f'did you mean {close[0]}? ' if close else ''
                raise self.error(f'{where}.{key}' if where else str(key),
                                 f'unknown key ({hint}allowed: {", ".join(keys)})')
        return value

    def number(self, value, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(where, f'expected a number, got {_type_name(value)} '
                                    f'{_short(value)}')
        x = float(value)
        if not math.isfinite(x):
            raise self.error(where, f'must be a finite number, got {x}')
        return x

    def point(self, value, where: str) -> Point:
        if not isinstance(value, (list, tuple)) or len(value) != 2:
            raise self.error(where, f'expected [x, y], got {_type_name(value)} {_short(value)}')
        return (self.number(value[0], f'{where}[0]'), self.number(value[1], f'{where}[1]'))

    def bounds(self, value) -> Bounds:
        data = self.mapping(value, 'bounds', BOUNDS_KEYS)
        for key in BOUNDS_KEYS:
            if key not in data:
                raise self.error(f'bounds.{key}', 'missing field (expected bounds: '
                                                  '{min: [x, y], max: [x, y]})')
        lo = self.point(data['min'], 'bounds.min')
        hi = self.point(data['max'], 'bounds.max')
        for axis, name in ((0, 'x'), (1, 'y')):
            if not lo[axis] < hi[axis]:
                raise self.error('bounds', f'min {name} ({lo[axis]:g}) must be below max '
                                           f'{name} ({hi[axis]:g})')
        try:
            return Bounds(lo[0], lo[1], hi[0], hi[1])
        except SceneError as err:  # huge coordinates
            raise self.error('bounds', str(err).replace('bounds ', '', 1)) from None

    def obstacle_input(self, value, index: int):
        """Return ``(id, points)`` of an obstacle entry, its fields checked."""
        where = f'obstacles[{index}]'
        data = self.mapping(value, where, OBSTACLE_KEYS)
        oid = data.get('id', index + 1)
        if isinstance(oid, bool) or not isinstance(oid, int):
            raise self.error(f'{where}.id', f'expected an integer, got {_type_name(oid)} '
                                            f'{_short(oid)}')
        if not -2 ** 31 <= oid < 2 ** 31:
            raise self.error(f'{where}.id', f'must fit in 32 bits (as ROS message ids do), '
                                            f'got {oid}')
        if 'points' not in data:
            raise self.error(f'{where}.points', 'missing field (expected points: '
                                                '[[x, y], [x, y], [x, y], ...])')
        raw = data['points']
        if not isinstance(raw, list):
            raise self.error(f'{where}.points', f'expected a list of [x, y], got '
                                                f'{_type_name(raw)} {_short(raw)}')
        points = []
        for k, p in enumerate(raw):
            # Two plain numbers as the common case, without the field names made for errors.
            if type(p) is list and len(p) == 2 and type(p[0]) in _PLAIN \
                    and type(p[1]) in _PLAIN:
                x, y = float(p[0]), float(p[1])
                if math.isfinite(x) and math.isfinite(y):
                    points.append((x, y))
                    continue
            points.append(self.point(p, f'{where}.points[{k}]'))
        return oid, points

    def polygon(self, oid, points, index: int, repair: bool) -> Obstacle:
        """Return the Obstacle of checked fields (:func:`make_obstacle`, errors named)."""
        where = f'obstacles[{index}]'
        try:
            return make_obstacle(oid, points, repair=repair)
        except SceneError as err:
            text = str(err)
            match = re.match(r'obstacle -?\d+ vertex (\d+): (.*)', text)
            if match:
                raise self.error(f'{where}.points[{match.group(1)}]', match.group(2)) from None
            problem = re.sub(r'^obstacle -?\d+: ', '', text)
            raise self.error(f'{where}.points (id {oid})', problem) from None

    def map_layer(self, data):
        """Return (map path, allow_unknown, layer, seconds), or Nones without ``map``."""
        value = data.get('map')
        allow = data.get('allow_unknown')
        if allow is not None and not isinstance(allow, bool):
            raise self.error('allow_unknown', f'expected true or false, got '
                                              f'{_type_name(allow)} {_short(allow)}')
        if value is None:
            if allow is not None:
                raise self.error('allow_unknown', 'only means something with map')
            return None, False, None, 0.0
        if not isinstance(value, str) or not value.strip():
            raise self.error('map', f'expected the path of a map_server YAML, got '
                                    f'{_type_name(value)} {_short(value)}')
        path = os.path.normpath(os.path.join(self.folder, os.path.expanduser(value)))
        if not os.path.isfile(path):
            why = 'is a directory' if os.path.isdir(path) else 'no such file'
            raise self.error('map', f'{path}: {why}')
        maps = self.maps if self.maps is not None else MapCache(size=1)
        try:
            layer, seconds = maps.load(path, allow_unknown=bool(allow))
        except SceneError as err:
            raise self.error('map', str(err)) from None
        return path, bool(allow), layer, seconds

    def document(self, data, repair: bool) -> SceneFile:
        data = self.mapping(data, '', TOP_KEYS)
        map_file, allow_unknown, layer, seconds = self.map_layer(data)
        if 'bounds' in data:
            bounds = self.bounds(data['bounds'])
        elif layer is not None:
            bounds = layer.grid.extent
        else:
            raise self.error('bounds', 'missing field (expected bounds: '
                                       '{min: [x, y], max: [x, y]}, or a map)')
        start = goal = radius = frame = name = None
        if data.get('start') is not None:
            start = self.point(data['start'], 'start')
        if data.get('goal') is not None:
            goal = self.point(data['goal'], 'goal')
        for what, p in (('start', start), ('goal', goal)):
            if p is not None and not bounds.contains(p):
                raise self.error(what, f'[{p[0]:g}, {p[1]:g}] lies outside the bounds '
                                       f'min [{bounds.min_x:g}, {bounds.min_y:g}] '
                                       f'max [{bounds.max_x:g}, {bounds.max_y:g}]')
        if data.get('robot_radius') is not None:
            radius = self.number(data['robot_radius'], 'robot_radius')
            if radius < 0:
                raise self.error('robot_radius', f'must be >= 0, got {radius:g}')
        for key in ('frame_id', 'name'):
            value = data.get(key)
            if value is not None and (not isinstance(value, str) or not value.strip()):
                raise self.error(key, f'expected a non-empty string, got {_type_name(value)} '
                                      f'{_short(value)}')
        frame = data.get('frame_id')
        name = data.get('name')
        if name is None:
            name = _stem(self.source)
        raw = data.get('obstacles')
        if raw is None:
            raw = []
        if not isinstance(raw, list):
            raise self.error('obstacles', f'expected a list of {{id, points}}, got '
                                          f'{_type_name(raw)} {_short(raw)}')
        # Every entry's fields first (stopping at the first bad one), then their polygons
        # tested at once; errors still come in the order of the entries.
        entries, problem = [], None
        for index, item in enumerate(raw):
            try:
                entries.append(self.obstacle_input(item, index))
            except SceneError as err:
                problem = err
                break
        quick = try_make_obstacles(entries) if not repair else [None] * len(entries)
        obstacles = []
        first_index = {}
        for index, (entry, ob) in enumerate(zip(entries, quick)):
            if ob is None:
                ob = self.polygon(*entry, index, repair)
            if ob.id in first_index:
                raise self.error(f'obstacles[{index}].id',
                                 f'id {ob.id} is already used by obstacles[{first_index[ob.id]}]')
            first_index[ob.id] = index
            obstacles.append(ob)
        if problem is not None:
            raise problem
        map_obstacles = ()
        if layer is not None:
            first = max([ob.id for ob in obstacles if ob.id >= 0], default=0) + 1
            if first + len(layer.polygons) > 2 ** 31:
                raise self.error('obstacles', f"ids leave no room below 2**31 for the map's "
                                              f'{len(layer.polygons)} obstacles')
            map_obstacles = layer.obstacles(first)
        return SceneFile(self.source, bounds, tuple(obstacles), start, goal, radius, frame, name,
                         map_file, allow_unknown, layer, map_obstacles, seconds)


def _stem(source: str) -> str:
    base = os.path.basename(str(source))
    return os.path.splitext(base)[0] or base


def scene_file_from_dict(data: Any, source: str = '<scene>', repair: bool = False,
                         folder: Optional[str] = None,
                         maps: Optional[MapCache] = None) -> SceneFile:
    """
    Check a parsed document (start, goal and radius optional); raise SceneError.

    A ``map:`` path is relative to ``folder`` (default: the folder of ``source``).
    """
    return _Reader(str(source), folder, maps).document(data, repair)


def scene_from_dict(data: Any, source: str = '<scene>', repair: bool = False,
                    folder: Optional[str] = None, maps: Optional[MapCache] = None) -> Scene:
    """Build a validated Scene from a parsed document (start and goal required)."""
    return scene_file_from_dict(data, source, repair, folder, maps).to_scene()


def load_scene_file(path, repair: bool = False, maps: Optional[MapCache] = None) -> SceneFile:
    """Read a scene file where start, goal and radius may be absent (a static map)."""
    data = read_yaml(path, 'a mapping with bounds (or map), start, goal, obstacles')
    return scene_file_from_dict(data, str(path), repair, maps=maps)


def load_scene(path, repair: bool = False, maps: Optional[MapCache] = None) -> Scene:
    """Read a scene file into a validated Scene (start and goal required)."""
    return load_scene_file(path, repair, maps).to_scene()


def _ring(ob: Obstacle):
    poly = ob.polygon
    if poly.geom_type != 'Polygon' or len(poly.interiors) > 0:
        raise SceneError(f'obstacle {ob.id}: a {poly.geom_type} with holes or several parts '
                         f'(a repaired ring) has no scene-file form')
    return [[float(x), float(y)] for x, y in list(poly.exterior.coords)[:-1]]


def scene_to_dict(scene: Scene) -> dict:
    """Turn the scene into a plain document (floats, lists): the inverse of scene_from_dict."""
    data = {
        'frame_id': scene.frame_id,
        'bounds': {'min': [scene.bounds.min_x, scene.bounds.min_y],
                   'max': [scene.bounds.max_x, scene.bounds.max_y]},
        'start': [float(scene.start[0]), float(scene.start[1])],
        'goal': [float(scene.goal[0]), float(scene.goal[1])],
        'robot_radius': float(scene.robot_radius),
        'obstacles': [{'id': int(ob.id), 'points': _ring(ob)} for ob in scene.obstacles],
    }
    if scene.name:
        data['name'] = scene.name
    return data


def _flow(value) -> str:
    if isinstance(value, list):
        return '[' + ', '.join(_flow(v) for v in value) + ']'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        plain = re.fullmatch(r'[A-Za-z_][A-Za-z0-9_./-]*', value) is not None
        if plain and load_yaml_text(value) == value:
            return value
        return json.dumps(value)  # a JSON string is a YAML double-quoted scalar
    return str(value)


def dump_scene(scene: Scene, path, comment: Optional[str] = None) -> None:
    """Write the scene as a scene file (one obstacle per line, floats written exactly)."""
    data = scene_to_dict(scene)
    lines = [f'# {line}' if line else '#' for line in (comment or '').splitlines()]
    if 'name' in data:
        lines.append(f'name: {_flow(data["name"])}')
    lines += [
        f'frame_id: {_flow(data["frame_id"])}',
        f'bounds: {{min: {_flow(data["bounds"]["min"])}, max: {_flow(data["bounds"]["max"])}}}',
        f'start: {_flow(data["start"])}',
        f'goal: {_flow(data["goal"])}',
        f'robot_radius: {_flow(data["robot_radius"])}',
    ]
    if data['obstacles']:
        lines.append('obstacles:')
        lines += [f'  - {{id: {ob["id"]}, points: {_flow(ob["points"])}}}'
                  for ob in data['obstacles']]
    else:
        lines.append('obstacles: []')
    with open(path, 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(lines) + '\n')
