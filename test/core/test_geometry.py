"""Convex decomposition: exact cover, convex pieces, for every kind of input polygon."""
from cfs_planner.core.geometry import polygon
from cfs_planner.core.geometry.decomposition import (convex_decomposition, pieces_union,
                                                     split_convex)
from cfs_planner.core.geometry.polygon import (ccw, drop_collinear, is_convex_ring,
                                               object_array, signed_area)
from cfs_planner.core.scene import make_obstacle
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


# --- seeded random polygons, checked against independent shapely and numpy facts ---------

def _star_shaped(rng, n, r_lo, r_hi, center=(0.0, 0.0)):
    """Star-shaped ring about ``center``: n jittered even angles, radii in [r_lo, r_hi]."""
    th = (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n + rng.uniform(0, 6)
    r = rng.uniform(r_lo, r_hi, n)
    return np.c_[center[0] + r * np.cos(th), center[1] + r * np.sin(th)]


def _spiky_star(rng):
    k = int(rng.integers(3, 13))
    th = (np.arange(2 * k) + rng.uniform(-0.2, 0.2, 2 * k)) * np.pi / k + rng.uniform(0, 6)
    r = np.where(np.arange(2 * k) % 2 == 0, rng.uniform(1.0, 2.0, 2 * k),
                 rng.uniform(0.2, 0.8, 2 * k))
    return np.c_[r * np.cos(th), r * np.sin(th)]


def _ell(rng):
    w, h = rng.uniform(1, 4, 2)
    cw, ch = rng.uniform(0.2, 0.8, 2) * (w, h)
    ring = np.array([(0, 0), (w, 0), (w, h - ch), (w - cw, h - ch), (w - cw, h), (0, h)])
    a = rng.uniform(0, 2 * np.pi) * (rng.random() < 0.7)  # some stay axis-aligned
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return ring @ rot.T


def _convex(rng):
    pts = rng.uniform(-2, 2, (int(rng.integers(3, 20)), 2))
    return np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]


def _noisy(rng, ring):
    """Insert points on edges (float-noise collinear) and repeat vertices; maybe reverse."""
    out = []
    for i, p in enumerate(ring):
        out.append(tuple(p))
        if rng.random() < 0.3:
            out.append(tuple(p))  # repeated vertex
        if rng.random() < 0.4:
            q = ring[(i + 1) % len(ring)]
            for t in np.sort(rng.choice([0.25, 0.5, rng.uniform(0.05, 0.95)],
                                        size=int(rng.integers(1, 3)), replace=False)):
                out.append(tuple(p + t * (q - p)))
    if rng.random() < 0.5:
        out = out[::-1]
    return out


def _random_polygon(rng, kind):
    """Return a random valid polygon of ``kind`` and its corner rings before the noise."""
    offset = rng.uniform(-50, 50, 2)
    if kind == 'holes':
        shell = _star_shaped(rng, int(rng.integers(8, 16)), 2.5, 3.0)
        holes = [_star_shaped(rng, int(rng.integers(3, 9)), 0.3, 0.8, c)
                 for c in [(-1.0, 0.0), (1.0, 0.2)][:int(rng.integers(1, 3))]]
        poly = Polygon(np.asarray(_noisy(rng, shell)) + offset,
                       [np.asarray(_noisy(rng, h)) + offset for h in holes])
        return poly, [shell] + holes
    ring = {'star': _spiky_star, 'ell': _ell, 'convex': _convex,
            'blob': lambda r: _star_shaped(r, int(r.integers(4, 40)), 0.3, 2.0)}[kind](rng)
    return Polygon(np.asarray(_noisy(rng, ring)) + offset), [ring]


def _reflex_corners(rings):
    """Count the polygon's reflex corners: shell corners turning against the shell's way."""
    count = 0
    for k, ring in enumerate(rings):
        e_in = ring - np.roll(ring, 1, axis=0)
        e_out = np.roll(ring, -1, axis=0) - ring
        cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
        way = np.sign(shapely.Polygon(ring).exterior.is_ccw - 0.5)
        # On the shell, reflex = turning against its orientation; around a hole, with it.
        count += int(((cross * way < 0) if k == 0 else (cross * way > 0)).sum())
    return count


def _input_vertices(polygon):
    parts = getattr(polygon, 'geoms', [polygon])
    return {tuple(p) for part in parts for p in shapely.get_coordinates(part)}


def _check_contract(polygon, pieces, max_vertices):
    """Independent checks: exact cover, disjoint interiors, strictly convex CCW pieces."""
    corners = _input_vertices(polygon)
    for ring in pieces:
        assert isinstance(ring, np.ndarray) and ring.dtype == float
        assert ring.ndim == 2 and ring.shape[1] == 2 and len(ring) >= 3
        if max_vertices is not None:
            assert len(ring) <= max_vertices
        assert {tuple(p) for p in ring} <= corners, 'a piece corner is not an input vertex'
        assert len({tuple(p) for p in ring}) == len(ring), 'repeated vertex'
        e_in = ring - np.roll(ring, 1, axis=0)
        e_out = np.roll(ring, -1, axis=0) - ring
        cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
        norms = np.hypot(*e_in.T) * np.hypot(*e_out.T)
        # Every corner a strict left turn, none within float noise of straight.
        assert (cross > 0.5e-12 * norms).all(), f'not strictly convex CCW: {ring.tolist()}'
        # A ring turning left at every corner winds once only if its angles sum to 2 pi.
        angles = np.arctan2(cross, (e_in * e_out).sum(axis=1))
        assert abs(angles.sum() - 2 * np.pi) < 1e-6, 'piece winds more than once'
    polys = [Polygon(r) for r in pieces]
    assert all(p.is_valid for p in polys)
    union = shapely.union_all(polys)
    assert union.symmetric_difference(polygon).area <= 1e-9 * polygon.area
    assert sum(p.area for p in polys) == pytest.approx(polygon.area, rel=1e-9)


@pytest.mark.parametrize('kind', ['star', 'ell', 'convex', 'blob', 'holes'])
def test_random_polygons_keep_the_contract(kind):
    rng = np.random.default_rng(['star', 'ell', 'convex', 'blob', 'holes'].index(kind) + 11)
    for _ in range(40):
        poly, corner_rings = _random_polygon(rng, kind)
        assert poly.is_valid, 'generator made an invalid polygon'
        for max_vertices in (3, 4, 12, None):
            pieces = convex_decomposition(poly, max_vertices=max_vertices)
            _check_contract(poly, pieces, max_vertices)
            corners = len(corner_rings[0])
            if kind == 'convex' and (max_vertices is None or corners <= max_vertices):
                assert len(pieces) == 1 and len(pieces[0]) == corners
        if kind != 'holes':
            # Uncapped, every diagonal left is essential at a reflex corner, and a reflex
            # corner keeps at most two: Hertel-Mehlhorn's bound of 2 r + 1 pieces.
            pieces = convex_decomposition(poly, max_vertices=None)
            assert len(pieces) <= 2 * _reflex_corners(corner_rings) + 1


def test_random_multipolygons():
    rng = np.random.default_rng(5)
    for _ in range(15):
        a = _random_polygon(rng, 'star')[0]
        b = shapely.affinity.translate(_random_polygon(rng, 'ell')[0], xoff=200.0)
        multi = MultiPolygon([a, b])
        assert multi.is_valid
        _check_contract(multi, convex_decomposition(multi), 12)


def test_long_rings_take_the_vectorised_path():
    rng = np.random.default_rng(3)
    th = np.linspace(0, 2 * np.pi, 300, endpoint=False)
    circle = np.c_[np.cos(th), np.sin(th)] * 3
    noisy = _noisy(rng, circle)
    assert len(noisy) > 300
    ring = drop_collinear(np.asarray(noisy))
    assert sorted(map(tuple, ring)) == sorted(map(tuple, circle))
    assert is_convex_ring(ring) and is_convex_ring(np.asarray(noisy))
    one = convex_decomposition(Polygon(noisy), max_vertices=None)
    assert len(one) == 1 and len(one[0]) == 300 and signed_area(one[0]) > 0
    star = np.asarray(_noisy(rng, _star_shaped(rng, 200, 0.5, 2.0)))
    assert not is_convex_ring(star)
    poly = Polygon(star)
    _check_contract(poly, convex_decomposition(poly), 12)


def test_helpers_against_independent_facts():
    rng = np.random.default_rng(8)
    for _ in range(50):
        ring = _convex(rng) if rng.random() < 0.5 else _spiky_star(rng)
        noisy = np.asarray(_noisy(rng, ring))
        poly = Polygon(noisy)
        cleaned = drop_collinear(noisy)
        # Exactly the corners survive, each once, in the ring's cyclic order.
        assert sorted(map(tuple, cleaned)) == sorted(map(tuple, ring))
        assert Polygon(cleaned).symmetric_difference(poly).area <= 1e-12 * poly.area
        assert signed_area(noisy) == pytest.approx(
            poly.area * (1 if poly.exterior.is_ccw else -1), rel=1e-12)
        assert signed_area(ccw(noisy)) > 0
        convex = abs(poly.convex_hull.area - poly.area) <= 1e-12 * poly.area
        assert is_convex_ring(noisy) == convex
        assert is_convex_ring(cleaned) == convex


def test_vertices_within_the_collinear_tolerance_are_dropped():
    # Off their edge by 1e-13 (relative), inside COLLINEAR_TOL: shapely.simplify(0) keeps
    # them, the pieces must not (bulging out, bulging in, on a hole).
    bulges = [(2.0, -1e-13), (4.0, 0.5), (4.0 + 1e-13, 0.75), (2.5, 1.0 - 1e-13),
              (-1e-13, 2.0), (1.0 - 1e-13, 3.0)]
    shell = [(0, 0), bulges[0], (4, 0), bulges[1], bulges[2], (4, 1), bulges[3], (1, 1),
             bulges[5], (1, 4), (0, 4), bulges[4]]
    hole = [(0.2, 0.2), (0.6, 0.2 + 1e-14), (0.8, 0.2), (0.8, 0.6), (0.2, 0.6)]
    for poly in (Polygon(shell), Polygon(shell[::-1]), Polygon(shell, [hole])):
        assert poly.is_valid
        kept = {tuple(p) for p in shapely.get_coordinates(shapely.simplify(poly, 0.0))}
        assert {bulges[0], bulges[3], bulges[4]} <= kept
        for max_vertices in (4, 12, None):
            _check_contract(poly, convex_decomposition(poly, max_vertices), max_vertices)


def test_object_array_holds_each_geometry_as_one_element():
    from cfs_planner.core.geometry.polygon import object_array
    geoms = [shapely.box(0, 0, 1, 1), shapely.MultiPolygon([shapely.box(2, 2, 3, 3)]),
             shapely.Point(1, 1)]
    arr = object_array(g for g in geoms)
    assert arr.dtype == object and arr.shape == (3,)
    assert all(a is g for a, g in zip(arr, geoms))
    assert object_array(arr) is arr
    assert object_array([]).shape == (0,)
    np.testing.assert_array_equal(shapely.area(arr), [1.0, 1.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=3, max_size=14),
       st.lists(st.tuples(st.integers(0, 8), st.integers(0, 8)), min_size=3, max_size=8))
def test_right_turns_in_floats_and_numpy_are_those_of_the_vertices_turns(points, cut):
    # Rings on a grid (collinear and repeated vertices abound), with holes cut in some.
    region = shapely.make_valid(Polygon(points)).difference(
        shapely.make_valid(Polygon(cut)).buffer(-0.5, join_style='mitre'))
    parts = [g for g in shapely.get_parts(region) if g.geom_type == 'Polygon']
    if not parts:
        return
    rings = shapely.get_rings(shapely.orient_polygons(object_array(parts)))
    floats = polygon.right_turns(rings)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(polygon, 'SMALL_RINGS_VERTICES', 0)
        in_numpy = polygon.right_turns(rings)
    # Both as every vertex with its neighbours, then the turn of each, would have them.
    c, p, n, _, size = polygon.ring_neighbours(rings)
    right = (polygon.turn_signs(p, c, n) < 0) & (size >= 3)
    for got in (floats, in_numpy):
        for a, b in zip(got, (c[right], p[right], n[right])):
            assert a.shape == b.shape and a.shape[1:] == (2,)
            np.testing.assert_array_equal(a, b)


def test_right_turns_are_the_corners_of_a_hole():
    square = shapely.orient_polygons(Polygon([(0, 0), (9, 0), (9, 9), (0, 9)],
                                             holes=[[(3, 3), (5, 3), (5, 5), (4, 5), (3, 5)]]))
    corners, before, after = polygon.right_turns(shapely.get_rings(square))
    # The hole runs clockwise: each of its four corners turns right, (4, 5) goes straight.
    assert sorted(map(tuple, corners.tolist())) == [(3, 3), (3, 5), (5, 3), (5, 5)]
    for c, b, a in zip(corners, before, after):
        assert np.sum(np.abs(c - b)) in (1, 2) and np.sum(np.abs(a - c)) in (1, 2)
