"""The seed's circle model: cutting into small pieces, smallest enclosing circles."""
import math

from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.decomposition import pieces_union
from cfs_planner.core.geometry.polygon import is_convex_ring, signed_area
from cfs_planner.core.obstacles.circles import (cut_pieces, enclosing_circles,
                                                smallest_enclosing_circle)
from cfs_planner.core.obstacles.model import build_obstacle_model, pieces_as_polygons
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely

EDGE = math.sqrt(2) / 2


def test_square_circle_is_exact():
    c, r = smallest_enclosing_circle([[0, 0], [1, 0], [1, 1], [0, 1]])
    assert np.allclose(c, [0.5, 0.5])
    assert r == pytest.approx(math.sqrt(0.5), abs=1e-8)


def test_obtuse_triangle_uses_its_longest_edge():
    c, r = smallest_enclosing_circle([[0, 0], [4, 0], [2, 0.5]])
    assert np.allclose(c, [2, 0]) and r == pytest.approx(2.0, abs=1e-8)
    c, r = smallest_enclosing_circle([[0, 0], [2, 0], [1, math.sqrt(3)]])  # equilateral
    assert np.allclose(c, [1, math.sqrt(3) / 3]) and r == pytest.approx(2 / math.sqrt(3))


def test_degenerate_inputs():
    c, r = smallest_enclosing_circle([[1, 1]])
    assert np.allclose(c, [1, 1]) and r < 1e-8
    c, r = smallest_enclosing_circle([[0, 0], [1, 1], [2, 2], [3, 3]])
    assert np.allclose(c, [1.5, 1.5]) and r == pytest.approx(math.hypot(1.5, 1.5))
    with pytest.raises(ValueError):
        smallest_enclosing_circle(np.zeros((0, 2)))
    with pytest.raises(ValueError, match='circle_max_edge'):
        cut_pieces(shapely.box(0, 0, 1, 1), 0.0)


def test_cut_pieces_cover_the_obstacle_and_are_small_and_square():
    wall = make_obstacle(1, [(0, 0), (6, 0), (6, 0.3), (0, 0.3)]).polygon
    seed2 = make_obstacle(2, [(6, 4), (7, 5), (6, 6), (8, 6), (8, 4)]).polygon
    for poly in (wall, seed2):
        pieces = cut_pieces(poly, EDGE)
        assert pieces_union(pieces).symmetric_difference(poly).area < 1e-9
        assert sum(shapely.Polygon(p).area for p in pieces) == pytest.approx(poly.area)
        for p in pieces:
            assert is_convex_ring(p) and signed_area(p) > 0
            edges = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
            assert edges.max() <= EDGE + 1e-12
            w, h = p.max(axis=0) - p.min(axis=0)
            assert max(w, h) <= EDGE / math.sqrt(2) + 1e-12
    # A 6 x 0.3 wall is cut across its length (pieces near 0.5 wide), not left as one circle.
    assert len(cut_pieces(wall, EDGE)) == 12


def test_seed_circle_model():
    obs = [(1, [(2, 0), (3, 4), (4, 4), (5, 0)]), (3, [(5, 1), (5, 2), (6, 2), (6, 1)])]
    scene = Scene(Bounds(0, 0, 10, 6), (0, 0), (10, 0),
                  tuple(make_obstacle(i, p) for i, p in obs))
    model = build_obstacle_model(scene, PlannerConfig(obstacle_model='circle'))
    assert model.kind == 'circle'
    assert np.all(model.counts == 1) and model.vertices.shape[1:] == (1, 2)
    assert np.all(model.radii > 0) and np.all(model.radii <= EDGE / 2 + 1e-8)
    # The 1 x 1 square becomes four 0.5 x 0.5 cells with circles of radius sqrt(2)/4.
    sq = model.owner == 3
    assert sq.sum() == 4
    assert np.allclose(model.radii[sq], math.sqrt(2) / 4, atol=1e-8)
    discs = shapely.union_all(pieces_as_polygons(model, resolution=64))
    for ob in scene.obstacles:
        assert discs.buffer(1e-3).covers(ob.polygon)  # the circles cover every obstacle
    assert np.allclose(model.bbox[:, :2], model.vertices[:, 0] - model.radii[:, None])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(-50, 50), st.integers(-50, 50)), min_size=1, max_size=12))
def test_circle_contains_all_and_is_no_larger_than_bbox_circle(points):
    pts = np.array(points, dtype=float) / 10.0
    c, r = smallest_enclosing_circle(pts)
    assert np.all(np.hypot(*(pts - c).T) <= r)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    assert r <= 0.5 * math.hypot(*(hi - lo)) + 2e-9
    # Optimality: no point pair is farther apart than the diameter allows, and the
    # circle is not beaten by the circle on the farthest pair when that one contains all.
    far = max(((a, b) for a in pts for b in pts), key=lambda ab: np.hypot(*(ab[0] - ab[1])))
    mid = 0.5 * (far[0] + far[1])
    half = 0.5 * np.hypot(*(far[0] - far[1]))
    assert r >= half - 1e-9
    if np.all(np.hypot(*(pts - mid).T) <= half + 1e-9):
        assert r == pytest.approx(half, abs=1e-8)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 30), st.integers(0, 30)), min_size=3, max_size=8),
       st.sampled_from([EDGE, 0.3, 2.0]))
def test_random_obstacles_are_covered_by_their_circles(points, edge):
    try:
        poly = make_obstacle(1, np.array(points) / 10.0, repair=True).polygon
    except ValueError:
        return
    pieces = cut_pieces(poly, edge)
    centres, radii = enclosing_circles(poly, edge)
    assert len(pieces) == len(centres) == len(radii)
    for piece, c, r in zip(pieces, centres, radii):
        # The farthest point of a polygon from a point is one of its vertices: shapely's
        # Hausdorff distance from the centre to the piece is that farthest distance.
        assert shapely.hausdorff_distance(shapely.Point(c), shapely.Polygon(piece)) <= r
    # Every vertex of the obstacle lies in some circle (the pieces tile the obstacle).
    verts = shapely.get_coordinates(poly)
    gaps = np.hypot(*(verts[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    assert np.all((gaps <= radii[None, :]).any(axis=1))
    assert np.all(radii <= edge / 2 + 1e-8)
    assert pieces_union(pieces).symmetric_difference(poly).area < 1e-9
