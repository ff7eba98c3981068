"""
The node's rules without DDS: cfs_planner.ros.world driven by a fake clock.

Coalescing of bursts, the goal that supersedes a running plan, the obstacle that lands
during a plan, the withdrawal of a published plan (with the robot's radius), and the
static layers. The oracle for "crosses" is shapely in the test, not the package's checker.
"""
import dataclasses
import subprocess
import sys
import time

from cfs_planner.core.scene import make_obstacle
from cfs_planner.ros.parameters import build_settings, PARAMETERS
from cfs_planner.ros.planning import run_plan
from cfs_planner.ros.world import IdTaken, NotReady, SCENE_LAYER, SETTLE_SLACK_NS, World
import numpy as np
import pytest
import shapely

MS = 1_000_000   # ns


class FakeClock:
    """The node's clock, in nanoseconds, moved only by the test."""

    def __init__(self, now=10_000 * MS):
        self.now = now

    def __call__(self):
        return self.now

    def advance(self, ms):
        self.now += int(ms * MS)


def settings(**changes):
    values = {name: spec[0] for name, spec in PARAMETERS.items()}
    values.update(changes)
    return build_settings(values)


def box(oid, x0, y0, x1, y1):
    return make_obstacle(oid, [(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def line(start, goal, n=11):
    return np.linspace(start, goal, n)


def within(path, obstacle, radius):
    """Tell whether ``path`` comes closer than ``radius`` to ``obstacle`` (shapely)."""
    ring = shapely.Polygon(obstacle.rings()[0])
    distance = shapely.LineString(path).distance(ring)
    return distance < radius if radius > 0 else shapely.LineString(path).intersects(ring)


def world(clock=None, **changes):
    w = World(settings(**{'plan_quiet_period': 0.05, 'plan_max_delay': 0.5, **changes}),
              clock or FakeClock())
    return w


def published_world(radius=0.0):
    """Return a world that has published the straight plan (1, 3) -> (9, 3)."""
    clock = FakeClock()
    w = world(clock, robot_radius=radius)
    w.set_start((1.0, 3.0))
    w.set_goal((9.0, 3.0))
    snap = w.snapshot()
    path = line(snap.start, snap.goal)
    assert w.finish(snap, path).publish
    return w, path, clock


def test_the_world_module_imports_no_rclpy():
    code = ('import sys, cfs_planner.ros.world; '
            'sys.exit(any(m.split(".")[0] in ("rclpy", "rcl_interfaces") for m in sys.modules))')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0


# ---- coalescing ---------------------------------------------------------------------


def test_a_burst_is_due_one_quiet_period_after_its_last_change():
    clock = FakeClock()
    w = world(clock)
    w.set_start((1.0, 1.0))
    assert not w.due(), 'no goal yet'
    w.set_goal((9.0, 5.0))
    for k in range(3):   # a change every 10 ms
        clock.advance(10)
        assert w.put_obstacle(box(k, 4, 0.2 * k, 4.1, 0.2 * k + 0.1))
    clock.advance(40)
    assert not w.due(), 'only 40 ms since the last change'
    assert w.quiet_left_ns() == 10 * MS
    clock.advance(10)
    assert w.due()
    w.snapshot()
    assert not w.due() and w.planned


def test_a_storm_is_due_plan_max_delay_after_its_first_change():
    clock = FakeClock()
    w = world(clock)
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 5.0))
    w.snapshot()
    first = clock.now + 10 * MS   # the first change of the storm
    k = 0
    while not w.due():
        clock.advance(10)
        k += 1
        w.put_obstacle(box(1, 4, 0.01 * k, 4.1, 0.01 * k + 0.1))  # never quiet
        assert k < 100
    assert clock.now - first == 500 * MS


def test_coalescing_follows_the_given_clock_not_the_wall_clock():
    # Under use_sim_time the node's clock stands still while the wall clock runs on.
    clock = FakeClock()
    w = world(clock)
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 5.0))
    time.sleep(0.12)   # longer than the quiet period, on the wall clock
    assert not w.due(), 'the quiet period is measured on the node clock'
    clock.advance(50)
    assert w.due()


def test_odometry_and_repeats_do_not_call_for_a_plan():
    w = world()
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 5.0))
    w.snapshot()
    assert not w.set_start((2.0, 2.0), plan=False)
    assert w.planned and w.start == (2.0, 2.0)
    assert w.put_obstacle(box(1, 4, 1, 5, 2))
    w.snapshot()
    assert not w.put_obstacle(box(1, 4, 1, 5, 2)), 'the same polygon again'
    assert not w.remove_obstacle(99), 'an unknown id'
    assert w.planned


def test_a_snapshot_needs_a_start_and_a_goal():
    w = world()
    with pytest.raises(NotReady, match='start'):
        w.snapshot()
    w.set_start((1.0, 1.0))
    with pytest.raises(NotReady, match='goal'):
        w.snapshot()


# ---- what may be published ----------------------------------------------------------


def test_a_plan_for_a_superseded_goal_is_dropped_and_the_new_goal_is_due():
    clock = FakeClock()
    w = world(clock)
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 1.0))
    snap = w.snapshot()
    w.set_goal((9.0, 5.0))           # arrives while the plan for (9, 1) runs
    verdict = w.finish(snap, line(snap.start, snap.goal))
    assert not verdict.publish and 'newer goal' in verdict.reason
    assert len(w.published) == 0
    clock.advance(60)
    assert w.due()
    snap = w.snapshot()
    assert snap.goal == (9.0, 5.0) and w.finish(snap, line(snap.start, snap.goal)).publish


@pytest.mark.parametrize('radius, gap', [(0.0, -0.1), (0.3, 0.2)])
def test_a_plan_an_obstacle_received_while_planning_comes_near_is_dropped(radius, gap):
    w = world(robot_radius=radius)
    w.set_start((1.0, 3.0))
    w.set_goal((9.0, 3.0))
    snap = w.snapshot()
    path = line(snap.start, snap.goal)
    late = box(7, 4.5, 3.0 + gap, 5.5, 4.0)   # gap below the radius (or across)
    assert within(path, late, radius)
    w.put_obstacle(late)
    verdict = w.finish(snap, path)
    assert not verdict.publish and 'obstacle 7' in verdict.reason
    assert not w.planned, 'its replan is due'


def test_a_plan_an_obstacle_received_while_planning_keeps_clear_of_is_published():
    w = world(robot_radius=0.3)
    w.set_start((1.0, 3.0))
    w.set_goal((9.0, 3.0))
    snap = w.snapshot()
    path = line(snap.start, snap.goal)
    far = box(7, 4.5, 3.4, 5.5, 4.0)
    assert not within(path, far, 0.3)
    w.put_obstacle(far)
    assert w.finish(snap, path).publish
    assert w.withdrawal() is None, 'the late obstacle was checked with the plan'


def test_a_published_plan_that_a_new_obstacle_crosses_is_withdrawn_once():
    w, path, _ = published_world()
    blocker = box(3, 4.5, 2.5, 5.5, 3.5)
    assert within(path, blocker, 0.0)
    w.put_obstacle(blocker)
    reason = w.withdrawal()
    assert reason is not None and 'obstacle 3' in reason
    assert w.published.shape == (0, 2), 'an empty path of (x, y) poses'
    assert w.withdrawal() is None, 'nothing left to withdraw'


def test_a_published_plan_that_a_new_obstacle_comes_within_the_radius_of_is_withdrawn():
    w, path, _ = published_world(radius=0.3)
    near = box(3, 4.5, 3.2, 5.5, 3.8)       # 0.2 m from the path: clear for a point robot
    assert not within(path, near, 0.0) and within(path, near, 0.3)
    w.put_obstacle(near)
    reason = w.withdrawal()
    assert reason is not None and 'obstacle 3' in reason
    assert len(w.published) == 0


def test_a_published_plan_stays_when_new_obstacles_keep_the_radius_from_it():
    w, path, _ = published_world(radius=0.3)
    far = box(3, 4.5, 3.4, 5.5, 3.8)
    assert not within(path, far, 0.3)
    w.put_obstacle(far)
    assert w.withdrawal() is None
    assert np.array_equal(w.published, path)


def test_a_plan_published_after_the_obstacle_is_not_withdrawn_for_it():
    w, path, clock = published_world()
    blocker = box(3, 4.5, 2.5, 5.5, 3.5)
    w.put_obstacle(blocker)
    snap = w.snapshot()                     # the replan sees the obstacle ...
    detour = np.array([snap.start, (4.0, 5.0), (6.0, 5.0), snap.goal])
    assert not within(detour, blocker, 0.0)
    assert w.finish(snap, detour).publish
    assert w.withdrawal() is None           # ... so there is nothing to withdraw


# ---- static layers ------------------------------------------------------------------


def test_static_layers_hold_their_ids_and_take_them_from_the_topic():
    w = world()
    w.put_obstacle(box(5, 1, 1, 2, 2))
    w.put_obstacle(box(6, 3, 1, 4, 2))
    taken = w.set_layer('map', (box(5, 6, 1, 7, 2), box(1000, 8, 1, 9, 2)))
    assert taken == [5], 'the static layer wins over a topic obstacle with its id'
    assert sorted(w.obstacles) == [6]
    assert sorted(ob.id for ob in w.static_obstacles) == [5, 1000]
    assert w.is_static_id(1000) and not w.is_static_id(6)
    with pytest.raises(IdTaken, match='1000'):
        w.put_obstacle(box(1000, 1, 4, 2, 5))
    assert w.clear_obstacles() == 1
    assert w.obstacle_count() == 2, 'clearing keeps the static layers'
    w.set_start((0.5, 0.5))
    w.set_goal((9.5, 5.5))
    assert {ob.id for ob in w.snapshot().obstacles} == {5, 1000}


def test_a_scene_file_layer_sits_beside_other_layers(tmp_path):
    scene = tmp_path / 'room.yaml'
    scene.write_text('bounds: {min: [0.0, 0.0], max: [10.0, 6.0]}\n'
                     'obstacles:\n  - {id: 1, points: [[4, 2], [6, 2], [6, 4], [4, 4]]}\n')
    w = world()
    w.set_layer('map', (box(500, 8, 1, 9, 2),))
    w.put_obstacle(box(1, 1, 1, 2, 2))
    new = settings(scene_file=str(scene))
    assert w.clashes(new) == [1]
    assert w.apply_settings(new) == [1]
    assert [ob.id for ob in w.layer(SCENE_LAYER)] == [1]
    assert sorted(ob.id for ob in w.static_obstacles) == [1, 500]
    assert w.obstacles == {}


def test_run_plan_reports_a_core_exception_as_an_outcome(monkeypatch):
    import cfs_planner.ros.planning as ros_planning

    def broken(*args, **kwargs):
        raise RuntimeError('injected')
    w = world()
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 5.0))
    monkeypatch.setattr(ros_planning, 'plan', broken)
    outcome = run_plan(w.snapshot())
    assert outcome.error and outcome.status == 'planner_error' and 'injected' in outcome.reason
    assert len(outcome.path) == 0 and not outcome.ok


def test_a_map_layer_sets_the_region_keeps_clear_of_topic_ids_and_is_taken_once():
    from cfs_planner.core.maps.grid import GridMap
    from cfs_planner.core.maps.layer import convert
    from cfs_planner.ros.world import MAP_FIRST_ID
    data = np.zeros((20, 40), dtype=np.int8)
    data[5:15, 10:12] = 100
    grid = GridMap(data, 0.5, (-5.0, -2.0))
    w = world()
    w.put_obstacle(box(1, 1, 1, 2, 2))
    assert w.set_map(convert(grid))
    assert w.bounds.as_list() == [-5.0, -2.0, 15.0, 8.0]
    ids = [ob.id for ob in w.layer('map')]
    assert ids and min(ids) >= MAP_FIRST_ID > 2 ** 31, 'no int32 topic id can clash'
    assert not w.set_map(convert(GridMap(data.copy(), 0.5, (-5.0, -2.0)))), 'same map again'
    assert not w.set_map(convert(grid, allow_unknown=False)), 'same rule too'
    assert w.set_map(convert(grid, occupied_threshold=100)), 'another rule converts again'
    assert sorted(w.obstacles) == [1], 'topic obstacles stay'
    w.set_start((-4.0, -1.0))         # outside the settings' bounds, inside the map
    w.set_goal((14.0, 7.0))
    snap = w.snapshot()
    assert snap.bounds == w.bounds and len(snap.obstacles) == 1 + len(ids)
    assert w.set_map(None) and w.bounds.as_list() == [0.0, 0.0, 10.0, 6.0]


def layer_of(grid_origin=(-5.0, -2.0)):
    from cfs_planner.core.maps.grid import GridMap
    from cfs_planner.core.maps.layer import convert
    data = np.zeros((20, 40), dtype=np.int8)
    data[5:15, 10:12] = 100
    return convert(GridMap(data, 0.5, grid_origin))


def test_a_scene_files_map_is_held_from_the_start_and_goes_with_the_file():
    # What a scene file with a map: line gives (build_settings reads it into scene_map).
    plain = settings()
    file_map = layer_of()
    with_map = dataclasses.replace(plain, scene_map=file_map)
    w = World(with_map, FakeClock())
    assert w.map_layer is file_map and len(w.layer('map')) == len(file_map.obstacles(0))
    assert w.bounds == with_map.bounds
    w.apply_settings(plain)              # a scene file without a map
    assert w.map_layer is None and w.layer('map') == ()
    w.apply_settings(with_map)           # the file with the map again
    assert w.map_layer is file_map and w.layer('map')


def test_a_map_from_the_topic_stays_when_the_scene_files_map_goes():
    plain = settings()
    with_map = dataclasses.replace(plain, scene_map=layer_of())
    w = World(with_map, FakeClock())
    topic_map = layer_of((-4.0, -2.0))
    assert w.set_map(topic_map)
    w.apply_settings(plain)
    assert w.map_layer is topic_map, "not the old file's map: it stays"


def test_each_change_calls_for_a_plan_and_counts_once():
    clock = FakeClock()
    w = world(clock)
    assert w.planned and w.version == 0, 'a new world has nothing to plan'
    assert w.set_start((1.0, 3.0)) and w.start == (1.0, 3.0)
    assert not w.ready()
    clock.advance(60)
    assert not w.due(), 'settled, but no goal yet'
    assert w.set_goal((9.0, 2.0)) and w.goal == (9.0, 2.0) and w.ready()
    assert w.put_obstacle(box(1, 4, 1, 5, 2)) and w.put_obstacle(box(2, 4, 3, 5, 4))
    assert w.obstacle_count() == 2
    assert w.remove_obstacle(1) and sorted(w.obstacles) == [2]
    clock.advance(5)
    assert w.set_start((1.0, 3.0)), 'the same pose again is news too (the robot is there)'
    assert w.version == 6 and not w.planned
    snap = w.snapshot()
    assert snap.start == (1.0, 3.0) and snap.goal == (9.0, 2.0)
    assert snap.changed_ns == clock.now, 'the time of the last change it accounts for'
    assert w.planned
    assert w.clear_obstacles() == 1 and not w.planned, 'clearing is a change'
    w.snapshot()
    assert w.clear_obstacles() == 0 and w.planned, 'clearing nothing is none'


def test_obstacle_count_adds_the_static_layers_and_the_topic_obstacles():
    w = world()
    w.set_layer('map', (box(500, 8, 1, 9, 2), box(501, 8, 3, 9, 4)))
    w.put_obstacle(box(1, 1, 1, 2, 2))
    assert w.obstacle_count() == 3


def test_the_wake_timer_may_fire_up_to_the_slack_before_the_quiet_period():
    clock = FakeClock()
    w = world(clock)
    w.set_start((1.0, 1.0))
    w.set_goal((9.0, 5.0))
    clock.now += 50 * MS - SETTLE_SLACK_NS - 1
    assert not w.due()
    clock.now += 1
    assert w.due(), 'within the slack of the quiet period'


def test_the_quiet_period_is_counted_in_nanoseconds_of_the_node_clock():
    clock = FakeClock()
    w = world(clock, plan_quiet_period=1.5)
    w.set_start((1.0, 1.0))
    assert w.quiet_left_ns() == 1_500_000_000
    clock.advance(1000)
    assert w.quiet_left_ns() == 500_000_000


def test_a_query_plans_from_the_given_start_or_the_pose_and_is_never_published():
    w = world()
    with pytest.raises(NotReady, match='no start'):
        w.query(None, (9.0, 5.0))
    q = w.query((2.0, 1.0), (9.0, 5.0))        # no current pose needed
    assert q.start == (2.0, 1.0) and q.goal == (9.0, 5.0)
    assert not w.finish(q, line(q.start, q.goal)).publish, 'a GetPlan answer, before a goal'
    w.set_start((1.0, 3.0))
    assert w.query(None, (9.0, 5.0)).start == (1.0, 3.0)
    assert w.query((2.0, 1.0), (9.0, 5.0)).start == (2.0, 1.0)
    w.set_goal((8.0, 3.0))
    q = w.query(None, (9.0, 5.0))
    assert not w.finish(q, line(q.start, q.goal)).publish, 'a GetPlan answer, with a goal'
    assert len(w.published) == 0 and not w.planned


def test_the_next_plan_warm_starts_from_the_published_path_not_from_a_failure():
    w, path, _ = published_world()
    snap = w.snapshot()
    assert np.array_equal(snap.warm_start, path)
    assert w.finish(snap, np.zeros((0, 2))).publish, 'a failure goes out as an empty path'
    assert np.array_equal(w.snapshot().warm_start, path)


def test_a_failed_plan_goes_out_although_an_obstacle_arrived_and_has_nothing_to_withdraw():
    w = world()
    assert w.published.shape == (0, 2)
    w.set_start((1.0, 3.0))
    w.set_goal((9.0, 3.0))
    snap = w.snapshot()
    w.put_obstacle(box(3, 4.5, 2.5, 5.5, 3.5))     # during the plan that fails
    assert w.finish(snap, np.zeros((0, 2))).publish
    assert not w.planned, 'its replan is due'
    w.put_obstacle(box(4, 6.5, 2.5, 7.5, 3.5))
    assert w.withdrawal() is None, 'an empty plan has nothing to withdraw'
