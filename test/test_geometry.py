"""Convex decomposition: exact cover, convex pieces, for every kind of input polygon."""
from cfs_planner.geometry import (
    convex_decomposition, drop_collinear, is_convex_ring, pieces_union, signed_area,
    split_convex)
from cfs_planner.scene import make_obstacle
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon


def assert_exact_cover(polygon, pieces, max_vertices=12):
    assert pieces, 'no pieces'
    for ring in pieces:
        assert ring.ndim == 2 and ring.shape[1] == 2 and len(ring) >= 3
        assert not np.allclose(ring[0], ring[-1]), 'closing point kept'
        assert is_convex_ring(ring), f'non-convex piece {ring.tolist()}'
        assert signed_area(ring) > 0, 'piece not CCW'
        assert len(drop_collinear(ring)) == len(ring), 'collinear vertex kept'
        if max_vertices is not None:
            assert len(ring) <= max_vertices
    union = pieces_union(pieces)
    scale = max(polygon.area, 1.0)
    assert union.symmetric_difference(polygon).area <= 1e-9 * scale
    # Interiors disjoint: the areas add up to the polygon's area.
    total = sum(Polygon(r).area for r in pieces)
    assert total == pytest.approx(polygon.area, rel=1e-9, abs=1e-12)


def test_convex_input_stays_one_piece_either_orientation():
    cw = Polygon([(2, 0), (3, 4), (4, 4), (5, 0)][::-1])
    for poly in (Polygon([(2, 0), (3, 4), (4, 4), (5, 0)]), cw):
        pieces = convex_decomposition(poly)
        assert len(pieces) == 1
        assert_exact_cover(poly, pieces)


def test_collinear_and_repeated_vertices_are_dropped():
    poly = Polygon([(0, 0), (1, 0), (2, 0), (2, 0), (2, 2), (0, 2), (0, 1)])
    pieces = convex_decomposition(poly)
    assert len(pieces) == 1
    assert len(pieces[0]) == 4
    assert_exact_cover(poly, pieces)


def test_non_convex_seed_obstacle_two():
    poly = Polygon([(6, 4), (7, 5), (6, 6), (8, 6), (8, 4)])
    pieces = convex_decomposition(poly)
    assert len(pieces) == 2
    assert_exact_cover(poly, pieces)


def test_u_shape_and_comb():
    u_shape = Polygon([(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)])
    assert_exact_cover(u_shape, convex_decomposition(u_shape))
    comb = [(0, 0), (10, 0), (10, 1)]
    for i in range(10, 0, -2):
        comb += [(i, 3), (i - 1, 3), (i - 1, 1)]
    comb += [(0, 1)]
    poly = Polygon(comb)
    assert poly.is_valid
    assert_exact_cover(poly, convex_decomposition(poly))


def test_polygon_with_holes():
    poly = Polygon([(0, 0), (6, 0), (6, 6), (0, 6)],
                   [[(1, 1), (1, 2), (2, 2), (2, 1)], [(3, 3), (5, 3), (4, 5)]])
    pieces = convex_decomposition(poly)
    assert_exact_cover(poly, pieces)
    for ring in pieces:
        assert Polygon(ring).intersection(Polygon([(1, 1), (1, 2), (2, 2), (2, 1)])).area < 1e-12


def test_annulus_and_multipolygon():
    ring = shapely.Point(0, 0).buffer(5).difference(shapely.Point(0, 0).buffer(3))
    assert_exact_cover(ring, convex_decomposition(ring))
    multi = MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 0, 3, 1)])
    pieces = convex_decomposition(multi)
    assert len(pieces) == 2
    assert_exact_cover(multi, pieces)


def test_bow_tie_repaired():
    ob = make_obstacle(7, [(0, 0), (2, 2), (2, 0), (0, 2)], repair=True)
    assert ob.repaired
    assert_exact_cover(ob.polygon, convex_decomposition(ob.polygon))


def test_thousand_vertex_star_and_circle():
    th = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    r = 1 + 0.3 * np.sin(7 * th)
    star = Polygon(np.c_[r * np.cos(th), r * np.sin(th)])
    assert_exact_cover(star, convex_decomposition(star))
    disc = Polygon(np.c_[np.cos(th), np.sin(th)])
    pieces = convex_decomposition(disc)
    assert len(pieces) > 1
    assert_exact_cover(disc, pieces)
    one = convex_decomposition(disc, max_vertices=None)
    assert len(one) == 1 and len(one[0]) == 1000


def test_split_convex_caps_vertices():
    th = np.linspace(0, 2 * np.pi, 50, endpoint=False)
    ring = np.c_[np.cos(th), np.sin(th)]
    parts = split_convex(ring, 6)
    assert all(len(p) <= 6 for p in parts)
    assert_exact_cover(Polygon(ring), parts, max_vertices=6)


def test_bad_input_is_refused():
    with pytest.raises(TypeError, match='Polygon'):
        convex_decomposition(shapely.Point(0, 0))
    with pytest.raises(ValueError, match='max_vertices'):
        convex_decomposition(shapely.box(0, 0, 1, 1), max_vertices=2)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=3, max_size=12))
def test_random_repaired_polygons(points):
    try:
        ob = make_obstacle(1, points, repair=True)
    except ValueError:
        return
    assert_exact_cover(ob.polygon, convex_decomposition(ob.polygon))
