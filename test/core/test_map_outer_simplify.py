"""The one-sided simplification: every skipped vertex within its chord's band, on one side."""
from cfs_planner.core.maps.outer_simplify import outer_simplify
import numpy as np
import pytest
import shapely


def rings_of(polygons):
    """Return (xy, ring offsets) of polygons oriented with their inside on the left."""
    _, xy, (rings, _) = shapely.to_ragged_array(shapely.orient_polygons(
        np.asarray(polygons, dtype=object)))
    return xy, rings


def random_cells(seed, shape=(30, 30), density=0.4):
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(rng.random(shape) < density)
    union = shapely.union_all(shapely.box(cols, rows, cols + 1, rows + 1))
    return list(shapely.get_parts(union))


def assert_within_band(xy, rings, keep, tolerance, slack):
    """Check each skipped vertex against its chord with plain arithmetic, ring by ring."""
    for r in range(len(rings) - 1):
        idx = list(range(rings[r], rings[r + 1]))
        assert keep[idx[0]] and keep[idx[-1]]
        kept = [i for i in idx if keep[i]]
        assert len(kept) >= 3
        for a, b in zip(kept[:-1], kept[1:]):
            (ax, ay), (bx, by) = xy[a], xy[b]
            norm = float(np.hypot(bx - ax, by - ay))
            assert norm > 0
            for k in range(a + 1, b):
                kx, ky = xy[k]
                side = ((bx - ax) * (ky - ay) - (by - ay) * (kx - ax)) / norm
                assert -slack - 1e-6 <= side <= tolerance + 1e-9, (r, a, b, k, side)


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('tolerance, slack', [(1.5, 0.0), (0.5, 0.2), (0.0, 0.0)])
def test_skipped_vertices_stay_in_the_band_of_their_chord(seed, tolerance, slack):
    xy, rings = rings_of(random_cells(seed))
    keep = outer_simplify(xy, rings, tolerance, slack)
    assert keep.sum() < len(xy) or tolerance == 0
    assert_within_band(xy, rings, keep, tolerance, slack)


def test_a_straight_edged_polygon_keeps_its_corners_only():
    square = shapely.Polygon([(0, 0), (1, 0), (2, 0), (2, 1), (2, 2), (0, 2), (0, 1)])
    xy, rings = rings_of([square])
    keep = outer_simplify(xy, rings, 1.0, 0.0)
    assert shapely.equals(shapely.Polygon(xy[keep]), shapely.box(0, 0, 2, 2))
    assert keep.sum() == 5            # four corners and the repeated first


def test_a_notch_is_filled_only_when_shallower_than_the_tolerance():
    # A 4 x 3 block with a notch 1 wide and 0.8 deep in its top edge.
    notch = shapely.Polygon([(0, 0), (4, 0), (4, 3), (2.5, 3), (2.5, 2.2), (1.5, 2.2),
                             (1.5, 3), (0, 3)])
    xy, rings = rings_of([notch])
    filled = shapely.Polygon(xy[outer_simplify(xy, rings, 1.0, 0.0)])
    assert abs(filled.area - 12.0) < 1e-9 and filled.covers(notch)
    kept = shapely.Polygon(xy[outer_simplify(xy, rings, 0.5, 0.0)])
    assert shapely.equals(kept, notch)


def test_a_bump_is_never_cut_without_slack_and_cut_within_it():
    # A wall with a bump 0.1 high: without slack the chord must go over the bump.
    bump = shapely.Polygon([(0, 0), (10, 0), (10, 1), (5.5, 1), (5.5, 1.1), (4.5, 1.1),
                            (4.5, 1), (0, 1)])
    xy, rings = rings_of([bump])
    tight = shapely.Polygon(xy[outer_simplify(xy, rings, 1.0, 0.0)])
    assert tight.buffer(1e-9).covers(bump)
    loose = shapely.Polygon(xy[outer_simplify(xy, rings, 1.0, 0.15)])
    assert shapely.get_num_coordinates(loose) < shapely.get_num_coordinates(tight)
    assert loose.buffer(0.15 + 1e-9, join_style='mitre').covers(bump)


def test_fixed_vertices_are_kept():
    xy, rings = rings_of(random_cells(3))
    fixed = np.zeros(len(xy), dtype=bool)
    fixed[::7] = True
    keep = outer_simplify(xy, rings, 1.5, 0.0, fixed)
    assert keep[fixed].all()
    assert_within_band(xy, rings, keep, 1.5, 0.0)


def test_no_rings():
    assert outer_simplify(np.empty((0, 2)), np.zeros(1, dtype=np.int64), 1.0, 0.0).size == 0
