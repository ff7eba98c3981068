"""The grid value type: OccupancyGrid fields in, validation, the blocked-cell rule."""
from cfs_planner.core.maps.grid import blocked_cells, GridMap
from cfs_planner.core.scene import SceneError
import numpy as np
import pytest


def test_from_occupancy_grid_keeps_row_major_order_with_row_0_lowest():
    # width 3, height 2: data[0:3] is the row at the lowest y.
    grid = GridMap.from_occupancy_grid(3, 2, 0.1, (2.0, 1.0, 0.0), [0, 100, -1, 50, 0, 0])
    assert grid.data.tolist() == [[0, 100, -1], [50, 0, 0]]
    assert (grid.width, grid.height) == (3, 2)
    assert grid.extent.as_list() == pytest.approx([2.0, 1.0, 2.3, 1.2])
    assert grid.data[grid.cell_of((2.15, 1.05))] == 100   # column 1 of the lowest row
    assert grid.data[grid.cell_of((2.05, 1.15))] == 50


def test_from_occupancy_grid_takes_a_bytes_like_int8_array():
    data = np.array([-1, 0, 100, 65], dtype=np.int8)
    grid = GridMap.from_occupancy_grid(2, 2, 0.05, (0.0, 0.0), memoryview(data))
    assert grid.data.tolist() == [[-1, 0], [100, 65]]


def test_data_is_a_read_only_copy():
    source = np.zeros((2, 2), dtype=np.int8)
    grid = GridMap(source, 1.0)
    source[0, 0] = 100
    assert grid.data[0, 0] == 0
    with pytest.raises(ValueError):
        grid.data[0, 0] = 100


@pytest.mark.parametrize('args,words', [
    ((3, 2, 0.1, (0, 0), [0] * 5), ['5 values', '3 x 2 = 6']),
    ((0, 2, 0.1, (0, 0), []), ['width and height']),
    ((2, 1, 0.0, (0, 0), [0, 0]), ['resolution', '> 0']),
    ((2, 1, float('nan'), (0, 0), [0, 0]), ['resolution']),
    ((2, 1, float('inf'), (0, 0), [0, 0]), ['resolution']),
    ((2, 1, 0.1, (0, 0, 0.3), [0, 0]), ['yaw', 'not supported']),
    ((2, 1, 0.1, (0,), [0, 0]), ['origin']),
    ((2, 1, 0.1, (0, float('nan')), [0, 0]), ['origin']),
    ((2, 1, 0.1, (0, 0), [0, 101]), ['0..100 or -1', '101', 'column 1']),
    ((2, 1, 0.1, (0, 0), [-2, 0]), ['0..100 or -1', '-2']),
    ((2, 1, 0.1, (0, 0), [0.5, 0.0]), ['integers']),
])
def test_bad_occupancy_grids_are_refused_naming_the_problem(args, words):
    with pytest.raises(SceneError) as info:
        GridMap.from_occupancy_grid(*args, source='/map')
    message = str(info.value)
    assert message.startswith('/map: ')
    for word in words:
        assert word in message, message


def test_blocked_cells_threshold_and_unknown():
    grid = GridMap(np.array([[0, 64, 65, 100, -1]], dtype=np.int8), 1.0)
    assert blocked_cells(grid).tolist() == [[False, False, True, True, True]]
    assert blocked_cells(grid, allow_unknown=True).tolist() == [[False, False, True, True,
                                                                 False]]
    assert blocked_cells(grid, occupied_threshold=100).tolist() == [[False, False, False,
                                                                     True, True]]
    assert blocked_cells(grid, occupied_threshold=1, allow_unknown=True).tolist() == [
        [False, True, True, True, False]]


@pytest.mark.parametrize('threshold', [0, 101, -5, True, 'high', None])
def test_bad_thresholds_are_refused(threshold):
    grid = GridMap(np.zeros((1, 1), dtype=np.int8), 1.0)
    with pytest.raises(SceneError, match='occupied_threshold'):
        blocked_cells(grid, occupied_threshold=threshold)


def test_fingerprint_tells_content_apart():
    a = GridMap(np.array([[0, 100]], dtype=np.int8), 0.05, (1.0, 2.0))
    same = GridMap(np.array([[0, 100]], dtype=np.int8), 0.05, (1.0, 2.0), source='other')
    assert a.fingerprint == same.fingerprint
    for other in (GridMap(np.array([[100, 0]], dtype=np.int8), 0.05, (1.0, 2.0)),
                  GridMap(np.array([[0], [100]], dtype=np.int8), 0.05, (1.0, 2.0)),
                  GridMap(np.array([[0, 100]], dtype=np.int8), 0.1, (1.0, 2.0)),
                  GridMap(np.array([[0, 100]], dtype=np.int8), 0.05, (1.0, 2.5))):
        assert other.fingerprint != a.fingerprint
