"""The direct shapely calls answer as the public functions do; the pinned shapely only."""
import warnings

from cfs_planner.core import shapely_calls
import numpy as np
import pytest
import shapely

DIRECT = shapely_calls.direct_calls()
PUBLIC = shapely_calls.public_calls()


def _same_geometries(a, b):
    assert len(a) == len(b)
    assert [bytes(w) for w in shapely.to_wkb(a)] == [bytes(w) for w in shapely.to_wkb(b)]


def _rings(rng, count):
    """Return ``count`` closed rings of 3-9 random vertices (some self-crossing)."""
    out = []
    for _ in range(count):
        n = int(rng.integers(3, 10))
        ring = rng.uniform(-5, 5, (n, 2)) + rng.uniform(-100, 100, 2)
        out.append(np.vstack([ring, ring[:1]]))
    return out


def test_the_pinned_shapely_gets_the_direct_calls():
    assert shapely.__version__ == shapely_calls.PINNED
    assert shapely_calls.DIRECT and shapely_calls.points is not shapely.points


def test_another_shapely_gets_the_public_functions(monkeypatch):
    monkeypatch.setattr(shapely, '__version__', '2.3.0')
    calls = shapely_calls._chosen()
    assert calls.points is shapely.points and calls.to_wkb is shapely.to_wkb
    assert calls.area is shapely.area and calls.normalize is shapely.normalize


def test_points_and_lines_are_the_public_ones_nan_included():
    rng = np.random.default_rng(1)
    xy = rng.uniform(-50, 50, (40, 2))
    xy[3, 0] = np.nan
    _same_geometries(DIRECT.points(xy), PUBLIC.points(xy))
    lines = rng.uniform(-50, 50, (30, 4, 2))
    lines[5, 2, 1] = np.nan
    _same_geometries(DIRECT.linestrings(lines), PUBLIC.linestrings(lines))
    _same_geometries(DIRECT.linestrings(lines[:1, :2]), PUBLIC.linestrings(lines[:1, :2]))


def test_polygons_and_their_measures_are_the_public_ones():
    rng = np.random.default_rng(2)
    rings = _rings(rng, 60)
    xy = np.vstack(rings)
    ends = np.cumsum([0] + [len(r) for r in rings]).astype(np.int64)
    parts = np.arange(len(rings) + 1, dtype=np.int64)
    direct, public = DIRECT.polygons(xy, ends, parts), PUBLIC.polygons(xy, ends, parts)
    _same_geometries(direct, public)
    valid = PUBLIC.is_valid(public)
    assert valid.any() and not valid.all()       # both kinds are tested
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        assert np.array_equal(DIRECT.is_valid(public), valid)
    assert np.array_equal(DIRECT.bounds(public), PUBLIC.bounds(public))
    assert np.array_equal(DIRECT.area(public), PUBLIC.area(public))
    _same_geometries(DIRECT.normalize(public), PUBLIC.normalize(public))


def test_wkb_is_the_public_writers_for_every_kind():
    geoms = np.array([shapely.Point(1, 2), shapely.Point(1, 2, 3), shapely.Point(),
                      shapely.LineString([(0, 0), (1, 1)]), shapely.box(0, 0, 1, 2),
                      shapely.MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 2, 3, 3)]),
                      shapely.Polygon(), shapely.GeometryCollection([shapely.Point(5, 5)])],
                     dtype=object)
    assert [bytes(w) for w in DIRECT.to_wkb(geoms)] == \
        [bytes(w) for w in PUBLIC.to_wkb(geoms)]


@pytest.mark.parametrize('distance', [0.0, 0.3, 2.0])
def test_tree_queries_are_the_public_ones(distance):
    rng = np.random.default_rng(3)
    corners = rng.uniform(0, 50, (80, 2))
    tree = shapely.STRtree(shapely.box(*corners.T, *(corners + rng.uniform(0.2, 3, (80, 2))).T))
    lines = PUBLIC.linestrings(rng.uniform(0, 55, (50, 2, 2)))
    for call, args in ((DIRECT.tree_intersects, ()), (DIRECT.tree_dwithin, (distance,))):
        public = (PUBLIC.tree_intersects if call is DIRECT.tree_intersects
                  else PUBLIC.tree_dwithin)(tree, lines, *args)
        got = call(tree, lines, *args)
        assert got.shape[0] == 2 and public.shape[1] > 10
        assert sorted(map(tuple, got.T.tolist())) == sorted(map(tuple, public.T.tolist()))
