"""
The World's account of a new map, without DDS.

Its age from its arrival, its conversion time for /diagnostics, and the static version
that tells the markers to redraw.
"""
import dataclasses

from cfs_planner.core.maps.grid import GridMap
from cfs_planner.core.maps.layer import convert
from cfs_planner.ros.world import MAP_FIRST_ID, map_obstacles
import numpy as np
from test_world import box, FakeClock, world


def layer(column=10):
    data = np.zeros((20, 40), dtype=np.int8)
    data[5:15, column:column + 2] = 100
    return convert(GridMap(data, 0.5, (-5.0, -2.0)))


def ready_world(clock):
    w = world(clock)
    w.set_start((-4.0, -1.0))
    w.set_goal((14.0, 7.0))
    return w


def test_a_maps_age_counts_from_its_arrival_and_carries_its_conversion():
    clock = FakeClock()
    w = ready_world(clock)
    arrived = clock.now
    clock.advance(30)                     # the conversion
    assert w.set_map(layer(), arrived_ns=arrived, conversion_s=0.03)
    snap = w.snapshot()
    assert snap.changed_ns == arrived
    assert snap.map_conversion_s == 0.03


def test_a_change_after_the_map_is_the_newest_and_has_no_conversion():
    clock = FakeClock()
    w = ready_world(clock)
    w.set_map(layer(), arrived_ns=clock.now, conversion_s=0.03)
    clock.advance(5)
    assert w.put_obstacle(box(1, 1, 1, 2, 2))
    snap = w.snapshot()
    assert snap.changed_ns == clock.now and snap.map_conversion_s is None


def test_an_obstacle_that_arrived_during_the_conversion_stays_the_newest():
    clock = FakeClock()
    w = ready_world(clock)
    arrived = clock.now
    clock.advance(10)
    w.put_obstacle(box(1, 1, 1, 2, 2))
    obstacle_at = clock.now
    clock.advance(10)
    assert w.set_map(layer(), arrived_ns=arrived, conversion_s=0.02)
    snap = w.snapshot()
    assert snap.changed_ns == obstacle_at and snap.map_conversion_s is None


def test_the_quiet_period_counts_from_when_the_map_was_taken():
    clock = FakeClock()
    w = ready_world(clock)
    w.snapshot()
    arrived = clock.now
    clock.advance(200)                    # a slow conversion, longer than the quiet period
    w.set_map(layer(), arrived_ns=arrived, conversion_s=0.2)
    assert not w.due(), 'a change just taken is not settled'
    clock.advance(60)
    assert w.due()


def test_the_static_version_moves_with_the_static_layers_only():
    clock = FakeClock()
    w = ready_world(clock)
    v0 = w.snapshot().static_version
    w.put_obstacle(box(1, 1, 1, 2, 2))
    w.set_goal((13.0, 7.0))
    assert w.snapshot().static_version == v0, 'topic obstacles and goals are not static'
    held = layer()
    assert w.set_map(held)
    v1 = w.snapshot().static_version
    assert v1 != v0
    assert not w.set_map(layer()), 'the same map again'
    w.set_goal((12.0, 7.0))
    assert w.snapshot().static_version == v1
    assert w.set_map(layer(column=20))
    v2 = w.snapshot().static_version
    assert v2 != v1
    w.apply_settings(dataclasses.replace(w.settings, robot_radius=0.3))
    assert w.snapshot().static_version != v2, 'new settings may change the pieces'


def test_given_obstacles_are_the_ones_held():
    held = layer()
    made = map_obstacles(held)
    assert made and min(ob.id for ob in made) == MAP_FIRST_ID
    w = world()
    assert w.set_map(held, obstacles=made)
    assert w.layer('map') is made
