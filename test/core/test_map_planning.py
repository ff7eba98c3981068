"""Plans on real maps: ok paths keep the radius from every blocked cell's exact square."""
import pathlib

from cfs_planner.core.maps.grid import blocked_cells
from cfs_planner.core.maps.map_file import load_map
from cfs_planner.core.maps.polygons import grid_obstacles
from cfs_planner.core.planner import plan
from cfs_planner.core.scene import make_obstacle, Scene
import numpy as np
import pytest
import shapely

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAPS = ROOT / 'maps'
RADIUS = 0.2


def exact_cells(grid, allow_unknown=False):
    rows, cols = np.nonzero(blocked_cells(grid, allow_unknown=allow_unknown))
    ox, oy = grid.origin
    res = grid.resolution
    return shapely.box(ox + cols * res, oy + rows * res, ox + (cols + 1) * res,
                       oy + (rows + 1) * res)


def assert_valid_on_cells(path, cells, extent, radius):
    line = shapely.LineString(path)
    tree = shapely.STRtree(cells)
    hits = tree.query(line, predicate='dwithin', distance=radius - 1e-3)
    assert len(hits) == 0, f'the path comes within {radius - 1e-3} m of {len(hits)} cells'
    inner = shapely.box(extent.min_x + radius - 1e-3, extent.min_y + radius - 1e-3,
                        extent.max_x - radius + 1e-3, extent.max_y - radius + 1e-3)
    assert inner.covers(line)


@pytest.fixture(scope='module')
def depot():
    grid = load_map(MAPS / 'depot.yaml')
    return grid, grid_obstacles(grid), exact_cells(grid)


@pytest.mark.parametrize('start,goal', [
    ((3.0, 2.5), (25.0, 11.0)),
    ((1.0, 1.0), (29.0, 14.0)),
    ((15.0, 7.0), (2.0, 13.0)),
])
def test_plans_on_the_depot_are_valid_on_the_exact_cells(depot, start, goal):
    grid, obstacles, cells = depot
    result = plan(Scene(grid.extent, start, goal, obstacles, RADIUS))
    assert result.ok, result.reason
    assert_valid_on_cells(result.path, cells, grid.extent, RADIUS)
    # Close to the straight line where the route is open, never shorter than it.
    straight = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    assert straight <= shapely.LineString(result.path).length < 1.5 * straight


def test_a_polygon_added_to_the_map_is_avoided_too(depot):
    grid, obstacles, cells = depot
    start, goal = (3.0, 2.5), (25.0, 11.0)
    free = plan(Scene(grid.extent, start, goal, obstacles, RADIUS))
    assert free.ok
    # A box across the middle of the first plan.
    middle = free.path[len(free.path) // 2]
    box = make_obstacle(10 ** 6, [(middle[0] - 0.5, middle[1] - 0.5),
                                  (middle[0] + 0.5, middle[1] - 0.5),
                                  (middle[0] + 0.5, middle[1] + 0.5),
                                  (middle[0] - 0.5, middle[1] + 0.5)])
    result = plan(Scene(grid.extent, start, goal, obstacles + (box,), RADIUS))
    assert result.ok, result.reason
    assert_valid_on_cells(result.path, np.append(cells, box.polygon), grid.extent, RADIUS)


def test_tb3_sandbox_arena_is_a_hole_in_the_unknown_and_plans_inside_it_are_valid():
    grid = load_map(MAPS / 'tb3_sandbox.yaml')
    obstacles = grid_obstacles(grid)
    start, goal = (-2.0, -0.5), (0.5, 1.8)
    # The unknown around the hexagonal arena and its wall: one polygon, the arena its hole.
    arena = [ob for ob in obstacles if ob.polygon.geom_type == 'Polygon'
             and any(shapely.Polygon(ring).contains(shapely.Point(start))
                     for ring in ob.polygon.interiors)]
    assert len(arena) == 1
    result = plan(Scene(grid.extent, start, goal, obstacles, RADIUS))
    assert result.ok, result.reason
    assert_valid_on_cells(result.path, exact_cells(grid), grid.extent, RADIUS)
    # Outside the arena is unknown, hence blocked: a goal there is in collision.
    outside = plan(Scene(grid.extent, (-2.0, -0.5), (-9.0, -9.0), obstacles, RADIUS))
    assert outside.status == 'goal_in_collision'
