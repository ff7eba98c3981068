"""The maps suite's own pieces: clearance, the cell judge, Nav2's pairs, the peers, the targets."""
import math
import random

from cfs_planner.benchmark import map_pairs, maps_report
from cfs_planner.benchmark.cell_check import cell_rectangles, CellJudge
from cfs_planner.benchmark.grid_peers import clearance, Grid, move_threshold
from cfs_planner.benchmark.ompl_peer import PointChecker
import numpy as np
import pytest
import shapely

RES = 0.05


def _grid(blocked, origin=(1.0, -2.0)):
    return Grid(np.asarray(blocked, dtype=bool), RES, origin)


def _random_grid(seed, shape=(40, 50), share=0.06):
    rng = np.random.default_rng(seed)
    blocked = rng.random(shape) < share
    blocked[10:14, 5:30] = True               # a wall, so runs span several rows
    return _grid(blocked)


def _squares(grid):
    """Return the blocked cells as one geometry of squares (the oracle: cell by cell)."""
    rows, cols = np.nonzero(grid.blocked)
    x0, y0 = grid.origin
    return shapely.union_all(shapely.box(x0 + cols * RES, y0 + rows * RES,
                                         x0 + (cols + 1) * RES, y0 + (rows + 1) * RES))


def _edge_distance(grid, x, y):
    min_x, min_y, max_x, max_y = grid.extent
    return min(x - min_x, max_x - x, y - min_y, max_y - y)


def test_clearance_is_a_lower_bound_within_a_fifth_of_a_cell():
    grid = _random_grid(1)
    clear = clearance(grid)
    squares = _squares(grid)
    rows, cols = np.nonzero(~grid.blocked)
    pick = np.random.default_rng(2).choice(len(rows), 300, replace=False)
    for r, c in zip(rows[pick], cols[pick]):
        x, y = grid.center(r, c)
        exact = min(squares.distance(shapely.Point(x, y)), _edge_distance(grid, x, y))
        assert clear[r, c] <= exact + 1e-12
        assert clear[r, c] >= exact - 0.21 * RES
    assert np.all(clear[grid.blocked] < 0)


def test_cell_rectangles_cover_exactly_the_blocked_cells():
    grid = _random_grid(3)
    rects = cell_rectangles(grid)
    painted = np.zeros(grid.shape, dtype=int)
    for c0, r0, c1, r1 in rects:
        painted[r0:r1, c0:c1] += 1
    assert np.array_equal(painted, grid.blocked.astype(int))   # covered once, nothing else
    assert len(rects) < grid.blocked.sum()                      # rows were merged


def test_the_judge_holds_paths_to_the_radius_less_a_millimetre():
    blocked = np.zeros((40, 60), dtype=bool)
    blocked[20, 30] = True                     # one cell: square [2.5, 2.55] x [-1.0, -0.95]
    grid = _grid(blocked)
    judge = CellJudge(grid, 0.2)
    corner = np.array([2.55, -0.95])           # its upper-right corner
    for gap, valid in ((0.2, True), (0.1995, True), (0.1985, False), (0.1, False)):
        d = gap / math.sqrt(2.0)
        # A segment perpendicular to the diagonal, passing the corner at distance ``gap``.
        mid = corner + d
        path = np.array([mid + [-0.5, 0.5], mid + [0.5, -0.5]])
        v = judge.judge(path)
        assert v['valid'] is valid, (gap, v)
        assert v['clearance'] == pytest.approx(gap, abs=1e-9)
    inside = judge.judge(np.array([[1.3, -1.0], [1.1, -1.0]]))  # 0.1 m from the left edge
    assert not inside['valid'] and 'edge' in inside['why']
    assert not judge.judge(np.array([[np.nan, 0.0], [1.0, 1.0]]))['valid']


def test_exact_polygons_are_the_union_of_the_cells():
    grid = _random_grid(4)
    polys = CellJudge(grid, 0.2).exact_polygons()
    union = shapely.union_all(polys)
    assert union.symmetric_difference(_squares(grid)).area < 1e-9


def test_nav2_pairs_follow_the_protocol():
    eligible = np.ones((400, 300), dtype=bool)
    eligible[:, 150:160] = False
    pairs = map_pairs.nav2_pairs(eligible, RES, 12)
    assert pairs == map_pairs.nav2_pairs(eligible, RES, 12)       # fixed seed
    rng = random.Random(33)            # metrics.py: randint for the row, then the column
    first = (rng.randint(100, 300), rng.randint(100, 200))
    if eligible[first]:
        assert pairs[0][0] == first
    for a, b in pairs:
        for r, c in (a, b):
            assert 100 <= r <= 300 and 100 <= c <= 200 and eligible[r, c]
        assert math.hypot(a[0] - b[0], a[1] - b[1]) * RES > 3.0
    assert len(set(pairs)) == len(pairs)
    # "cost < 210" read as Nav2's default inflation decay: 252 exp(-3 d) < 210.
    assert 252 * math.exp(-3.0 * map_pairs.NAV2_COST_MARGIN) == pytest.approx(210.0)


def test_map_pairs_stay_in_the_largest_region():
    free = np.ones((60, 200), dtype=bool)
    free[:, 50] = False                        # a small left region and a large right one
    region = map_pairs.largest_region(free, free)
    assert not region[:, :51].any() and region[:, 51:].all()
    for a, b in map_pairs.map_pairs(region, RES, 5):
        assert a[1] > 50 and b[1] > 50


def test_ompl_point_checker_agrees_with_the_exact_distance():
    grid = _random_grid(5)
    clear = clearance(grid)
    t = move_threshold(0.2, RES / 2)
    check = PointChecker(grid, clear, t)
    squares = _squares(grid)
    rng = np.random.default_rng(6)
    min_x, min_y, max_x, max_y = grid.extent
    pts = rng.uniform([min_x, min_y], [max_x, max_y], size=(400, 2))
    for x, y in pts:
        exact = min(squares.distance(shapely.Point(x, y)), _edge_distance(grid, x, y))
        if abs(exact - t) > 1e-9:
            assert check(float(x), float(y)) is bool(exact >= t), (x, y, exact)


def test_move_threshold_keeps_the_whole_segment_clear():
    # A corner point 'obstacle' at the worst place: on the bisector of a segment of length s.
    s, r = 0.07, 0.2
    t = move_threshold(r, s)
    assert math.hypot(s / 2, math.sqrt(t * t - s * s / 4)) == pytest.approx(t)
    assert math.sqrt(t * t - s * s / 4) == pytest.approx(r)


def test_grid_dijkstra_goes_through_the_gap_and_stays_valid():
    pytest.importorskip('skimage.graph')
    from cfs_planner.benchmark.grid_peers import GridDijkstra
    blocked = np.zeros((60, 80), dtype=bool)
    blocked[:, 40] = True
    blocked[45:52, 40] = False                 # a 0.35 m gap near the top
    grid = _grid(blocked)
    dj = GridDijkstra(grid, 0.1)
    start, goal = grid.center(10, 10), grid.center(10, 70)
    path, seconds = dj.plan(start, goal)
    assert seconds >= 0 and path is not None
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    assert CellJudge(grid, 0.1).judge(path)['valid']
    assert np.any((path[:, 1] > grid.center(45, 0)[1] - 0.01))   # went up to the gap
    closed = blocked.copy()
    closed[:, 40] = True
    assert GridDijkstra(_grid(closed), 0.1).plan(start, goal)[0] is None


def test_grid_dijkstra_replan_equals_a_fresh_grid_with_the_box():
    pytest.importorskip('skimage.graph')
    from cfs_planner.benchmark.grid_peers import GridDijkstra
    grid = _random_grid(5, shape=(50, 70), share=0.03)
    radius = 0.1
    dj = GridDijkstra(grid, radius)
    start, goal = grid.center(30, 3), grid.center(30, 66)
    before, _ = dj.plan(start, goal)
    assert before is not None
    # A box across the old path's middle, off the cell grid.
    mid = before[len(before) // 2]
    box = (mid[0] - 0.23, mid[1] - 0.31, mid[0] + 0.27, mid[1] + 0.19)
    free, costs = dj.free.copy(), dj.costs.copy()
    path, seconds = dj.replan(start, goal, box)
    assert path is not None and seconds > 0
    rect = shapely.box(*box)
    assert shapely.distance(shapely.LineString(path), rect) >= radius - 1e-9
    assert CellJudge(grid, radius).judge(path)['valid']
    # The oracle: every cell's clearance to the box computed over the whole grid.
    rows, cols = np.indices(grid.shape)
    cx = grid.origin[0] + (cols + 0.5) * RES
    cy = grid.origin[1] + (rows + 0.5) * RES
    to_box = shapely.distance(rect, shapely.points(cx.ravel(), cy.ravel())).reshape(grid.shape)
    fresh = GridDijkstra(grid, radius, clear=np.minimum(clearance(grid), to_box))
    expected, _ = fresh.plan(start, goal)
    length = np.hypot(*np.diff(path, axis=0).T).sum()
    assert length == pytest.approx(np.hypot(*np.diff(expected, axis=0).T).sum(), rel=1e-12)
    assert length > np.hypot(*np.diff(before, axis=0).T).sum()
    # The loaded map is unchanged by the replan (the box went in place and came out).
    assert np.array_equal(dj.free, free) and np.array_equal(dj.costs, costs)
    again, _ = dj.plan(start, goal)
    assert np.array_equal(again, before)


def test_ompl_rrtconnect_finds_a_valid_path():
    pytest.importorskip('ompl')
    from cfs_planner.benchmark.ompl_peer import OmplPeer
    blocked = np.zeros((60, 80), dtype=bool)
    blocked[10:60, 40] = True
    grid = _grid(blocked)
    peer = OmplPeer(grid, clearance(grid), 0.1, 'rrtconnect', 5.0)
    start, goal = grid.center(50, 10), grid.center(50, 70)
    path, seconds, status = peer.plan(start, goal)
    assert path is not None and 'Exact' in status
    assert CellJudge(grid, 0.1).judge(path)['valid']
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)


def _rec(name, pair, method, seconds, length=10.0, stage='plan', valid=True, claimed=True):
    return {'map': name, 'pair': pair, 'kind': 'random', 'method': method, 'stage': stage,
            'time_s': seconds, 'claimed': claimed, 'length': length if claimed else None,
            'valid': valid if claimed else None, 'clearance': 0.2, 'why': None}


def _infos(*names):
    return {n: {'shape': [10, 10], 'resolution': RES, 'pairs': 2, 'dijkstra_inflation_s': 0.1,
                'dijkstra_setup_s': 0.05, 'first_plan_s': 0.2, 'conversion_s': 0.1}
            for n in names}


def test_targets_pair_the_times_and_take_the_worst_map():
    records = []
    for name, cfs in (('a', (0.01, 0.03)), ('b', (0.03, 0.05))):
        for pair, t in enumerate(cfs):
            records += [_rec(name, pair, 'optimum', 1.0),
                        _rec(name, pair, 'dijkstra', 0.1, length=10.6),
                        _rec(name, pair, 'cfs', t, length=10.02)]
    items = maps_report.targets(records, _infos('a', 'b'))
    loaded = next(t for t in items if t['target'].startswith('maps: new start/goal pair / '))
    worst = next(t for t in items if t['target'].startswith('maps: new start/goal pair, worst'))
    assert loaded['met'] is False and 'b 0.40x' in loaded['measured']   # median of 0.3, 0.5
    assert worst['met'] is True and '(b)' in worst['measured']
    first = next(t for t in items if t['target'].startswith('maps: first plan'))
    assert first['met'] is True and 'a 0.80x' in first['measured']     # 0.2 / (0.15 + 0.1)
    mean = next(t for t in items if t['target'].endswith('optimum, mean'))
    assert mean['met'] is True and '+0.200 %' in mean['measured']


def test_replans_are_paired_with_the_dijkstra_replan_of_the_same_pair():
    records = [_rec('a', 0, 'optimum', 1.0), _rec('a', 0, 'dijkstra', 0.1),
               _rec('a', 0, 'cfs', 0.01), _rec('a', 0, 'optimum', 1.0, stage='replan'),
               _rec('a', 0, 'dijkstra', 0.4, stage='replan'),
               _rec('a', 0, 'cfs', 0.02, stage='replan')]
    assert maps_report.pair_ratios(records, 'plan') == {'a': [pytest.approx(0.1)]}
    assert maps_report.pair_ratios(records, 'replan') == {'a': [pytest.approx(0.05)]}
    items = maps_report.targets(records, _infos('a'))
    head = 'maps: replan after a dropped box / '
    replan = next(t for t in items if t['target'].startswith(head))
    assert replan['met'] is True and 'a 0.05x' in replan['measured']
    rows = maps_report.speed_rows(records, _infos('a'))
    assert rows[0]['dijkstra_median_s'] == pytest.approx(0.1)          # searches only
    assert rows[0]['dijkstra_replan_median_s'] == pytest.approx(0.4)


def test_an_invalid_path_fails_success_however_short():
    records = [_rec('a', 0, 'optimum', 1.0), _rec('a', 0, 'dijkstra', 0.1),
               _rec('a', 0, 'cfs', 0.001, length=9.0, valid=False)]
    rows = maps_report.summary(records)
    cfs = next(r for r in rows if r['method'] == 'cfs')
    assert cfs['success'] == 0 and cfs['valid'] == 0 and cfs['ratio_mean'] is None
    items = maps_report.targets(records, _infos('a'))
    ok = next(t for t in items if t['target'].startswith('maps: CFS success'))
    assert ok['met'] is False and '0/1' in ok['measured']
    # No path where the optimum has none: a success for every method that claims none.
    rows = maps_report.summary([_rec('a', 0, 'optimum', 1.0, claimed=False),
                                _rec('a', 0, 'cfs', 0.01, claimed=False)])
    assert next(r for r in rows if r['method'] == 'cfs')['success'] == 1


def _tiny_map(folder):
    """Write a 12 m x 8 m map_server map: walls around, a wall with a door, a pillar."""
    from PIL import Image
    h, w = 160, 240
    img = np.full((h, w), 254, dtype=np.uint8)          # free
    img[:3, :] = img[-3:, :] = 0                           # occupied border
    img[:, :3] = img[:, -3:] = 0
    img[:, 118:122] = 0                                    # a wall across ...
    img[100:130, 118:122] = 254                            # ... with a 1.5 m door
    img[30:50, 60:80] = 0                                  # a pillar
    img[140:150, 200:230] = 205                            # unknown: blocked
    Image.fromarray(img).save(folder / 'depot.pgm')
    (folder / 'depot.yaml').write_text('image: depot.pgm\nresolution: 0.05\n'
                                       'origin: [-1.0, 2.0, 0.0]\nnegate: 0\n'
                                       'occupied_thresh: 0.65\nfree_thresh: 0.196\n')


def test_maps_suite_runs_every_method_on_the_same_pairs(tmp_path):
    pytest.importorskip('skimage.graph')
    from cfs_planner.benchmark import add_arguments, run
    import argparse
    import json
    _tiny_map(tmp_path)
    out = tmp_path / 'out'
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(['--quick', '--scenes', 'seed', '--kinds', 'none', '--no-scaling',
                              '--methods', 'cfs_default',
                              '--no-node', '--quiet', '--maps', 'depot', '--maps-dir',
                              str(tmp_path), '--map-pairs', '3', '--out', str(out)])
    assert run(args) == 0
    doc = json.loads((out / 'results.json').read_text())['maps']
    recs = doc['records']
    ran = {}
    for r in recs:
        ran.setdefault((r['method'], r['stage']), set()).add(r['pair'])
    assert ran[('optimum', 'plan')] == ran[('dijkstra', 'plan')] == {0, 1, 2}
    assert ran[('cfs', 'first')] == {0} and ran[('cfs', 'plan')] == {0, 1, 2}
    if importlib_has('ompl'):
        assert ran[('rrtconnect', 'plan')] == {0, 1} and ran[('bitstar', 'plan')] == {0}
    for r in recs:                        # the tiny map has a path for every pair
        assert r['claimed'] and r['valid'], r
        assert r['clearance'] >= 0.2 - 1e-3
    opt = {r['pair']: r['length'] for r in recs if r['method'] == 'optimum'
           and r['stage'] == 'plan'}
    for r in recs:                        # nobody beats the optimum beyond its arc bound
        if r['stage'] == 'plan':
            assert r['length'] >= opt[r['pair']] * (1 - 1e-3)
    text = (out / 'results.md').read_text()
    assert '## Maps suite' in text and '| depot (240x160' in text
    assert 'maps: CFS success and validity on feasible pairs | 100 % | ' in text
    assert (out / 'maps_paths.png').stat().st_size > 0
    assert (out / 'maps_time_vs_length.png').stat().st_size > 0


def importlib_has(module):
    import importlib.util
    return importlib.util.find_spec(module) is not None


def test_a_start_without_a_far_enough_goal_is_drawn_again():
    eligible = np.zeros((200, 200), dtype=bool)
    eligible[10:14, 10:14] = True              # a 0.2 m patch: no goal 3 m away from it
    eligible[150:190, 10:190] = True           # a 9 m x 2 m strip with room for pairs
    for a, b in map_pairs.map_pairs(eligible, RES, 6):
        assert a[0] >= 150 and b[0] >= 150
        assert math.hypot(a[0] - b[0], a[1] - b[1]) * RES > 3.0
    with pytest.raises(ValueError, match='cells apart'):
        map_pairs.map_pairs(eligible[:20, :20], RES, 1)


def test_the_method_table_counts_over_every_map():
    records = [_rec('a', 0, 'optimum', 1.0), _rec('b', 0, 'optimum', 1.0),
               _rec('a', 0, 'cfs', 0.01, length=10.1), _rec('b', 0, 'cfs', 0.03, length=10.3)]
    table = maps_report.method_table(records)
    row = next(line for line in table.splitlines() if 'later plans' in line)
    assert '| 2 | 2/2 (2) | 2/2 | 1.0200 (1.0300) | 20.0 (29.0) |' in row


def test_the_ompl_row_counts_shorter_paths_and_tells_straight_line_ties_apart():
    def rec(method, pair, length, time_s, stage='plan'):
        return {'map': 'm', 'pair': pair, 'method': method, 'stage': stage, 'success': True,
                'feasible': True, 'length': length, 'time_s': time_s}
    recs = [rec('bitstar', 0, 10.0, 1.0), rec('cfs', 0, 9.99, 0.01),      # shorter, 100x
            rec('bitstar', 1, 5.0, 0.002), rec('cfs', 1, 5.0, 0.001),     # a tie, 2x
            rec('bitstar', 2, 7.0, 1.0), rec('cfs', 2, 7.1, 0.001)]       # longer, 1000x
    row, = maps_report._ompl(recs)
    assert row['measured'].startswith('shorter on 1/3, the same length on 1 (straight '
                                      'lines), faster by 50x on 2/3')
    assert row['met'] is False
    row, = maps_report._ompl(recs[:2])
    assert row['measured'].startswith('shorter on 1/1, faster by 50x on 1/1')
    assert row['met'] is True
