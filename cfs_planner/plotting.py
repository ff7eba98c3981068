"""
Pictures of plans: the scene, the obstacle model the planner used, the reference and the path.

What the seed's pictures 1 to 6 show, in one figure: the bounds and the original obstacles,
their convex pieces (``polygon`` model) or enclosing circles (``circle`` model), the robot
radius as a translucent band along the path (and the obstacles grown by it, dotted), the
initial reference (dashed) and the resulting path with its waypoints, start and goal. A
scene on an occupancy-grid map draws the map (free white, occupied black, unknown blue-grey)
under its obstacle polygons.
Matplotlib only through its object API on the Agg canvas (no pyplot, no display, no global
state), so it is safe in a node or a thread. No ROS here.
"""
from dataclasses import dataclass
import math
import os
import textwrap
from typing import Iterable, Optional, Sequence

from cfs_planner.core.config import PlannerConfig
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, PathPatch, Polygon as PolygonPatch, Rectangle
from matplotlib.path import Path
import numpy as np
import shapely
from shapely.geometry.polygon import orient

OBSTACLE_FACE = '#8d99a6'
OBSTACLE_EDGE = '#2f3b48'
PIECE_EDGE = '#1f5fa8'
CIRCLE_FACE = '#6fa8dc'
REFERENCE = '#7a7a7a'
PATH = '#e8710a'
BAND = '#f6b26b'
START = '#2e9e44'
GOAL = '#c62828'


@dataclass
class Panel:
    """One plan for :func:`plot_plans`: a scene and its result, with optional extras."""

    scene: object
    result: object = None
    model: object = None
    title: Optional[str] = None
    config: Optional[PlannerConfig] = None
    grid: object = None


def _geometry_path(*geoms) -> Optional[Path]:
    """Return one matplotlib Path of (Multi)Polygons, holes included (drawn as holes)."""
    vertices, codes = [], []
    polygons = [p for g in geoms for p in getattr(g, 'geoms', [g])]
    for poly in polygons:
        if poly.is_empty or poly.geom_type != 'Polygon':
            continue
        poly = orient(poly, 1.0)  # exterior CCW, holes CW: the nonzero rule leaves holes empty
        for ring in [poly.exterior, *poly.interiors]:
            xy = np.asarray(ring.coords)
            if len(xy) < 3:
                continue
            vertices.extend(xy.tolist())
            codes.extend([Path.MOVETO] + [Path.LINETO] * (len(xy) - 2) + [Path.CLOSEPOLY])
    return Path(vertices, codes) if vertices else None


def _model_for(scene, model, config):
    if model is not None or not scene.obstacles:
        return model
    from cfs_planner.core.obstacle_model import build_obstacle_model
    return build_obstacle_model(scene, config or PlannerConfig())


def _path_array(path) -> np.ndarray:
    if path is None:
        return np.zeros((0, 2))
    array = np.asarray(path, dtype=float)
    return array.reshape(-1, 2) if array.size else np.zeros((0, 2))


def _status_text(result) -> str:
    if result is None:
        return 'scene only'
    status = getattr(result.status, 'value', str(result.status))
    parts = [status]
    if result.ok and math.isfinite(result.length):
        parts.append(f'length {result.length:.3f} m')
    parts.append(f'{result.iterations} iteration{"" if result.iterations == 1 else "s"}')
    parts.append(f'{result.time_s * 1e3:.1f} ms')
    return ', '.join(parts)


UNKNOWN_RGB = (200, 208, 216)
# Paths with more points than this are drawn without a marker per point (a dense output).
MAX_MARKED_POINTS = 150


def grid_image(grid) -> np.ndarray:
    """Return an RGB image (rows, cols, 3) of a GridMap, row 0 its lowest y."""
    data = np.asarray(grid.data)
    shade = np.clip(255.0 * (1.0 - data / 100.0), 0, 255).astype(np.uint8)
    rgb = np.repeat(shade[:, :, None], 3, axis=2)
    rgb[data < 0] = UNKNOWN_RGB
    return rgb


def draw_grid(ax, grid):
    """Draw a GridMap under the obstacles, in world coordinates."""
    e = grid.extent
    ax.imshow(grid_image(grid), origin='lower', extent=(e.min_x, e.max_x, e.min_y, e.max_y),
              interpolation='nearest', zorder=1.5)
    return PolygonPatch([[0, 0]], closed=True, facecolor='black', edgecolor='none',
                        label=f'map {grid.width} x {grid.height} cells of {grid.resolution:g} m')


def default_title(scene, result=None, config=None) -> str:
    """Return the title line(s) for a plan: scene, status, length, iterations and time."""
    head = f'{scene.name or "scene"}: {_status_text(result)}'
    lines = [head]
    if config is not None:
        lines.append(f'{config.obstacle_model} model, {config.initialization} initialisation, '
                     f'{config.num_waypoints} waypoints')
    if result is not None and not result.ok and result.reason:
        lines.append(textwrap.shorten(result.reason, 110, placeholder=' ...'))
    return '\n'.join(lines)


def draw_plan(ax, scene, result=None, model=None, title=None, config=None, legend=True,
              previous=None, grid=None):
    """
    Draw one plan on a matplotlib Axes; ``result`` None draws the scene alone.

    ``previous`` is an earlier plan ((M, 2) points) drawn faintly under this one, to show
    what a replan changed. ``grid`` is a GridMap drawn under the obstacles; over a map the
    convex pieces (hundreds) are drawn only when ``model`` is given.
    """
    model = _model_for(scene, model, config) if grid is None else model
    b = scene.bounds
    r = float(scene.robot_radius)
    handles = []

    # The area outside the bounds is shaded; the bounds are the closed rectangle.
    pad = 0.04 * max(b.max_x - b.min_x, b.max_y - b.min_y)
    ax.add_patch(Rectangle((b.min_x - pad, b.min_y - pad), b.max_x - b.min_x + 2 * pad,
                           b.max_y - b.min_y + 2 * pad, facecolor='#ececec', edgecolor='none',
                           zorder=0))
    ax.add_patch(Rectangle((b.min_x, b.min_y), b.max_x - b.min_x, b.max_y - b.min_y,
                           facecolor='white', edgecolor='black', linewidth=1.4, zorder=1))
    handles.append(Line2D([], [], color='black', linewidth=1.4, label='bounds'))
    if r > 0 and r < 0.5 * min(b.max_x - b.min_x, b.max_y - b.min_y):
        ax.add_patch(Rectangle((b.min_x + r, b.min_y + r), b.max_x - b.min_x - 2 * r,
                               b.max_y - b.min_y - 2 * r, facecolor='none', edgecolor='black',
                               linewidth=0.8, linestyle=':', zorder=2))

    if grid is not None:
        handles.append(draw_grid(ax, grid))
    if scene.obstacles:
        # Over a map the polygons are translucent, so that the cells show through.
        alpha = 0.85 if grid is None else 0.45
        path = _geometry_path(*(ob.polygon for ob in scene.obstacles))
        ax.add_patch(PathPatch(path, facecolor=OBSTACLE_FACE, edgecolor=OBSTACLE_EDGE,
                               linewidth=1.0 if grid is None else 0.6, alpha=alpha, zorder=2))
        handles.append(PolygonPatch([[0, 0]], closed=True, facecolor=OBSTACLE_FACE,
                                    edgecolor=OBSTACLE_EDGE, alpha=alpha, label='obstacles'))

    if r > 0 and scene.obstacles:
        grown = shapely.union_all([ob.polygon for ob in scene.obstacles]).buffer(r, quad_segs=16)
        path = _geometry_path(grown)
        if path is not None:
            ax.add_patch(PathPatch(path, facecolor='none', edgecolor=OBSTACLE_EDGE,
                                   linewidth=0.8, linestyle=':', zorder=2))
            handles.append(Line2D([], [], color=OBSTACLE_EDGE, linewidth=0.8, linestyle=':',
                                  label=f'obstacles and bounds grown by {r:g} m'))

    if model is not None and model.num_pieces:
        if model.kind == 'circle':
            for p in range(model.num_pieces):
                centre = model.piece(p)[0]
                ax.add_patch(Circle(centre, float(model.radii[p]), facecolor=CIRCLE_FACE,
                                    edgecolor=PIECE_EDGE, linewidth=0.7, alpha=0.25, zorder=3))
            handles.append(PolygonPatch([[0, 0]], closed=True, facecolor=CIRCLE_FACE,
                                        edgecolor=PIECE_EDGE, alpha=0.5,
                                        label=f'{model.num_pieces} enclosing circles'))
        else:
            rings = [model.piece(p) for p in range(model.num_pieces)]
            ax.add_collection(PolyCollection([r for r in rings if len(r) >= 3],
                                             facecolors='none', edgecolors=PIECE_EDGE,
                                             linewidths=0.7, linestyles='--', zorder=3))
            handles.append(Line2D([], [], color=PIECE_EDGE, linewidth=0.7, linestyle='--',
                                  label=f'{model.num_pieces} convex pieces'))

    before = _path_array(previous)
    if len(before):
        line, = ax.plot(before[:, 0], before[:, 1], color='#9a9a9a', linewidth=1.6,
                        alpha=0.8, zorder=4, label='previous plan')
        handles.append(line)

    initial = _path_array(getattr(result, 'initial_path', None))
    if len(initial):
        line, = ax.plot(initial[:, 0], initial[:, 1], color=REFERENCE, linestyle='--',
                        linewidth=1.2, marker='.', markersize=3, zorder=4,
                        label='initial reference')
        handles.append(line)

    path = _path_array(getattr(result, 'path', None))
    if len(path):
        if r > 0:
            band = shapely.LineString(path).buffer(r, quad_segs=16) if len(path) > 1 \
                else shapely.Point(path[0]).buffer(r)
            band_path = _geometry_path(band)
            if band_path is not None:
                ax.add_patch(PathPatch(band_path, facecolor=BAND, edgecolor='none',
                                       alpha=0.35, zorder=4))
                handles.append(PolygonPatch([[0, 0]], closed=True, facecolor=BAND, alpha=0.5,
                                            label=f'robot (radius {r:g} m)'))
        marker = 'o' if len(path) <= MAX_MARKED_POINTS else None
        line, = ax.plot(path[:, 0], path[:, 1], color=PATH, linewidth=2.0, marker=marker,
                        markersize=2.8, zorder=5, label=f'path ({len(path)} points)')
        handles.append(line)
    elif r > 0:
        for point in (scene.start, scene.goal):
            ax.add_patch(Circle(point, r, facecolor=BAND, edgecolor='none', alpha=0.35,
                                zorder=4))

    start, = ax.plot(*scene.start, marker='o', markersize=9, color=START,
                     markeredgecolor='black', linestyle='none', zorder=6, label='start')
    goal, = ax.plot(*scene.goal, marker='*', markersize=14, color=GOAL,
                    markeredgecolor='black', linestyle='none', zorder=6, label='goal')
    handles += [start, goal]

    ax.set_xlim(b.min_x - pad, b.max_x + pad)
    ax.set_ylim(b.min_y - pad, b.max_y + pad)
    ax.set_aspect('equal')
    ax.set_xlabel(f'x [m] ({scene.frame_id})')
    ax.set_ylabel('y [m]')
    ax.tick_params(labelsize=8)
    ax.set_title(title if title is not None else default_title(scene, result, config),
                 fontsize=10)
    if legend:
        ax.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.12),
                  ncol=min(4, len(handles)), fontsize=8, frameon=False)
    return handles


def _panel_size(scene) -> tuple:
    b = scene.bounds
    aspect = (b.max_y - b.min_y) / (b.max_x - b.min_x)
    width = 7.5
    height = min(max(width * aspect, 2.5), 9.0) + 2.0  # room for title and legend
    return width, height


def _save(fig: Figure, out_path, dpi: int):
    directory = os.path.dirname(os.fspath(out_path))
    if directory and not os.path.isdir(directory):
        raise OSError(f'{out_path}: directory {directory} does not exist')
    FigureCanvasAgg(fig)
    fig.savefig(out_path, dpi=dpi)


def plot_plan(scene, result=None, model=None, out_path=None, title=None, config=None,
              dpi: int = 120, previous=None, grid=None) -> Figure:
    """
    Draw one plan; write it to ``out_path`` (PNG, SVG or PDF by extension) when given.

    ``model`` is the ObstacleModel to draw; when None it is built from ``config`` (default
    configuration when that is None too). ``previous``: an earlier plan drawn faintly.
    ``grid``: a GridMap drawn under the obstacles. Returns the matplotlib Figure.
    """
    fig = Figure(figsize=_panel_size(scene), layout='constrained')
    FigureCanvasAgg(fig)
    draw_plan(fig.add_subplot(), scene, result, model, title, config, previous=previous,
              grid=grid)
    if out_path is not None:
        _save(fig, out_path, dpi)
    return fig


def _as_panel(item) -> Panel:
    if isinstance(item, Panel):
        return item
    if isinstance(item, dict):
        return Panel(**item)
    return Panel(*item)


def plot_plans(panels: Iterable, out_path=None, columns: Optional[int] = None,
               title: Optional[str] = None, dpi: int = 100) -> Figure:
    """
    Draw several plans in one figure, one panel each, in a grid.

    ``panels`` holds :class:`Panel` objects, dicts of its fields, or tuples
    ``(scene, result[, model[, title[, config]]])``. Returns the Figure and writes it to
    ``out_path`` when given.
    """
    items: Sequence[Panel] = [_as_panel(p) for p in panels]
    if not items:
        raise ValueError('plot_plans: no panels to draw')
    columns = columns or min(3, len(items))
    rows = int(math.ceil(len(items) / columns))
    width, height = _panel_size(items[0].scene)
    scale = 0.75
    fig = Figure(figsize=(width * scale * columns, height * scale * rows), layout='constrained')
    FigureCanvasAgg(fig)
    for k, panel in enumerate(items):
        ax = fig.add_subplot(rows, columns, k + 1)
        draw_plan(ax, panel.scene, panel.result, panel.model, panel.title, panel.config,
                  grid=panel.grid)
    if title:
        fig.suptitle(title, fontsize=12)
    if out_path is not None:
        _save(fig, out_path, dpi)
    return fig
