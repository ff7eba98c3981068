"""Grid -> polygons: every blocked cell's square is covered, and hardly more than that."""
import pathlib

from cfs_planner.core.geometry.offset import mitre_offset
from cfs_planner.core.maps import polygons as polygons_module
from cfs_planner.core.maps.grid import GridMap
from cfs_planner.core.maps.map_file import load_map
from cfs_planner.core.maps.polygons import blocked_polygons, DEFAULT_TOLERANCE, grid_obstacles
import numpy as np
import pytest
import shapely

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAPS = ROOT / 'maps'


def cell_boxes(blocked, resolution=1.0, origin=(0.0, 0.0)):
    """Return the oracle: each blocked cell as its exact square, straight from the indices."""
    rows, cols = np.nonzero(blocked)
    ox, oy = origin
    return shapely.box(ox + cols * resolution, oy + rows * resolution,
                       ox + (cols + 1) * resolution, oy + (rows + 1) * resolution)


def assert_covers_and_stays_close(polygons, blocked, resolution=1.0, origin=(0.0, 0.0),
                                  tolerance=DEFAULT_TOLERANCE):
    boxes = cell_boxes(blocked, resolution, origin)
    assert all(p.is_valid and not p.is_empty for p in polygons)
    union = shapely.union_all(polygons)
    shapely.prepare(union)
    uncovered = ~shapely.covers(union, boxes)
    assert not uncovered.any(), f'{uncovered.sum()} blocked cells not covered, e.g. ' \
                                f'{boxes[uncovered][0]}'
    # Every point of the cover lies within ``tolerance`` cells of a blocked cell (the
    # buffer's arcs are inscribed polygons, 0.5 % short: hence the 1 %).
    cells = shapely.union_all(boxes)
    reach = shapely.buffer(cells, (1.01 * tolerance + 1e-4) * resolution)
    beyond = shapely.difference(union, reach)
    assert beyond.area <= 1e-9 * resolution ** 2, \
        f'{beyond.area / resolution ** 2:.3g} cells of cover beyond {tolerance} cells, ' \
        f'e.g. near {shapely.get_coordinates(beyond)[:1]}'


@pytest.mark.parametrize('seed', range(12))
def test_random_grids_are_covered(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(1, 40, size=2))
    density = [0.05, 0.3, 0.5, 0.8][seed % 4]
    blocked = rng.random(shape) < density
    if not blocked.any():
        blocked[0, 0] = True
    polygons = blocked_polygons(blocked)
    assert_covers_and_stays_close(polygons, blocked)


@pytest.mark.parametrize('tolerance', [0.0, 0.25, 1.0, 2.0])
def test_other_tolerances_cover_too(tolerance):
    rng = np.random.default_rng(7)
    blocked = rng.random((30, 25)) < 0.35
    assert_covers_and_stays_close(blocked_polygons(blocked, tolerance=tolerance), blocked,
                                  tolerance=tolerance)


def test_cells_touching_only_at_corners_are_covered():
    blocked = (np.indices((9, 9)).sum(axis=0) % 2) == 0   # a checkerboard: saddles only
    assert_covers_and_stays_close(blocked_polygons(blocked), blocked)


def test_world_coordinates_follow_origin_and_resolution():
    blocked = np.zeros((5, 6), dtype=bool)
    blocked[2, 3] = True           # row 2 (y from 5.5 to 5.75), column 3 (x from -0.25 to 0)
    polygons = blocked_polygons(blocked, 0.25, (-1.0, 5.0))
    assert len(polygons) == 1
    assert polygons[0].covers(shapely.box(-0.25, 5.5, 0.0, 5.75))
    assert not polygons[0].intersects(shapely.Point(-0.6, 5.6))
    assert_covers_and_stays_close(polygons, blocked, 0.25, (-1.0, 5.0))


def test_an_outer_wall_is_one_polygon_with_a_hole():
    blocked = np.zeros((20, 30), dtype=bool)
    blocked[[0, -1], :] = True
    blocked[:, [0, -1]] = True
    blocked[8:12, 10:14] = True     # a pillar inside
    obstacles = grid_obstacles(GridMap(np.where(blocked, 100, 0), 0.1))
    walls = [ob for ob in obstacles if ob.polygon.geom_type == 'Polygon'
             and len(ob.polygon.interiors) == 1]
    assert len(obstacles) == 2 and len(walls) == 1
    hole = shapely.Polygon(walls[0].polygon.interiors[0])
    # Straight walls stay where they are: the hole is the free room, 2.8 m x 1.8 m, and
    # the pillar its 0.4 m square (the plain cover's walls stood 0.085 m out).
    assert abs(hole.area - 2.8 * 1.8) < 1e-4
    pillar = next(ob.polygon for ob in obstacles if not ob.polygon.interiors)
    assert shapely.equals_exact(shapely.normalize(pillar), shapely.normalize(
        shapely.box(1.0, 0.8, 1.4, 1.2)), tolerance=1e-5)
    assert_covers_and_stays_close([ob.polygon for ob in obstacles], blocked, 0.1)


def test_empty_and_full_grids():
    assert grid_obstacles(GridMap(np.zeros((4, 4), dtype=np.int8), 1.0)) == ()
    full = grid_obstacles(GridMap(np.full((4, 5), 100, dtype=np.int8), 0.5, (1.0, 1.0)))
    assert len(full) == 1 and full[0].polygon.covers(shapely.box(1.0, 1.0, 3.5, 3.0))


def test_unknown_cells_block_unless_allowed_and_ids_count_from_first_id():
    data = np.zeros((10, 10), dtype=np.int8)
    data[2:4, 2:4] = -1
    data[6:8, 6:8] = 100
    data[6:8, 1:3] = 60           # below the threshold of 65
    grid = GridMap(data, 1.0)
    strict = grid_obstacles(grid, first_id=500)
    assert [ob.id for ob in strict] == [500, 501]
    lenient = grid_obstacles(grid, allow_unknown=True)
    assert [ob.id for ob in lenient] == [1]
    assert lenient[0].polygon.covers(shapely.box(6, 6, 8, 8))
    assert not lenient[0].polygon.intersects(shapely.Point(3, 3))
    low = grid_obstacles(grid, occupied_threshold=50, allow_unknown=True)
    assert len(low) == 2


@pytest.mark.parametrize('name', ['depot', 'tb3_sandbox', 'smoothers_world'])
def test_shipped_maps_are_covered_with_hundreds_of_vertices_not_every_corner(name):
    grid = load_map(MAPS / f'{name}.yaml')
    blocked = (grid.data >= 65) | (grid.data == -1)
    obstacles = grid_obstacles(grid)
    polygons = [ob.polygon for ob in obstacles]
    assert_covers_and_stays_close(polygons, blocked, grid.resolution, grid.origin)
    vertices = sum(shapely.get_num_coordinates(p) for p in polygons)
    corners = 4 * blocked.sum()
    assert 50 <= vertices <= 4000 and vertices < corners / 5, (vertices, corners)


def test_a_simplification_that_cuts_into_cells_is_caught_and_repaired(monkeypatch):
    # The cover check must not trust GEOS: make the simplification shrink polygons by a
    # whole cell, and the exact cells must still come out covered.
    simplify = shapely.simplify
    monkeypatch.setattr(shapely, 'simplify',
                        lambda geometry, tolerance, **kw: shapely.buffer(
                            simplify(geometry, tolerance, **kw), -1.5, join_style='mitre'))
    rng = np.random.default_rng(11)
    blocked = rng.random((25, 25)) < 0.4
    polygons = blocked_polygons(blocked)
    boxes = cell_boxes(blocked)
    union = shapely.union_all(polygons)
    assert shapely.covers(union, boxes).all()


@pytest.mark.parametrize('seed', range(4))
def test_region_by_region_tracing_covers_and_matches_the_whole_map_trace(monkeypatch, seed):
    from cfs_planner.core.maps import polygons
    rng = np.random.default_rng(100 + seed)
    blocked = np.zeros((60, 80), dtype=bool)
    for _ in range(12):   # sparse blobs, some touching at corners, one with a hole
        r, c = rng.integers(0, 55), rng.integers(0, 75)
        blocked[r:r + rng.integers(1, 6), c:c + rng.integers(1, 6)] = True
    blocked[30:40, 30:40] = True
    blocked[33:37, 33:37] = False
    blocked[34, 34] = True           # a speck inside the hole: its own region
    blocked[10, 10] = blocked[11, 11] = True
    whole = blocked_polygons(blocked)
    monkeypatch.setattr(polygons, '_SPLIT_MIN_CELLS', 0)
    monkeypatch.setattr(polygons, '_SPLIT_MAX_AREA', 10.0)
    split = blocked_polygons(blocked)
    assert_covers_and_stays_close(split, blocked)
    assert shapely.symmetric_difference(shapely.union_all(whole),
                                        shapely.union_all(split)).area < 1e-9


def test_a_slanted_wall_becomes_one_chord_over_its_outer_corners():
    # A 45 degree staircase: its notches are 0.71 cells deep, under the tolerance of 1.5,
    # so one chord through the outer corners replaces the steps. The plain cover's
    # diagonal stood CHAMFER + tolerance (1.85 cells) beyond those corners.
    blocked = np.tril(np.ones((12, 12), dtype=bool))     # row >= col: below the diagonal
    polygons = blocked_polygons(blocked)
    assert len(polygons) == 1
    polygon = polygons[0]
    assert shapely.get_num_coordinates(polygon) <= 6
    # The outer corners (col + 1, row) of the diagonal cells lie on the boundary.
    corners = shapely.points(np.column_stack((np.arange(1, 13), np.arange(12))))
    assert np.all(shapely.distance(shapely.boundary(polygon), corners) < 1e-4)
    assert_covers_and_stays_close(polygons, blocked)


def test_a_notch_deeper_than_the_tolerance_stays_open():
    blocked = np.ones((10, 10), dtype=bool)
    blocked[6:, 4:6] = False          # a slot 2 cells wide, 4 deep, open at the top
    blocked[:2, 4:6] = False          # and one 2 deep at the bottom
    tight = blocked_polygons(blocked, tolerance=1.5)
    # The deep slot stays free; the shallow one may be filled, at most 1.5 cells deep.
    assert not shapely.union_all(tight).intersects(shapely.box(4.05, 6.05, 5.95, 9.95))
    assert_covers_and_stays_close(tight, blocked, tolerance=1.5)
    filled = blocked_polygons(blocked, tolerance=4.5)
    assert shapely.union_all(filled).area > shapely.union_all(tight).area + 4


def test_cells_touching_inside_a_hole_need_no_repair(monkeypatch):
    # Two free cells meeting at a corner make one hole whose ring passes that corner
    # twice; a chord skipping one visit would cut across the blocked cell beside it.
    # Those visits are kept, so the cover needs no repair by the exact cells (a union).
    def no_union(*args, **kwargs):
        raise AssertionError('the cover needed the exact cells added back')
    monkeypatch.setattr(polygons_module.shapely, 'union', no_union)
    for free in ([(2, 2), (3, 3)], [(2, 2), (3, 3), (3, 4)], [(2, 2), (2, 3), (3, 4), (3, 5)]):
        blocked = np.ones((7, 8), dtype=bool)
        for cell in free:
            blocked[cell] = False
        polygons = blocked_polygons(blocked)
        monkeypatch.undo()
        assert_covers_and_stays_close(polygons, blocked)
        monkeypatch.setattr(polygons_module.shapely, 'union', no_union)


@pytest.mark.parametrize('name', ['depot', 'tb3_sandbox', 'smoothers_world'])
def test_shipped_maps_walls_stand_out_a_fifth_of_a_cell_at_most_on_average(name):
    # What costs path length is the cover grown by the robot radius (0.2 m, 4 cells)
    # beyond the cells grown as much: measured as area per length of that outline.
    # The plain cover (grown CHAMFER + 0.5, simplified 0.5) measured 0.80 to 0.84 here.
    grid = load_map(MAPS / f'{name}.yaml')
    blocked = (grid.data >= 65) | (grid.data == -1)
    cover = shapely.union_all([ob.polygon for ob in grid_obstacles(grid)])
    cells = shapely.union_all(cell_boxes(blocked, grid.resolution, grid.origin))
    radius = 0.2
    grown_cells = shapely.buffer(cells, radius)
    excess = shapely.difference(shapely.buffer(cover, radius), grown_cells).area
    mean = excess / grown_cells.length / grid.resolution
    assert mean < 0.2, mean


def _whole_grid_window(blocked):
    """Return the whole grid as the window, no frame: the trace as it was before windows."""
    return (slice(0, blocked.shape[0]), slice(0, blocked.shape[1])), None


@pytest.mark.parametrize('seed', range(8))
def test_a_room_inside_a_blocked_border_is_traced_in_its_window_alone(monkeypatch, seed):
    # A blocked border of random widths around a random room: the window holds the room
    # and one ring of the border; the rest comes back as a frame. With a frame on every
    # side the cover is the whole grid's (the window's outer ring is then a rectangle, its
    # holes the same rings); without, the outer polygon's ring has other sides there, so
    # its simplification may fill other notches: the same cells covered, the same bound.
    rng = np.random.default_rng(200 + seed)
    blocked = np.ones((rng.integers(20, 40), rng.integers(20, 40)), dtype=bool)
    border = rng.integers(2, 8, size=4) * (rng.random(4) < 0.7 if seed % 2 else 1)
    top, bottom, left, right = border
    room = blocked[bottom:blocked.shape[0] - top, left:blocked.shape[1] - right]
    room[...] = rng.random(room.shape) < 0.3
    room[room.shape[0] // 2, :] = False     # a free row: the room is not all blocked
    polygons = blocked_polygons(blocked, 0.05, (-3.0, 2.0))
    assert_covers_and_stays_close(polygons, blocked, 0.05, (-3.0, 2.0))
    monkeypatch.setattr(polygons_module, '_window', _whole_grid_window)
    whole = blocked_polygons(blocked, 0.05, (-3.0, 2.0))
    assert len(polygons) == len(whole)
    if border.all():   # two cells or more: the window is inside the grid on every side
        # The frame stands 1e-6 cells out, the traced outer walls 4e-6: that is all.
        union, whole_union = shapely.union_all(polygons), shapely.union_all(whole)
        assert shapely.symmetric_difference(union, whole_union).area \
            < 1e-5 * 0.05 * whole_union.length
        assert sum(shapely.get_num_coordinates(polygons)) \
            == sum(shapely.get_num_coordinates(whole))


def test_the_window_drops_free_margins_and_keeps_blocked_frames_whole():
    blocked = np.ones((30, 40), dtype=bool)
    blocked[10:20, 12:30] = False           # a room
    blocked[14:16, 20:22] = True            # a pillar in it
    (rows, cols), frame = polygons_module._window(blocked)
    assert (rows, cols) == (slice(9, 21), slice(11, 31))
    assert frame is not None and abs(frame.area - (30 * 40 - 12 * 20)) < 1e-3
    polygons = blocked_polygons(blocked)
    assert len(polygons) == 2               # the walls with the room as a hole, the pillar
    walls = max(polygons, key=lambda p: p.area)
    assert len(walls.interiors) == 1 and walls.covers(shapely.box(0, 0, 40, 30).boundary)
    assert_covers_and_stays_close(polygons, blocked)
    # Free margins: only the blocked cells' box is traced, and nothing is added.
    sparse = np.zeros((30, 40), dtype=bool)
    sparse[5:8, 6:9] = True
    assert polygons_module._window(sparse) == ((slice(5, 8), slice(6, 9)), None)
    assert shapely.equals_exact(shapely.normalize(blocked_polygons(sparse)[0]),
                                shapely.normalize(shapely.box(6, 5, 9, 8)), tolerance=1e-4)


def test_a_frame_in_two_parts_joins_each_part_to_its_own_walls():
    # Blocked bands at the top and bottom, free rows between them across the whole width:
    # the frame is two boxes, and the two walls stay two polygons.
    blocked = np.zeros((30, 20), dtype=bool)
    blocked[:8] = True
    blocked[22:] = True
    blocked[8, 3:6] = True                  # bumps on the walls
    blocked[21, 10] = True
    polygons = blocked_polygons(blocked)
    assert len(polygons) == 2
    assert all(p.geom_type == 'Polygon' for p in polygons)
    assert_covers_and_stays_close(polygons, blocked)


def test_tb3_sandbox_comes_out_as_from_the_whole_grid(monkeypatch):
    # The room is a thirteenth of the map: traced alone, it must give the same cover.
    grid = load_map(MAPS / 'tb3_sandbox.yaml')
    polygons = grid_polygons_of(grid)
    monkeypatch.setattr(polygons_module, '_window', _whole_grid_window)
    whole = grid_polygons_of(grid)
    assert len(polygons) == len(whole) == 10
    assert sum(shapely.get_num_coordinates(polygons)) \
        == sum(shapely.get_num_coordinates(whole))
    union, whole_union = shapely.union_all(polygons), shapely.union_all(whole)
    assert shapely.symmetric_difference(union, whole_union).area \
        < 1e-5 * grid.resolution * whole_union.length


def grid_polygons_of(grid):
    return np.array([ob.polygon for ob in grid_obstacles(grid)], dtype=object)


def _ragged(polygons):
    _, xy, (rings, parts) = shapely.to_ragged_array(
        shapely.orient_polygons(np.asarray(polygons, dtype=object)))
    return xy, rings.astype(np.int64), parts


@pytest.mark.parametrize('seed', range(6))
def test_the_mitre_offset_is_geos_mitre_buffer_where_it_is_sure(seed):
    # Random unions of cells, some with holes, moved 0.1 out: GEOS's buffer is the oracle.
    rng = np.random.default_rng(300 + seed)
    rows, cols = np.nonzero(rng.random((12, 12)) < 0.45)
    cells = shapely.get_parts(shapely.union_all(shapely.box(cols, rows, cols + 1, rows + 1)))
    cells = shapely.simplify(cells, 0.0)      # no straight vertices (GEOS drops them)
    xy, rings, parts = _ragged(cells)
    moved, bent, sure = mitre_offset(xy, rings, 0.1)
    assert bent.all() and sure.all()      # right angles only: nothing straight or sharp
    grown = shapely.from_ragged_array(shapely.GeometryType.POLYGON, moved, (rings, parts))
    expected = shapely.buffer(cells, 0.1, join_style='mitre')
    for got, want in zip(grown, expected):
        if got.is_valid:   # where cells touch at a corner the offset crosses itself
            assert shapely.symmetric_difference(got, want).area < 1e-9
            assert shapely.get_num_coordinates(got) == shapely.get_num_coordinates(want)


def test_the_mitre_offset_flags_sharp_corners_and_drops_straight_vertices():
    spike = shapely.Polygon([(0, 0), (10, 0.2), (0, 0.4), (-1, 0.2)])  # 2.3 degrees at (10, .2)
    square = shapely.Polygon([(0, 0), (1, 0), (2, 0), (2, 2), (0, 2)])  # (1, 0) is straight
    xy, rings, _ = _ragged([spike, square])
    moved, bent, sure = mitre_offset(xy, rings, 0.01)
    assert sure.tolist() == [False, True]
    straight = np.flatnonzero(~bent)
    assert len(straight) == 1 and np.allclose(xy[straight[0]], (1, 0))
    # The square's corners each moved diagonally out by the distance.
    corners = moved[rings[1]:rings[2]][bent[rings[1]:rings[2]]]
    assert np.allclose(np.sort(np.round(corners, 6), axis=0),
                       np.sort(np.array([(-0.01, -0.01), (2.01, -0.01), (2.01, 2.01),
                                         (-0.01, 2.01), (-0.01, -0.01)]), axis=0))


def test_a_hole_touching_itself_at_a_corner_stays_open():
    # Two free cells meeting at a corner: one hole whose ring passes that corner twice,
    # where the offset crosses itself. GEOS's buffer stands in for it, not the plain cover
    # (grown CHAMFER + 0.25 cells, which would close both free cells). A tolerance of
    # 0.25: at 1.5 the simplification fills such a hole.
    blocked = np.ones((7, 8), dtype=bool)
    blocked[2, 2] = blocked[3, 3] = False
    polygons = blocked_polygons(blocked, tolerance=0.25)
    assert len(polygons) == 1 and abs(polygons[0].area - 54.0) < 1e-3
    assert_covers_and_stays_close(polygons, blocked, tolerance=0.25)


def test_rings_come_out_with_exteriors_counter_clockwise_and_holes_clockwise():
    # A polygon with a hole, both rings the wrong way round, and one the right way.
    wrong = shapely.Polygon(shapely.box(0, 0, 4, 4).exterior.coords[::-1],
                            [shapely.box(1, 1, 2, 2).exterior.coords[::1]])
    right = shapely.orient_polygons(shapely.box(5, 0, 6, 1))
    _, xy, (rings, parts) = shapely.to_ragged_array(np.array([wrong, right], dtype=object))
    assert not shapely.is_ccw(wrong.exterior)      # the case under test
    out = polygons_module._oriented(xy, rings.astype(np.int64), parts.astype(np.int64))
    _, want, _ = shapely.to_ragged_array(shapely.orient_polygons(
        np.array([wrong, right], dtype=object)))
    assert np.array_equal(out, want)


@pytest.mark.parametrize('seed', range(8))
def test_pinches_are_the_corners_a_polygon_visits_twice(seed):
    # Oracle: count each vertex's cell corner per polygon in plain Python.
    rng = np.random.default_rng(400 + seed)
    blocked = rng.random((20, 20)) < [0.3, 0.55][seed % 2]
    points, rings, parts = polygons_module._trace(blocked)
    xy, rings, parts = polygons_module._exact(points, rings, parts)
    got = polygons_module._pinches(xy, rings, parts, blocked)
    visits = {}
    for p in range(len(parts) - 1):
        for r in range(parts[p], parts[p + 1]):
            for i in range(rings[r], rings[r + 1] - 1):     # not the repeated vertex
                x, y = xy[i]
                cx, cy = round(x), round(y)
                if abs(x - cx) < 1e-3 and abs(y - cy) < 1e-3:
                    visits.setdefault((p, cx, cy), []).append(i)
    want = np.zeros(len(xy), dtype=bool)
    for index in visits.values():
        if len(index) > 1:
            want[index] = True
    assert np.array_equal(got, want)
    assert want.any() or seed % 2 == 0      # the denser grids' holes have corner contacts


def test_a_grid_that_is_not_two_dimensional_is_refused_by_name():
    with pytest.raises(ValueError, match='blocked: must be a 2-D array'):
        blocked_polygons(np.ones(5, dtype=bool))
