"""Half-planes of the convex feasible set: offsets, separation, penetration, reach."""
import math

from cfs_planner.core.feasible_set import segment_halfplanes
from cfs_planner.core.obstacles.model import assemble
from cfs_planner.core.separation import candidate_pairs, pair_geometry
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely

SQUARE = np.array([[1.0, -1.0], [3.0, -1.0], [3.0, 1.0], [1.0, 1.0]])


def square_model(radius=0.0):
    return assemble('polygon', [SQUARE], [radius], [7])


def one(path, model, inflation, reach=np.inf):
    hp = segment_halfplanes(np.asarray(path, dtype=float), model, inflation, reach)
    assert len(hp) == 1
    return hp


def test_segment_above_square_gets_horizontal_half_plane_at_exact_offset():
    hp = one([[0.0, 2.0], [4.0, 2.0]], square_model(), 0.25)
    np.testing.assert_allclose(hp.normal[0], [0.0, 1.0], atol=1e-12)
    assert hp.offset[0] == pytest.approx(1.25, abs=1e-12)
    assert hp.distance[0] == pytest.approx(1.0, abs=1e-12)
    assert not hp.penetrating[0]
    assert hp.segment[0] == 0 and hp.piece[0] == 0


def test_vertex_closest_gives_diagonal_normal_through_the_corner():
    hp = one([[4.0, 2.0], [5.0, 3.0]], square_model(), 0.1)
    np.testing.assert_allclose(hp.normal[0], [math.sqrt(0.5)] * 2, atol=1e-12)
    # Support of the square along (1, 1)/sqrt(2) is at (3, 1): 4/sqrt(2), plus inflation.
    assert hp.offset[0] == pytest.approx(4.0 / math.sqrt(2.0) + 0.1, abs=1e-12)
    assert hp.distance[0] == pytest.approx(math.sqrt(2.0), abs=1e-12)


def test_disc_radius_adds_to_the_offset():
    hp = one([[0.0, 2.0], [4.0, 2.0]], square_model(radius=0.3), 0.25)
    assert hp.offset[0] == pytest.approx(1.55, abs=1e-12)


def test_circle_piece_is_a_single_vertex_with_radius():
    model = assemble('circle', [np.array([[2.0, 0.0]])], [0.5], [1])
    hp = one([[0.0, 1.0], [4.0, 1.0]], model, 0.1)
    np.testing.assert_allclose(hp.normal[0], [0.0, 1.0], atol=1e-12)
    assert hp.offset[0] == pytest.approx(0.6, abs=1e-12)
    # A segment straight through the centre still gets a usable exit direction.
    hp = one([[0.0, 0.0], [4.0, 0.0]], model, 0.1)
    assert hp.penetrating[0]
    assert abs(hp.normal[0][1]) == pytest.approx(1.0)
    assert hp.offset[0] == pytest.approx(0.6, abs=1e-12)


def test_zero_length_segment_outside_and_inside():
    hp = one([[5.0, 0.5], [5.0, 0.5]], square_model(), 0.0)
    np.testing.assert_allclose(hp.normal[0], [1.0, 0.0], atol=1e-12)
    assert hp.offset[0] == pytest.approx(3.0)
    # A point inside, nearest to the top edge: leave upwards.
    hp = one([[2.0, 0.8], [2.0, 0.8]], square_model(), 0.0)
    assert hp.penetrating[0]
    np.testing.assert_allclose(hp.normal[0], [0.0, 1.0], atol=1e-12)
    assert hp.offset[0] == pytest.approx(1.0)


def test_crossing_segment_with_both_ends_outside_is_penetrating():
    # Both ends are outside and far from every vertex: only the separating-axis test
    # notices that the segment passes through the square.
    hp = one([[-1.0, 0.2], [5.0, 0.2]], square_model(), 0.01)
    assert hp.penetrating[0]
    assert hp.distance[0] == 0.0
    np.testing.assert_allclose(hp.normal[0], [0.0, 1.0], atol=1e-12)  # 0.8 up beats 1.2 down
    assert hp.offset[0] == pytest.approx(1.01)
    assert hp.violation(np.array([[-1.0, 0.2], [5.0, 0.2]]))[0] == pytest.approx(0.81)


def test_segment_inside_square_leaves_by_the_nearest_side():
    hp = one([[1.5, 0.5], [2.5, 0.6]], square_model(), 0.0)
    assert hp.penetrating[0]
    n, h = hp.normal[0], hp.offset[0]
    # Moving the segment along n until both ends meet the half-plane clears the square,
    # and that move is the shortest among the square's four sides (0.5 up).
    a, b = np.array([1.5, 0.5]), np.array([2.5, 0.6])
    shift = max(h - n @ a, h - n @ b) + 1e-9
    assert shift == pytest.approx(0.5, abs=1e-9)
    moved = shapely.LineString([a + shift * n, b + shift * n])
    assert not moved.intersects(shapely.Polygon(SQUARE).buffer(-1e-7))


def test_reach_drops_unreachable_pieces_and_keeps_reachable_ones():
    far = np.array([[10.0, 10.0], [11.0, 10.0], [11.0, 11.0], [10.0, 11.0]])
    model = assemble('polygon', [SQUARE, far], [0.0, 0.0], [1, 2])
    path = np.array([[0.0, 2.0], [4.0, 2.0]])
    hp = segment_halfplanes(path, model, 0.1, reach=1.0)
    assert hp.piece.tolist() == [0]
    hp = segment_halfplanes(path, model, 0.1, reach=0.85)
    assert len(hp) == 0                 # distance 1 > 0.1 + 0.85
    hp = segment_halfplanes(path, model, 0.1, reach=np.inf)
    assert sorted(hp.piece.tolist()) == [0, 1]


def test_half_planes_are_sorted_by_segment_and_counted():
    path = np.array([[0.0, 2.0], [2.0, 2.0], [4.0, 2.0], [4.0, -2.0]])
    hp = segment_halfplanes(path, square_model(), 0.0)
    assert hp.segment.tolist() == sorted(hp.segment.tolist())
    assert hp.counts_per_segment(3).tolist() == [1, 1, 1]


def test_empty_model_and_single_point_path():
    empty = assemble('polygon', [], [], [])
    assert len(segment_halfplanes(np.zeros((5, 2)), empty, 0.1)) == 0
    assert len(segment_halfplanes(np.zeros((1, 2)), square_model(), 0.1)) == 0


@st.composite
def convex_piece(draw):
    k = draw(st.integers(1, 7))
    pts = np.array(draw(st.lists(st.tuples(st.floats(-2, 2), st.floats(-2, 2)),
                                 min_size=k, max_size=k)))
    if k >= 3:
        hull = shapely.MultiPoint(pts).convex_hull
        if hull.geom_type != 'Polygon' or hull.area < 1e-3:
            pts = pts[:1]
        else:
            ring = np.asarray(hull.exterior.coords)[:-1]
            pts = ring if shapely.LinearRing(ring).is_ccw else ring[::-1]
    else:
        pts = pts[:1]
    radius = draw(st.floats(0.0, 1.0)) if len(pts) == 1 else 0.0
    return pts, radius


points = st.tuples(st.floats(-5, 5), st.floats(-5, 5))


@settings(max_examples=150, deadline=None)
@given(convex_piece(), points, points, points, points, st.floats(0.0, 0.5))
def test_both_ends_on_the_feasible_side_means_the_segment_misses_the_inflated_piece(
        piece, a, b, a2, b2, inflation):
    pts, radius = piece
    model = assemble('polygon' if len(pts) > 1 else 'circle', [pts], [radius], [1])
    ref = np.array([a, b], dtype=float)
    hp = segment_halfplanes(ref, model, inflation)
    assert len(hp) == 1
    n, h = hp.normal[0], hp.offset[0]
    assert np.linalg.norm(n) == pytest.approx(1.0)
    # Any new segment whose two ends satisfy n.x >= h: push the random ends onto that side.
    ends = []
    for p in (np.array(a2), np.array(b2)):
        gap = h - n @ p
        ends.append(p + max(gap, 0.0) * n)
    geom = shapely.Point(pts[0]) if len(pts) == 1 else shapely.Polygon(pts)
    seg = shapely.LineString(ends) if not np.allclose(ends[0], ends[1]) else \
        shapely.Point(ends[0])
    assert seg.distance(geom) >= radius + inflation - 1e-7
    # The reference itself satisfies its half-plane exactly when it clears the piece.
    true_gap = shapely.LineString(ref).distance(geom) if not np.allclose(a, b) else \
        shapely.Point(a).distance(geom)
    assert hp.distance[0] == pytest.approx(true_gap, abs=1e-7)
    if true_gap > radius + inflation + 1e-9:
        assert hp.violation(ref)[0] <= 1e-12
    elif true_gap < radius + inflation - 1e-9:
        assert hp.violation(ref)[0] > 0.0


@settings(max_examples=60, deadline=None)
@given(convex_piece(), points, points)
def test_penetration_normal_is_an_exit_direction(piece, a, b):
    pts, radius = piece
    if len(pts) < 3:
        return
    geom = shapely.Polygon(pts)
    a, b = np.array(a), np.array(b)
    if np.allclose(a, b) or not shapely.LineString([a, b]).intersects(geom):
        return
    dist, normal, support, pen = pair_geometry(a[None], b[None], pts[None], np.array([3]))
    assert pen[0] and dist[0] == 0.0
    n = normal[0]
    shift = support[0] - min(n @ a, n @ b)
    assert shift >= -1e-12
    moved = shapely.LineString([a + (shift + 1e-6) * n, b + (shift + 1e-6) * n])
    assert moved.distance(geom) > 0.0
    # It is the shortest way out along any of the polygon's edge normals.
    for v, w in zip(pts, np.roll(pts, -1, axis=0)):
        if np.linalg.norm(w - v) < 1e-9:
            continue
        m = np.array([w[1] - v[1], v[0] - w[0]]) / np.linalg.norm(w - v)
        depth = (pts @ m).max() - min(m @ a, m @ b)
        assert shift <= depth + 1e-9


def test_a_segment_through_overlapping_circles_is_pushed_to_one_side():
    """Centres on both sides of the segment: per-circle normals would point both ways."""
    model = assemble('circle', [np.array([[1.0, 0.1]]), np.array([[1.6, -0.1]])],
                     [0.4, 0.4], [1, 1])
    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    hp = segment_halfplanes(path, model, 0.0)
    assert len(hp) == 2
    side = hp.normal[:, 1]
    assert np.all(side > 0.99) or np.all(side < -0.99)  # both the same way
    # A point satisfying both exists (the old opposite normals left none).
    y = np.max(hp.offset * np.sign(side))
    assert np.all(hp.normal @ np.array([1.3, np.sign(side[0]) * y]) >= hp.offset - 1e-12)
    # Each half-plane still keeps the segment out of its disc.
    for k in range(2):
        c, r = model.vertices[hp.piece[k], 0], model.radii[hp.piece[k]]
        assert hp.offset[k] - hp.normal[k] @ c >= r - 1e-12


def test_a_violated_half_plane_pointing_out_of_the_bounds_is_replaced():
    """A wall standing on the floor: its bottom edge's normal leaves no room above y=0."""
    wall = np.array([[6.0, 0.0], [6.3, 0.0], [6.3, 4.6], [6.0, 4.6]])
    model = assemble('polygon', [wall], [0.0], [3])
    path = np.array([[5.9, 0.001], [6.4, 0.002]])
    box = (np.array([0.001, 0.001]), np.array([12.0, 6.0]))
    plain = segment_halfplanes(path, model, 0.001)
    fixed = segment_halfplanes(path, model, 0.001, box=box)
    assert plain.normal[0] @ [0, -1] > 0.99  # out through the floor
    n = fixed.normal[0]
    room = max(n[0] * box[0][0], n[0] * box[1][0]) + max(n[1] * box[0][1], n[1] * box[1][1])
    assert room >= fixed.offset[0]
    support = max(n @ v for v in wall)
    assert fixed.offset[0] == pytest.approx(support + 0.001)


def test_point_halfplanes_bind_each_point_alone():
    from cfs_planner.core.feasible_set import point_halfplanes
    model = assemble('circle', [np.array([[2.0, 0.0]])], [0.5], [1])
    path = np.array([[0.0, 0.0], [2.0, 0.8], [4.0, 0.8], [6.0, 0.0]])
    hp = point_halfplanes(path, model, 0.0, reach=1.0)
    assert len(hp) == 1 and hp.segment[0] == 1 and hp.ends[0] == 1
    np.testing.assert_allclose(hp.normal[0], [0.0, 1.0], atol=1e-12)  # the seed's tangent
    assert hp.offset[0] == pytest.approx(0.5)
    points, rows = hp.incidences()
    assert points.tolist() == [1] and rows.tolist() == [0]
    moved = path.copy()
    moved[2] = [2.0, 0.0]  # inside, but point 2 is not bound by this half-plane
    assert hp.violation(moved)[0] == 0.0
    moved[1] = [2.0, 0.2]
    assert hp.violation(moved)[0] == pytest.approx(0.3)


# Lengths whose square is a subnormal float: 1 / length^2 overflowed to inf (and inf * 0 gave
# NaN), printing "overflow/invalid value encountered" RuntimeWarnings; such a segment or
# edge is a point now.
TINY = 7.228910047923076e-161


def no_runtime_warning(fn, *args, **kwargs):
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('error', RuntimeWarning)
        return fn(*args, **kwargs)


def test_a_float_tiny_segment_on_a_point_piece_gives_a_finite_half_plane():
    model = assemble('polygon', [np.array([[0.0, 0.0]])], [0.0], [1])
    path = np.array([[0.0, 0.0], [0.0, TINY]])
    hp = no_runtime_warning(segment_halfplanes, path, model, 0.25)
    assert len(hp) == 1 and hp.penetrating[0] and hp.distance[0] == 0.0
    np.testing.assert_array_equal(hp.normal[0], [0.0, 1.0])  # the zero-length fallback
    assert hp.offset[0] == pytest.approx(0.25, abs=1e-15)


def test_a_float_tiny_segment_is_treated_as_the_point_it_is():
    path = np.array([[0.0, 0.0], [TINY, 0.0]])
    hp = no_runtime_warning(one, path, square_model(), 0.25)
    np.testing.assert_allclose(hp.normal[0], [-1.0, 0.0], atol=1e-15)
    assert hp.offset[0] == pytest.approx(-0.75, abs=1e-12)
    assert hp.distance[0] == pytest.approx(1.0, abs=1e-12)
    assert not hp.penetrating[0]
    point = no_runtime_warning(one, path[[0, 0]], square_model(), 0.25)
    np.testing.assert_allclose(hp.normal, point.normal, atol=1e-15)
    np.testing.assert_allclose(hp.offset, point.offset, atol=1e-15)


def test_a_piece_with_a_float_tiny_edge_keeps_its_other_edges():
    piece = np.array([[0.0, 0.0], [TINY, 0.0], [0.0, 1.0]])   # CCW, one edge of TINY
    model = assemble('polygon', [piece], [0.0], [1])
    path = np.array([[-1.0, -1.0], [-1.0, 2.0]])
    hp = no_runtime_warning(one, path, model, 0.1)
    np.testing.assert_allclose(hp.normal[0], [-1.0, 0.0], atol=1e-12)
    assert hp.offset[0] == pytest.approx(0.1, abs=1e-12)
    assert hp.distance[0] == pytest.approx(1.0, abs=1e-12)
    inside = np.array([[0.0, 0.5], [TINY, 0.5]])   # from inside: out by the long edge x=0
    hp = no_runtime_warning(one, inside, model, 0.1)
    assert hp.penetrating[0]
    assert np.all(np.isfinite(hp.normal)) and np.linalg.norm(hp.normal[0]) == pytest.approx(1)
    assert hp.offset[0] - hp.normal[0] @ inside[0] >= 0.1 - 1e-12   # a real exit


def test_a_float_tiny_segment_whose_exit_leaves_the_box_gets_one_inside_it():
    # Square first edge on top: the penetration axis is +y, which the box (below the
    # square) does not allow; only -y leaves room, and the segment normals are no axes.
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    model = assemble('polygon', [square], [0.0], [1])
    path = np.array([[0.0, 0.0], [TINY, 0.0]])
    box = (np.array([-0.5, -5.0]), np.array([0.5, -1.5]))
    plain = no_runtime_warning(segment_halfplanes, path, model, 0.1)
    assert plain.normal[0] @ [0.0, 1.0] > 0.99
    fixed = no_runtime_warning(segment_halfplanes, path, model, 0.1, box=box)
    np.testing.assert_allclose(fixed.normal[0], [0.0, -1.0], atol=1e-12)
    assert fixed.offset[0] == pytest.approx(1.1, abs=1e-12)


def test_point_halfplanes_near_the_origin_raise_no_warning():
    from cfs_planner.core.feasible_set import point_halfplanes
    piece = np.array([[TINY, 0.0], [2 * TINY, 0.0], [2 * TINY, TINY]])
    model = assemble('polygon', [piece], [0.0], [1])
    path = np.array([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    hp = no_runtime_warning(point_halfplanes, path, model, 0.5)
    assert len(hp) == 1 and np.all(np.isfinite(hp.normal)) and np.all(np.isfinite(hp.offset))
    assert hp.offset[0] - hp.normal[0] @ path[1] == pytest.approx(0.5, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(300, 600), st.floats(0.0, 2.0))
def test_candidate_pairs_from_the_box_tree_are_those_of_the_full_test(seed, pieces, reach):
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 50, size=(pieces, 2))
    bbox = np.hstack([lo, lo + rng.uniform(0.01, 3.0, size=(pieces, 2))])
    path = rng.uniform(-5, 55, size=(30, 2))
    per_segment = rng.uniform(0, reach, size=29)
    tree = shapely.STRtree(shapely.box(*bbox.T))
    for r in (reach, per_segment):
        full = candidate_pairs(path, bbox, r)
        fast = candidate_pairs(path, bbox, r, tree)
        # The full test, written out: the gap between the segment's box and the piece's.
        a, b = path[:-1], path[1:]
        lo_s, hi_s = np.minimum(a, b), np.maximum(a, b)
        rr = np.broadcast_to(r, (29,))
        expect = [(s, p) for s in range(29) for p in range(pieces)
                  if max(0, bbox[p, 0] - hi_s[s, 0], lo_s[s, 0] - bbox[p, 2]) ** 2
                  + max(0, bbox[p, 1] - hi_s[s, 1], lo_s[s, 1] - bbox[p, 3]) ** 2 <= rr[s] ** 2]
        assert list(zip(*full)) == expect
        assert list(zip(*fast)) == expect
