"""The search's inflation: it contains the true offset, within its excess, with few vertices."""
from cfs_planner.core.geometry import offset
from cfs_planner.core.geometry.offset import inflate
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely


def blob(n, wobble, seed, sharp=0):
    """Return a round polygon of ``n`` corners (radius 2 +- ``wobble``), ``sharp`` spikes."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    r = 2.0 + rng.uniform(-wobble, wobble, n)
    for k in range(sharp):
        r[k * (n // max(sharp, 1))] = 3.0
    return shapely.make_valid(shapely.Polygon(np.c_[r * np.cos(t), r * np.sin(t)]))


def check(poly, distance, excess):
    grown = inflate([poly], distance, excess)[0]
    assert grown.is_valid and grown.geom_type in ('Polygon', 'MultiPolygon')
    rings = shapely.get_rings(shapely.get_parts(grown))
    edges = shapely.linestrings(np.vstack([
        np.stack([c[:-1], c[1:]], axis=1)
        for c in (shapely.get_coordinates(r) for r in rings)]))
    # Every edge outside the true offset, and the true offset inside it ...
    assert shapely.distance(edges, poly).min() >= distance * (1 - 1e-9)
    assert grown.contains(poly)
    # ... and no farther out than the excess allows.
    assert shapely.buffer(poly, distance + excess + 1e-9, quad_segs=64).covers(grown)
    return grown


@settings(max_examples=40, deadline=None)
@given(st.integers(8, 60), st.sampled_from([0.0, 0.02, 0.3]), st.integers(0, 10 ** 6),
       st.integers(0, 3), st.sampled_from([0.05, 0.2, 0.25]), st.sampled_from([0.003, 0.01]))
def test_inflation_holds_the_true_offset_within_the_excess(n, wobble, seed, sharp, distance,
                                                           excess):
    poly = blob(n, wobble, seed, sharp)
    if poly.geom_type != 'Polygon' or poly.area < 1e-3:
        return
    check(poly, distance, excess)


def test_a_round_obstacle_gets_one_vertex_per_gentle_corner(monkeypatch):
    poly = blob(43, 0.0, 1)     # corners of about 8 degrees, as on a Nav2 map's obstacles
    distance, excess = 0.203, 0.01
    grown = check(poly, distance, excess)
    assert shapely.get_num_coordinates(grown) <= 45
    # The round joins alone put two vertices at each corner.
    monkeypatch.setattr(offset, 'GENTLE_SHARE', 2.0)
    rounded = check(poly, distance, excess)
    assert shapely.get_num_coordinates(rounded) >= 2 * 43
    # Sharp corners among them keep their round chords, and the rest still holds.
    monkeypatch.undo()
    spiky = blob(43, 0.0, 1, sharp=3)
    assert shapely.get_num_coordinates(check(spiky, distance, excess)) < 2 * 43


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(3, 40), st.sampled_from([0.0, 0.5, 1.5]),
                          st.integers(0, 3), st.booleans()), min_size=1, max_size=8),
       st.integers(0, 10 ** 6))
def test_sharp_corners_of_a_few_small_polygons_found_in_floats_as_in_numpy(shapes, seed):
    # A few star polygons, either orientation, some with spikes (sharp convex corners)
    # and dents (sharp reflex corners, not sharp for the mitre).
    polys = []
    for k, (n, wobble, sharp, reverse) in enumerate(shapes):
        poly = blob(n, wobble, seed + k, sharp)
        if poly.geom_type != 'Polygon' or poly.area < 1e-3:
            continue
        ring = np.asarray(poly.exterior.coords)
        polys.append(shapely.Polygon(ring[::-1] if reverse else ring))
    if not polys:
        return
    polys = offset.object_array(polys)
    floats = offset._has_sharp_corner(polys, offset.MITRE_LIMIT * 0.98)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(offset, 'SMALL_SHARP_POLYGONS', 0)
        in_numpy = offset._has_sharp_corner(polys, offset.MITRE_LIMIT * 0.98)
    np.testing.assert_array_equal(floats, in_numpy)


def test_sharp_corner_test_tells_a_spike_from_a_dent():
    square = [(0, 0), (4, 0), (4, 4), (0, 4)]
    spike = [(0, 0), (4, 0), (4, 4), (2, 8), (1.9, 4), (0, 4)]     # a long thin tip
    dent = [(0, 0), (4, 0), (4, 4), (2.1, 4), (2, 0.5), (1.9, 4), (0, 4)]   # reflex only
    polys = offset.object_array([shapely.Polygon(r) for r in (square, spike, dent)]
                                + [shapely.Polygon(spike[::-1])])
    np.testing.assert_array_equal(offset._has_sharp_corner(polys, offset.MITRE_LIMIT * 0.98),
                                  [False, True, False, True])


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(st.integers(3, 14), st.sampled_from([0.0, 0.3]), st.integers(0, 999)),
                min_size=1, max_size=5),
       st.sampled_from([(0.003, 0.003), (0.2, 0.01), (0.05, 0.2)]))
def test_a_set_inflated_at_once_grows_each_polygon_as_among_others(shapes, setting):
    # A set with nothing to mask (no sharp corner for the mitre, nothing mitred where
    # gentle for the round offset) takes a shorter way; with a polygon that needs the masks
    # beside it, each polygon must come out the same, vertex for vertex.
    distance, excess = setting
    polys = [shapely.affinity.translate(blob(n, w, seed), 6.0 * k, 0.0)
             for k, (n, w, seed) in enumerate(shapes)]
    spike = shapely.Polygon([(0, -40), (0.2, -40), (0.1, -30)])       # a sharp corner
    gentle = shapely.affinity.translate(blob(40, 0.0, 1), 0.0, 40.0)   # many gentle ones
    alone = inflate(polys, distance, excess)
    for other in (spike, gentle):
        among = inflate(polys + [other], distance, excess)[:len(polys)]
        assert shapely.to_wkb(alone).tolist() == shapely.to_wkb(among).tolist()
    assert inflate([], distance, excess).shape == (0,)
