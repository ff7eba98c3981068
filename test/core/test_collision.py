"""The exact final check: corners, radius, touching, bounds, bad numbers."""
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely

BOX = [(2, 2), (4, 2), (4, 4), (2, 4)]


def scene(radius=0.0, obstacles=((1, BOX),)):
    return Scene(Bounds(0, 0, 10, 10), (0, 0), (10, 10),
                 tuple(make_obstacle(i, p) for i, p in obstacles), robot_radius=radius)


def test_segment_cutting_a_corner_between_free_points():
    checker = CollisionChecker(scene())
    path = np.array([[1.0, 3.0], [3.0, 5.0]])  # both ends free, the segment cuts (2, 4)
    assert checker.point_is_free(path[0]) and checker.point_is_free(path[1])
    assert checker.path_is_free(path)  # touches the corner (2, 4) only: allowed
    path = np.array([[1.0, 3.0], [3.0, 4.5]])  # cuts the corner region
    reason = checker.first_collision(path)
    assert reason is not None
    assert 'segment 0' in reason and 'obstacle 1' in reason


def test_touching_allowed_for_point_robot():
    checker = CollisionChecker(scene())
    along_edge = np.array([[0.0, 2.0], [2.0, 2.0], [4.0, 2.0], [6.0, 2.0]])
    assert checker.first_collision(along_edge) is None
    corner = np.array([[0.0, 0.0], [2.0, 2.0], [0.0, 4.0]])
    assert checker.path_is_free(corner)
    through = np.array([[0.0, 0.0], [1.0, 1.0], [5.0, 5.0]])
    reason = checker.first_collision(through)
    assert reason.startswith('segment 1') and 'enters obstacle 1' in reason


def test_radius_is_respected():
    checker = CollisionChecker(scene(radius=0.5))
    near = np.array([[1.0, 1.7], [5.0, 1.7]])  # 0.3 below the box
    reason = checker.first_collision(near)
    assert 'within the robot radius 0.5 of obstacle 1' in reason
    assert 'distance 0.3' in reason
    clear = np.array([[1.0, 1.5], [5.0, 1.5]])  # exactly the radius: allowed
    assert checker.path_is_free(clear)
    # Around the corner the true clearance is Euclidean, not a square.
    diag = 2 - 0.5 / np.sqrt(2) - 1e-6
    assert checker.path_is_free(np.array([[diag - 1, diag + 1], [diag + 1, diag - 1]]))


def test_bounds_shrunk_by_radius():
    checker = CollisionChecker(scene(radius=0.5))
    reason = checker.first_collision(np.array([[1.0, 1.0], [9.8, 1.0]]))
    assert reason.startswith('point 1') and 'within the robot radius 0.5 of the bounds' in reason
    assert checker.point_collision((0.2, 5.0)).endswith('of the bounds [0.0, 0.0, 10.0, 10.0]')
    assert CollisionChecker(scene()).first_collision(
        np.array([[0, 0], [10.5, 0]])).startswith('point 1 [10.5, 0] lies outside the bounds')


def test_point_status_names_obstacle():
    checker = CollisionChecker(scene(radius=0.5))
    assert 'inside obstacle 1' in checker.point_collision((3, 3))
    assert 'within the robot radius 0.5 of obstacle 1' in checker.point_collision((3, 4.2))
    assert checker.point_collision((3, 4.6)) is None
    assert CollisionChecker(scene()).point_is_free((2, 3))  # on the edge, point robot


def test_non_finite_and_malformed_paths_are_rejected():
    checker = CollisionChecker(scene())
    assert 'not finite' in checker.first_collision(np.array([[0, 0], [np.nan, 1]]))
    assert 'not finite' in checker.first_collision(np.array([[0, 0], [np.inf, 1]]))
    assert 'shape' in checker.first_collision(np.zeros((3, 3)))
    assert 'shape' in checker.first_collision(np.zeros((0, 2)))
    assert not checker.path_is_free([[0, 0], [np.nan, np.nan]])
    assert not checker.point_is_free((np.nan, 0))
    # A point out of the bounds before a non-finite one: the non-finite one is named.
    assert checker.first_collision(np.array([[0, 0], [50, 1], [1, np.nan]])).startswith(
        'point 2 ')
    assert checker.first_collision(np.array([[0, 0], [50, 1], [1, 1]])).startswith('point 1 ')


def test_repeated_points_and_single_point():
    checker = CollisionChecker(scene())
    assert checker.path_is_free([[1, 1], [1, 1], [1, 5]])
    assert not checker.path_is_free([[3, 3]])
    assert not checker.path_is_free([[1, 1], [3, 3], [3, 3]])


def test_first_collision_is_lowest_segment_and_names_right_obstacle():
    checker = CollisionChecker(scene(obstacles=((1, BOX), (7, [(6, 6), (8, 6), (7, 8)]))))
    path = np.array([[0, 7], [9, 7], [9, 3], [0, 3]])
    reason = checker.first_collision(path)
    assert reason.startswith('segment 0') and 'obstacle 7' in reason


def test_empty_scene():
    checker = CollisionChecker(scene(obstacles=()))
    assert checker.path_is_free([[0, 0], [10, 10]])
    assert checker.free_space().area == 100


@settings(max_examples=40, deadline=None)
@given(st.floats(0, 10), st.floats(0, 10), st.floats(0, 10), st.floats(0, 10),
       st.sampled_from([0.0, 0.3]))
def test_agrees_with_buffered_shapely(x0, y0, x1, y1, radius):
    sc = scene(radius=radius, obstacles=((1, BOX), (2, [(6, 1), (9, 2), (7, 4)])))
    checker = CollisionChecker(sc)
    seg = shapely.LineString([(x0, y0), (x1, y1)]) if (x0, y0) != (x1, y1) \
        else shapely.Point(x0, y0)
    free = checker.path_is_free([[x0, y0], [x1, y1]])
    if free:
        # Accepted: no penetration beyond the tolerance.
        for ob in sc.obstacles:
            assert seg.distance(ob.polygon) >= radius - 1e-8
            if radius == 0:
                assert seg.intersection(ob.polygon).area == 0
                assert shapely.intersection(seg, ob.polygon.buffer(-1e-6)).is_empty
        inner = shapely.box(radius, radius, 10 - radius, 10 - radius).buffer(1e-8)
        assert inner.covers(seg)
    else:
        inner = shapely.box(radius, radius, 10 - radius, 10 - radius)
        blocked = not inner.buffer(-1e-8).covers(seg) or any(
            seg.distance(ob.polygon) < radius + 1e-8 if radius
            else seg.intersects(ob.polygon.buffer(1e-8)) for ob in sc.obstacles)
        assert blocked


def test_clearance_and_segments_clear():
    checker = CollisionChecker(scene(radius=0.5))
    assert checker.clearance((3, 5)) == 0.5  # 1.0 from the box, minus the radius
    ok = checker.segments_clear([[0, 5], [0, 5], [0, 1.2], [np.nan, 0]],
                                [[9, 5], [9, 5], [9, 1.2], [1, 1]], extra=0.2)
    assert ok.tolist() == [True, True, True, False]
    assert checker.segments_clear([[0, 5]], [[9, 5]], extra=0.6).tolist() == [False]
    assert checker.segments_clear([[3, 1.6]], [[3, 1.6]]).tolist() == [False]
    assert CollisionChecker(scene(obstacles=())).clearance((1, 1)) == float('inf')


def test_point_robot_shrinks_only_the_obstacles_a_query_meets():
    boxes = [make_obstacle(i, [(2 * i, 1), (2 * i + 1, 1), (2 * i + 1, 2), (2 * i, 2)])
             for i in range(5)]
    scene = Scene(Bounds(0, 0, 10, 4), (0.5, 0.5), (9.5, 3.5), tuple(boxes))
    checker = CollisionChecker(scene)
    assert checker.point_is_free(scene.start)
    assert checker.point_collision((4.5, 1.5)) == 'point [4.5, 1.5] lies inside obstacle 2'
    assert checker.point_is_free((4.0, 1.5))            # on obstacle 2's edge: touching
    made = [k for k, g in enumerate(checker._shrunk_of) if g is not None]
    assert made == [2]                                  # the only one ever a candidate
    # Along obstacle 3's bottom edge: touching, free; 1e-6 inside: a collision.
    assert checker.path_is_free([[5.5, 1.0], [7.5, 1.0]])
    assert checker.first_collision([[5.5, 1.0 + 1e-6], [7.5, 1.0 + 1e-6]]) == (
        'segment 0 ([5.5, 1] -> [7.5, 1]) enters obstacle 3')
    assert checker.segments_clear([[5.5, 1.0]], [[7.5, 1.0]]).tolist() == [True]
    assert checker.segments_clear([[5.5, 1.5]], [[7.5, 1.5]]).tolist() == [False]
    assert sorted(k for k, g in enumerate(checker._shrunk_of) if g is not None) == [2, 3]


@settings(max_examples=80, deadline=None)
@given(st.floats(0.0, 10.0), st.floats(0.0, 10.0), st.sampled_from([0.0, 0.3]),
       st.sampled_from([0.0, 0.05, 0.4, 2.0]))
def test_clearance_up_to_a_limit_is_exact_below_it_and_above_it_beyond(x, y, radius, at_most):
    from cfs_planner.core.scene import Obstacle
    obstacles = (Obstacle(7, _ring_wall()), make_obstacle(8, [(3, 3), (5, 3), (4, 6)]),
                 make_obstacle(9, [(6, 6), (7, 6), (7, 7)]))
    checker = CollisionChecker(Scene(Bounds(0, 0, 10, 10), (0.5, 0.5), (5, 5), obstacles,
                                     robot_radius=radius))
    assert len(checker.parts) > len(obstacles)     # the wall is found through its tiles
    # The oracle: shapely's distance to every original polygon.
    exact = min(shapely.distance(ob.polygon, shapely.Point(x, y)) for ob in obstacles) - radius
    assert checker.clearance((x, y)) == exact
    limited = checker.clearance((x, y), at_most)
    if exact <= at_most:
        assert limited == exact
    else:
        assert limited > at_most


def _ring_wall():
    """Return a wall 0.5 m thick around [1, 9]^2, many vertices: a polygon with a hole."""
    ring = shapely.box(1, 1, 9, 9).difference(shapely.box(1.5, 1.5, 8.5, 8.5))
    return shapely.segmentize(ring, 0.05)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 10.0), st.floats(0.0, 10.0)), min_size=2,
                max_size=6),
       st.sampled_from([0.0, 0.2]))
def test_a_large_polygon_checked_through_tiles_answers_like_shapely(points, radius):
    from cfs_planner.core.scene import Obstacle
    wall = _ring_wall()
    assert shapely.get_num_coordinates(wall) > 300 and wall.is_valid
    sc = Scene(Bounds(0, 0, 10, 10), (0.5, 0.5), (5, 5), (Obstacle(7, wall),),
               robot_radius=radius)
    checker = CollisionChecker(sc)
    assert len(checker.parts) > 4          # the wall is queried through tiles
    path = np.asarray(points)
    inner = shapely.box(radius, radius, 10 - radius, 10 - radius)
    distinct = len(np.unique(path, axis=0)) > 1
    line = shapely.LineString(path) if distinct else shapely.Point(path[0])
    # The oracle: shapely on the original polygon, with the checker's 1e-9 tolerance band.
    d = shapely.distance(line, wall)
    in_bounds = inner.buffer(1e-9).covers(shapely.MultiPoint(path))
    if radius > 0:
        clear = d >= radius - 1e-9 + 1e-12
        blocked = d < radius - 1e-9 - 1e-12
    else:
        clear = not line.intersects(wall.buffer(-1e-9 - 1e-12, join_style='mitre'))
        blocked = line.intersects(wall.buffer(-1e-9 + 1e-12, join_style='mitre')) and d == 0
    if in_bounds and clear:
        assert checker.path_is_free(path), checker.first_collision(path)
    if blocked:
        problem = checker.first_collision(path)
        assert problem is not None and ('obstacle 7' in problem or 'bounds' in problem)


# ---- against the independent oracle, and the edges the mutation run found untested ----

TRIANGLE = [(6, 1), (9, 2), (7, 4)]
_xy = st.floats(-0.5, 10.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(_xy, _xy, _xy, _xy, st.booleans()), min_size=1, max_size=6),
       st.sampled_from([0.0, 0.3]), st.sampled_from([0.0, 0.2]))
def test_segments_clear_agrees_with_shapely_in_batches_and_alone(rows, radius, extra):
    """Batches (repeated points and a NaN row included) and single legs, vs plain shapely."""
    sc = scene(radius=radius, obstacles=((1, BOX), (2, TRIANGLE)))
    checker = CollisionChecker(sc)
    a = np.array([[x0, y0] for x0, y0, _, _, _ in rows])
    b = np.array([[x0, y0] if same else [x1, y1] for x0, y0, x1, y1, same in rows])
    a[len(a) // 2] = np.nan if len(a) > 2 else a[len(a) // 2]
    keep = radius + extra
    expect = []   # None: on the line between clear and not (either answer is right)
    for p, q in zip(a, b):
        if not np.all(np.isfinite(p)):
            expect.append(False)
            continue
        seg = shapely.Point(p) if np.array_equal(p, q) else shapely.LineString([p, q])
        if keep > 0:
            d = min(seg.distance(ob.polygon) for ob in sc.obstacles)
            expect.append(None if abs(d - keep) < 1e-6 else bool(d > keep))
        else:
            deep = any(seg.intersects(ob.polygon.buffer(-1e-6)) for ob in sc.obstacles)
            touch = any(seg.intersects(ob.polygon.buffer(1e-6)) for ob in sc.obstacles)
            expect.append(None if touch and not deep else not deep)
    known = [k for k, e in enumerate(expect) if e is not None]
    got = checker.segments_clear(a, b, extra)
    assert [bool(got[k]) for k in known] == [expect[k] for k in known]
    for k in known:
        assert checker.segments_clear(a[k], b[k], extra).tolist() == [expect[k]]


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_xy, _xy, _xy, _xy), min_size=2, max_size=30),
       st.sampled_from([0.0, 0.3]), st.sampled_from([0.0, 0.2]))
def test_segments_clear_of_lines_only_agrees_with_each_line_alone(rows, radius, extra):
    """Batches of finite lines only (the search's legs, made in one call) vs plain shapely."""
    sc = scene(radius=radius, obstacles=((1, BOX), (2, TRIANGLE)))
    checker = CollisionChecker(sc)
    a = np.array([[x0, y0] for x0, y0, _, _ in rows])
    b = np.array([[x1, y1] for _, _, x1, y1 in rows])
    b[(a == b).all(axis=1)] += 0.5          # no repeated point: lines only
    keep = radius + extra
    got = checker.segments_clear(a, b, extra)
    assert got.dtype == bool and got.shape == (len(rows),)
    for k, (p, q) in enumerate(zip(a, b)):
        seg = shapely.LineString([p, q])
        if keep > 0:
            d = min(seg.distance(ob.polygon) for ob in sc.obstacles)
            if abs(d - keep) > 1e-6:
                assert got[k] == (d > keep), k
        else:
            deep = any(seg.intersects(ob.polygon.buffer(-1e-6)) for ob in sc.obstacles)
            touch = any(seg.intersects(ob.polygon.buffer(1e-6)) for ob in sc.obstacles)
            if deep or not touch:
                assert got[k] == (not deep), k


def test_segments_clear_without_obstacles_and_with_a_negative_extra():
    empty = CollisionChecker(scene(obstacles=()))
    assert empty.segments_clear([[1, 1], [np.nan, 1]], [[2, 2], [3, 3]]).tolist() == [True, False]
    checker = CollisionChecker(scene())
    # A negative extra counts as none: a segment through the box is still blocked.
    assert checker.segments_clear([[0, 3], [1, 1]], [[9, 3], [1, 9]], extra=-1.0).tolist() \
        == [False, True]
    assert checker.segments_clear([[0, 3]], [[9, 3]], extra=-1.0).tolist() == [False]
    # Segments just clear of the default (zero) extra, for a disc robot of radius 0.5.
    disc = CollisionChecker(scene(radius=0.5))
    assert disc.segments_clear([[0, 1.45], [0, 1.55]], [[9, 1.45], [9, 1.55]]).tolist() \
        == [True, False]
    assert disc.segments_clear([[3, 1.55], [3, 1.45]], [[3, 1.55], [3, 1.45]]).tolist() \
        == [False, True]   # repeated points: the point itself


@pytest.mark.parametrize('radius', [0.0, 0.5])
def test_every_side_of_the_bounds_keeps_the_radius_and_only_the_tolerance(radius):
    checker = CollisionChecker(scene(radius=radius))
    lo, hi = radius, 10.0 - radius
    for x, y in ((lo, 5), (hi, 5), (5, lo), (5, hi)):
        assert checker.point_is_free((x, y)), (x, y)
        assert checker.path_is_free([[x, y], [5, 5]])
        assert checker.path_is_free([[5, 5], [x, y]])
    for x, y in ((lo - 1e-6, 5), (hi + 1e-6, 5), (5, lo - 1e-6), (5, hi + 1e-6)):
        assert not checker.point_is_free((x, y)), (x, y)
        assert checker.first_collision([[5, 5], [x, y]]).startswith('point 1')


def test_the_first_bad_point_is_the_one_named():
    checker = CollisionChecker(scene())
    reason = checker.first_collision([[0, 0], [1, 1], [np.nan, 1], [1, np.inf], [1, 1]])
    assert reason.startswith('point 2 ')
    reason = checker.first_collision([[0, 0], [11, 1], [12, 1], [1, 1]])
    assert reason.startswith('point 1 [11, 1]')
    assert checker.first_collision([[1, 1]]) is None
    assert checker.first_collision([[3, 3]]).startswith('point 0: point [3, 3] lies inside')
    # A repeated point inside the box is a collision of its own segment.
    assert checker.first_collision([[1, 1], [1, 1], [3, 3], [3, 3]]).startswith('segment 1')
    assert checker.first_collision([[1, 3], [3, 3], [3, 3]]).startswith('segment 0')
    # Only the repeated point is inside (a small box around it, away from segment 0).
    small = CollisionChecker(scene(obstacles=((1, [(3, 5), (3.2, 5), (3.2, 5.2), (3, 5.2)]),)))
    assert small.first_collision([[1, 5.1], [1, 5.1], [3.1, 5.1], [3.1, 5.1]]).startswith(
        'segment 1')
    assert small.first_collision([[3.1, 1], [3.1, 1], [3.1, 5.1], [3.1, 5.1]]) \
        == 'segment 1 ([3.1, 1] -> [3.1, 5.1]) enters obstacle 1'
    assert small.first_collision([[1, 1], [3.1, 5.1], [3.1, 5.1]]).startswith('segment 0')
    assert small.first_collision([[1, 1], [1, 1], [3.1, 5.1]]).startswith('segment 1')


def test_malformed_points_and_paths_give_a_reason_not_an_exception():
    checker = CollisionChecker(scene())
    assert checker.first_collision([[0, 'x']]) == 'path is not an array of numbers'
    assert checker.first_collision([[0, {}]]) == 'path is not an array of numbers'
    assert 'not a finite [x, y]' in checker.point_collision([1, 2, 3])
    assert 'not a finite [x, y]' in checker.point_collision([np.nan, 2])
    assert 'not a finite [x, y]' in checker.point_collision([1])


def test_clearance_and_free_space_of_a_disc_robot():
    checker = CollisionChecker(scene(radius=0.5))
    assert checker.clearance((3, 6)) == pytest.approx(1.5)
    assert checker.clearance((3, 3)) == -0.5
    expect = shapely.box(0.5, 0.5, 9.5, 9.5).difference(shapely.box(*BOX[0], *BOX[2]).buffer(0.5))
    assert checker.free_space().symmetric_difference(expect).area < 1e-2
    point = CollisionChecker(scene())
    assert point.free_space().area == pytest.approx(100 - 4)
    assert CollisionChecker(scene(radius=5.0)).free_space().area == 0   # a point of room
    assert CollisionChecker(scene(radius=5.1)).free_space().is_empty


@pytest.mark.parametrize('batch', [False, True])
def test_segments_clear_keeps_the_extra_clearance(batch):
    """Alone (the single-leg shortcut) and in a batch: radius + extra, not the radius only."""
    def clear(checker, a, b, extra):
        if batch:   # with a far clear segment in front, so the row index matters too
            return checker.segments_clear([[9, 9], a], [[9.5, 9.5], b], extra).tolist()[1]
        return checker.segments_clear([a], [b], extra).tolist()[0]
    disc = CollisionChecker(scene(radius=0.3))
    assert not clear(disc, (0, 1.6), (9, 1.6), 0.2)     # 0.4 from the box: < 0.5
    assert clear(disc, (0, 1.4), (0.5, 1.4), 0.2)       # 0.6 away (and far from the bounds)
    assert clear(disc, (0, 1.6), (9, 1.6), 0.0)
    assert not clear(disc, (0, 1.75), (9, 1.75), -0.2)  # a negative extra counts as none
    point = CollisionChecker(scene())
    assert not clear(point, (0, 3), (9, 3), 0.0)        # through the box
    assert clear(point, (0, 2), (9, 2), 0.0)            # along its edge: allowed
    assert not clear(point, (0, 1.9), (9, 1.9), 0.2)    # 0.1 from it, 0.2 asked
    assert clear(point, (0, 1.7), (9, 1.7), 0.2)
    for k in range(4):    # one NaN coordinate, anywhere, makes the leg unusable
        ends = [0.5, 0.5, 1.0, 1.0]
        ends[k] = np.nan
        assert not clear(point, ends[:2], ends[2:], 0.0), k


def test_a_point_exactly_at_the_tolerance_outside_the_bounds_still_has_its_segments_checked():
    """The quick bounds filter and the bounds message must agree to the last float."""
    t = 1e-9
    checker = CollisionChecker(scene())
    for x, y in ((0.0 - t, 5.0), (10.0 + t, 5.0), (5.0, 0.0 - t), (5.0, 10.0 + t)):
        assert checker.point_is_free((x, y)), (x, y)
    for end in ((3.0, 0.0 - t), (3.0, 10.0 + t), (3.0, 0.0), (3.0, 10.0)):
        through = [end, (3.0, 10.0 if end[1] < 5 else 0.0)]   # across the box, vertically
        assert 'enters obstacle 1' in checker.first_collision(through), end
    for end in ((0.0 - t, 3.0), (10.0 + t, 3.0), (0.0, 3.0), (10.0, 3.0)):
        through = [end, (10.0 if end[0] < 5 else 0.0, 3.0)]   # across it, horizontally
        assert 'enters obstacle 1' in checker.first_collision(through), end


def test_free_space_is_empty_when_the_radius_leaves_no_room_in_one_direction():
    narrow = Scene(Bounds(0, 0, 10, 4), (3, 2), (7, 2), robot_radius=2.5)
    assert CollisionChecker(narrow).free_space().is_empty
    wide = Scene(Bounds(0, 0, 4, 10), (2, 3), (2, 7), robot_radius=2.5)
    assert CollisionChecker(wide).free_space().is_empty


@settings(max_examples=80, deadline=None)
@given(st.lists(st.tuples(st.floats(0.3, 9.7), st.floats(0.3, 9.7)), min_size=2, max_size=9)
       .flatmap(lambda pts: st.tuples(st.just(pts), st.integers(1, 40))),
       st.sampled_from([0.0, 0.25]))
def test_a_path_of_many_segments_is_judged_as_its_segments_are_one_by_one(drawn, radius):
    """The whole path as one line first: the verdict and segment named are the segments'."""
    corners, per_leg = drawn
    # Legs cut into ``per_leg`` pieces, the corners repeated at times (zero-length
    # segments).
    points = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:]):
        for t in np.linspace(0.0, 1.0, per_leg + 1)[1:]:
            points.append(tuple(np.asarray(a) + t * (np.asarray(b) - np.asarray(a))))
        if per_leg % 3 == 0:
            points.extend([b] * per_leg)
    obstacles = ((1, BOX), (2, TRIANGLE), (3, [(1, 6), (3, 6), (3, 6.5), (1, 6.5)]))
    checker = CollisionChecker(scene(radius=radius, obstacles=obstacles))
    polys = [shapely.Polygon(p) for _, p in obstacles]
    path = np.asarray(points)
    lines = [shapely.LineString(path[i:i + 2]) if not np.all(path[i] == path[i + 1])
             else shapely.Point(path[i]) for i in range(len(path) - 1)]

    # The oracle per segment, with the checker's 1e-9 tolerance band either side.
    def verdict(geom):
        if radius > 0:
            d = min(shapely.distance(geom, p) for p in polys)
            return ('free' if d >= radius - 1e-9 + 1e-12 else
                    'blocked' if d < radius - 1e-9 - 1e-12 else 'either')
        grow = [shapely.buffer(p, -1e-9 + 1e-12, join_style='mitre') for p in polys]
        shrink = [shapely.buffer(p, -1e-9 - 1e-12, join_style='mitre') for p in polys]
        if not any(geom.intersects(p) for p in shrink):
            return 'free'
        return 'blocked' if any(geom.intersects(p) for p in grow) else 'either'

    verdicts = [verdict(g) for g in lines]
    problem = checker.first_collision(path)
    if all(v == 'free' for v in verdicts):
        assert problem is None
    if 'blocked' in verdicts:
        assert problem is not None and problem.startswith('segment ')
        named = int(problem.split()[1])
        assert named <= verdicts.index('blocked')
        assert verdicts[named] != 'free'


def test_checkers_of_one_obstacle_tuple_share_its_index_and_a_new_tuple_gets_its_own():
    from cfs_planner.core.scene import Obstacle
    sc = scene(radius=0.2)
    first, second = CollisionChecker(sc), CollisionChecker(sc)
    assert first.tree is second.tree                    # one map, many plans: indexed once
    gathered = tuple(ob for ob in sc.obstacles)          # a new tuple, as the node makes
    assert gathered is not sc.obstacles
    again = Scene(sc.bounds, sc.start, sc.goal, gathered, robot_radius=0.2)
    assert CollisionChecker(again).tree is first.tree   # the same obstacles, a new tuple
    box = Obstacle(9, shapely.box(6, 6, 7, 7))
    more = Scene(sc.bounds, sc.start, sc.goal, sc.obstacles + (box,), robot_radius=0.2)
    other = CollisionChecker(more)
    assert other.tree is not first.tree and other.ids == [1, 9]
    assert 'obstacle 9' in other.first_collision([[5, 6.5], [8, 6.5]])
    assert first.path_is_free([[5, 6.5], [8, 6.5]])    # the first scene has no box


@pytest.mark.parametrize('radius', [0.0, 0.2])
def test_a_checker_built_on_a_recent_tuple_answers_as_one_built_from_scratch(radius):
    from cfs_planner.core.cache import clear_caches
    from cfs_planner.core.scene import Obstacle
    rng = np.random.default_rng(3)
    sc = scene(radius=radius)
    obstacles = sc.obstacles
    CollisionChecker(sc)
    grown = []
    for k in range(3):    # a box, then another on top: each tuple extends the one before
        x, y = rng.uniform(1, 8, 2)
        obstacles = obstacles + (Obstacle(20 + k, shapely.box(x, y, x + 0.8, y + 0.5)),)
        grown.append(Scene(sc.bounds, sc.start, sc.goal, obstacles, robot_radius=radius))
    derived = [CollisionChecker(s) for s in grown]
    clear_caches()
    scratch = [CollisionChecker(s) for s in grown]
    a = rng.uniform(0.5, 9.5, (300, 2))
    b = a + rng.normal(0, 1.5, (300, 2))
    for one, two in zip(derived, scratch):
        assert one.ids == two.ids
        np.testing.assert_array_equal(one.segments_clear(a, b, extra=0.05),
                                      two.segments_clear(a, b, extra=0.05))
        for k in range(0, 300, 7):
            assert one.segments_clear(a[k], b[k])[0] == two.segments_clear(a[k], b[k])[0]
            assert one.point_collision(a[k]) == two.point_collision(a[k])
            path = [a[k], b[k], a[k + 1]]
            assert one.first_collision(path) == two.first_collision(path)


def test_a_path_of_one_repeated_point_and_a_long_one_blocked_at_its_end():
    checker = CollisionChecker(scene(radius=0.1))
    still = [[1.0, 1.0]] * 14 + [[1.0, 1.5]]                   # 13 zero-length segments
    assert checker.path_is_free(still)
    inside = [[3.0, 3.0]] * 14 + [[3.0, 3.5]]                  # ... in the box
    assert 'segment 0 ' in checker.first_collision(inside)
    through = [[0.5, 5.0], [0.5, 6.0]] * 8 + [[0.5, 3.0], [5.0, 3.0]]   # the box, at the end
    problem = checker.first_collision(through)
    assert problem.startswith(f'segment {len(through) - 2} ') and 'obstacle 1' in problem


@pytest.mark.parametrize('radius', [0.0, 0.3])
def test_points_asked_together_get_the_answers_shapely_gives_each(radius):
    # Overlapping obstacles: a point in both must name the first of them.
    sc = scene(radius=radius, obstacles=((1, BOX), (2, [(3, 3), (6, 3), (6, 6), (3, 6)]),
                                         (3, [(7, 1), (9, 2), (8, 4)])))
    rng = np.random.default_rng(11)
    points = [tuple(p) for p in rng.uniform(-0.5, 10.5, (150, 2))]
    points += [(3.5, 3.5), (2.0, 3.0), (4.0, 4.1), (5.0, 6.2), (np.nan, 1.0), (1.0, np.inf)]
    points += points[:20] + points[150:154]                 # asked twice in one call
    checker = CollisionChecker(sc)
    together = checker.points_collision([np.array(p) for p in points])
    inner = shapely.box(radius, radius, 10 - radius, 10 - radius).buffer(1e-10)
    for p, problem in zip(points, together):
        if not np.all(np.isfinite(p)):
            assert 'not a finite [x, y]' in problem
            continue
        point = shapely.Point(p)
        if not inner.covers(point):
            assert 'bounds' in problem, (p, problem)
            continue
        met = [ob.id for ob in sc.obstacles
               if (point.distance(ob.polygon) < radius - 1e-9 if radius
                   else ob.polygon.buffer(-1e-9).intersects(point))]
        if not met:
            assert problem is None, (p, problem)
        else:
            assert problem is not None and f'obstacle {met[0]}' in problem, (p, problem)
            assert ('inside' in problem) == (point.distance(
                sc.obstacles[met[0] - 1].polygon) <= 1e-9), (p, problem)
    # One at a time, on a new checker and again on this one: the same answers.
    fresh = CollisionChecker(sc)
    assert [fresh.point_collision(np.array(p)) for p in points] == together
    assert [checker.point_collision(p) for p in points] == together
