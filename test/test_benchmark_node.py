"""The node's latency benchmark: what its target row says, and one short run on a map."""
from cfs_planner.benchmark.node_latency import added_ms
from cfs_planner.benchmark.node_map_latency import measure, target_items
import pytest


def run(added, conversion=None, replans=10):
    out = {'node_added_median_ms': added, 'replans': replans}
    if conversion is not None:
        out['map_conversion_median_ms'] = conversion
    return out


def test_the_node_share_leaves_out_the_plan_and_a_maps_conversion():
    assert added_ms({'change_to_publish_ms': '30.5', 'planning_time_ms': '10.0'}) == 20.5
    assert added_ms({'change_to_publish_ms': '30.5', 'planning_time_ms': '10.0',
                     'map_conversion_ms': '19.0'}) == pytest.approx(1.5)
    assert added_ms({'planning_time_ms': '10.0'}) is None, 'a plan without a change'


def test_the_target_row_gives_both_figures_and_is_missed_by_either():
    seed = dict(run(1.2), scene='seed.yaml')
    on_map = {'map': 'depot', 'obstacle': run(1.4), 'new_map': run(1.9, conversion=21.0)}
    (row,) = target_items(seed, on_map)
    assert row['met'] is True
    assert 'obstacle message 1.20 ms (seed.yaml' in row['measured']
    assert 'new map 1.90 ms (depot; conversion 21.0 ms' in row['measured']
    (row,) = target_items(seed, dict(on_map, new_map=run(2.5, conversion=21.0)))
    assert row['met'] is False
    (row,) = target_items(dict(seed, node_added_median_ms=2.1), on_map)
    assert row['met'] is False, 'the obstacle figure counts too'


def test_without_the_new_map_figure_the_target_is_not_measured():
    seed = dict(run(1.2), scene='seed.yaml')
    (row,) = target_items(seed, {'error': 'no maps/'})
    assert row['met'] is None and 'new map not measured' in row['measured']
    (row,) = target_items(None, None)
    assert row['met'] is None and row['measured'].startswith('not measured')


@pytest.mark.ros
def test_a_short_run_on_the_depot_times_new_maps_and_obstacles():
    pytest.importorskip('rclpy')
    out = measure(changes=2)
    assert 'error' not in out, out.get('error')
    for key in ('new_map', 'obstacle'):
        assert out[key]['replans'] == 2 and out[key]['lost'] == 0
        assert 'node_added_median_ms' in out[key]
    # every new map was converted, and the node said how long that took
    assert out['new_map']['map_conversion_median_ms'] > 0
    assert 'map_conversion_median_ms' not in out['obstacle']
