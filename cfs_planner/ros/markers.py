"""
The node's RViz markers, built from core values as arrays and serialised with numpy.

Two MarkerArrays, each DELETEALL first and then one LINE_LIST per group of outlines, so
ten thousand obstacles stay a handful of markers:

- :func:`static_markers`, for ``~/static_markers``: the static layers (the scene file's
  obstacles and the map's) and their convex pieces or circles. They change with a new map
  or scene file only, so the node sends them then, not after every plan: on Nav2's depot
  they are some 15,000 points.
- :func:`plan_markers`, for ``~/markers`` after every plan: the obstacles from the
  ``obstacles`` topic and their pieces or circles, the path, the start and the goal.

Outlines are every ring of a polygon, holes included. The points go into the message as
arrays (:mod:`cfs_planner.ros.marker_wire`), never as one Python object each.
"""
from typing import List, Optional, Sequence, Tuple

from cfs_planner.core.obstacles.model import build_obstacle_model
from cfs_planner.ros.convert import IDENTITY, Quat
from cfs_planner.ros.marker_wire import DELETEALL, marker_array_bytes, MarkerSpec
import numpy as np
import shapely

# Marker colours (r, g, b, a).
_COLOURS = {
    'static': (0.35, 0.35, 0.35, 1.0),
    'obstacles': (0.85, 0.15, 0.15, 1.0),
    'pieces': (1.0, 0.6, 0.0, 0.8),
    'circles': (1.0, 0.6, 0.0, 0.35),
    'path': (0.1, 0.7, 0.2, 1.0),
    'start': (0.1, 0.3, 0.9, 1.0),
    'goal': (0.9, 0.7, 0.0, 1.0),
}
_COLOURS['static_pieces'] = _COLOURS['pieces']
_COLOURS['static_circles'] = _COLOURS['circles']
_LINE_WIDTH = 0.04
# visualization_msgs/Marker's types used here.
ARROW, SPHERE, LINE_STRIP, LINE_LIST = 0, 2, 4, 5
_CIRCLE_SIDES = 16
_CLEAR = MarkerSpec(action=DELETEALL, orientation=(0.0, 0.0, 0.0, 0.0))


def outline_edges(obstacles: Sequence) -> np.ndarray:
    """Return the (2E, 2) endpoints of every edge of every ring of ``obstacles``."""
    if not len(obstacles):
        return np.zeros((0, 2))
    parts = shapely.get_parts(np.array([ob.polygon for ob in obstacles], dtype=object))
    rings = shapely.get_rings(parts)
    coords, index = shapely.get_coordinates(rings, return_index=True)
    same = index[:-1] == index[1:]            # each ring is closed: its last point repeats
    return np.stack([coords[:-1][same], coords[1:][same]], axis=1).reshape(-1, 2)


def piece_edges(model, keep: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return the edges of the kept pieces (two or more vertices) and of the kept circles.

    ``keep`` (P,) selects pieces of ``model``; a piece of one vertex and a radius is a
    circle, drawn as a 16-gon.
    """
    counts, radii, vertices = model.counts, model.radii, model.vertices
    polys = keep & (counts >= 2)
    v = vertices[polys]
    c = counts[polys][:, None]
    k = np.arange(vertices.shape[1])[None, :]
    real = np.broadcast_to(k < c, v.shape[:2])
    nxt = np.where(k + 1 < c, k + 1, 0)
    ends = np.take_along_axis(v, np.broadcast_to(nxt[:, :, None], v.shape), axis=1)
    pieces = np.stack([v[real], ends[real]], axis=1).reshape(-1, 2)
    discs = keep & (counts == 1) & (radii > 0)
    t = np.linspace(0.0, 2.0 * np.pi, _CIRCLE_SIDES, endpoint=False)
    ring = np.column_stack([np.cos(t), np.sin(t)])
    around = vertices[discs, 0][:, None, :] + radii[discs][:, None, None] * ring[None]
    circles = np.stack([around, np.roll(around, -1, axis=1)], axis=2).reshape(-1, 2)
    return pieces, circles


def _lines(ns: str, edges: np.ndarray, z: float, kind: int = LINE_LIST,
           width: float = _LINE_WIDTH) -> MarkerSpec:
    points = np.column_stack([edges, np.full(len(edges), z)])
    return MarkerSpec(ns, 0, kind, scale=(width, 0.0, 0.0), color=_COLOURS[ns],
                      points=points)


def _outlines(out: List[MarkerSpec], names, obstacles, model, keep) -> None:
    edges = outline_edges(obstacles)
    if len(edges):
        out.append(_lines(names[0], edges, 0.0))
    if model is not None and keep.any():
        for ns, e in zip(names[1:], piece_edges(model, keep)):
            if len(e):
                out.append(_lines(ns, e, 0.01))


def _owned_by(model, obstacles) -> np.ndarray:
    if model is None:
        return np.zeros(0, dtype=bool)
    ids = np.fromiter((ob.id for ob in obstacles), dtype=np.int64, count=len(obstacles))
    return np.isin(model.owner, ids)


def static_markers(static: Sequence, model=None) -> List[MarkerSpec]:
    """DELETEALL, the static obstacles' outlines and their pieces or circles in ``model``."""
    out = [_CLEAR]
    _outlines(out, ('static', 'static_pieces', 'static_circles'), static, model,
              _owned_by(model, static))
    return out


def marker_specs(obstacles: Sequence = (), model=None, path: Optional[np.ndarray] = None,
                 start: Optional[Sequence[float]] = None,
                 goal: Optional[Sequence[float]] = None,
                 goal_orientation: Optional[Quat] = None) -> List[MarkerSpec]:
    """DELETEALL, ``obstacles`` with their pieces or circles in ``model``, path, start, goal."""
    out = [_CLEAR]
    _outlines(out, ('obstacles', 'pieces', 'circles'), obstacles, model,
              _owned_by(model, obstacles))
    if path is not None and len(path):
        out.append(_lines('path', np.asarray(path, dtype=float).reshape(-1, 2), 0.02,
                          LINE_STRIP, 1.5 * _LINE_WIDTH))
    if start is not None:
        out.append(MarkerSpec('start', 0, SPHERE, position=(float(start[0]), float(start[1]),
                                                            0.0),
                              scale=(0.2, 0.2, 0.2), color=_COLOURS['start']))
    if goal is not None:
        out.append(MarkerSpec('goal', 0, ARROW, position=(float(goal[0]), float(goal[1]), 0.0),
                              orientation=tuple(goal_orientation or IDENTITY),
                              scale=(0.4, 0.08, 0.08), color=_COLOURS['goal']))
    return out


def obstacle_model(snap, scene):
    """
    Return the core's obstacle model of ``scene`` (a cache hit after its plan), and a warning.

    (None, None) without a scene; (None, why) when it cannot be built: the outlines and the
    path are then drawn without pieces.
    """
    if scene is None:
        return None, None
    try:
        return build_obstacle_model(scene, snap.settings.config), None
    except ValueError as err:
        return None, f'markers: no convex pieces: {err}'


def plan_markers(snap, model, path) -> List[MarkerSpec]:
    """Return the markers of a plan made from ``snap``: its topic obstacles and path."""
    return marker_specs(snap.dynamic, model, path, snap.start, snap.goal,
                        snap.goal_orientation)


class MarkerOutput:
    """
    The node's two marker topics: the plan's after every plan, the static layers' on change.

    ``~/static_markers`` goes out when the static layers, the frame or whether pieces
    could be built changed; ``~/markers`` after every plan.

    Called with the plan mutex held (one plan at a time), so it needs no lock of its own.
    """

    def __init__(self, plan_publisher, static_publisher):
        self._plan = plan_publisher
        self._static = static_publisher
        self._drawn = None     # (static version, with pieces, frame) last sent

    def publish(self, snap, outcome, sec: int, nanosec: int) -> Optional[str]:
        """Send the markers of a published plan; return a warning for the log, or None."""
        model, warning = obstacle_model(snap, outcome.scene)
        frame_id = snap.settings.frame_id
        drawn = (snap.static_version, model is not None, frame_id)
        if drawn != self._drawn:
            self._static.publish(marker_array_bytes(static_markers(snap.static, model),
                                                    frame_id, sec, nanosec))
            self._drawn = drawn
        self._plan.publish(marker_array_bytes(plan_markers(snap, model, outcome.path),
                                              frame_id, sec, nanosec))
        return warning

    def forget(self) -> None:
        """Send the static layers again with the next plan's markers."""
        self._drawn = None
