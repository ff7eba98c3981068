"""
shapely's C functions without their Python wrappers, with the pinned shapely only.

A plan makes many shapely calls on arrays of one to a few dozen geometries. For those, the
public functions' argument checks, option conversions and array guards cost as much as
GEOS's own work (a cold plan's exact checks, its scene file's obstacles, its cache keys).
With the shapely the project pins (``PINNED``, on GEOS 3.12 or later: GEOS warns of nothing
in ``is_valid``), the names here call the functions underneath the public ones, with the
public defaults. With any other shapely they are the public functions themselves, so an
upgrade costs microseconds, never answers. test_shapely_calls runs both forms against each
other. No ROS here.
"""
from types import SimpleNamespace

import numpy as np
import shapely

PINNED = '2.2.0'     # requirements.txt's shapely


def public_calls() -> SimpleNamespace:
    """Return the calls through shapely's public functions (any shapely)."""
    return SimpleNamespace(
        points=shapely.points,
        linestrings=shapely.linestrings,
        polygons=lambda xy, ring_ends, polygon_ends: shapely.from_ragged_array(
            shapely.GeometryType.POLYGON, xy, (ring_ends, polygon_ends)),
        bounds=shapely.bounds, area=shapely.area, is_valid=shapely.is_valid,
        normalize=shapely.normalize, to_wkb=shapely.to_wkb,
        tree_intersects=lambda tree, geoms: tree.query(geoms, predicate='intersects'),
        tree_dwithin=lambda tree, geoms, distance: tree.query(
            geoms, predicate='dwithin', distance=distance))


def direct_calls() -> SimpleNamespace:
    """
    Return the calls to the C functions under the public ones (the pinned shapely only).

    Each takes its arguments as the public function's defaults convert them: NaN
    coordinates allowed, WKB of the geometry's own dimension (up to 3, 4 where GEOS has
    it), little-endian, no SRID, extended flavour. Raises ImportError or AttributeError
    where shapely has not these functions.
    """
    from shapely import lib
    from shapely._geometry_helpers import _from_ragged_array_multi_linear
    from shapely.creation import HandleNaN
    from shapely.io import WKBFlavorOptions
    from shapely.strtree import BinaryPredicate
    nan_allowed = np.intc(HandleNaN.get_value('allow'))
    wkb_options = (np.bool_(False), np.intc(3 if shapely.geos_version < (3, 12, 0) else 4),
                   np.intc(-1), np.bool_(False),
                   np.intc(WKBFlavorOptions.get_value('extended')))
    intersects = BinaryPredicate.intersects.value
    polygon = shapely.GeometryType.POLYGON
    make_points, make_lines, write_wkb = lib.points, lib.linestrings, lib.to_wkb
    lib.STRtree.query, lib.STRtree.dwithin   # (raise here where the C tree lacks them)
    return SimpleNamespace(
        points=lambda coords: make_points(coords, nan_allowed),
        linestrings=lambda coords: make_lines(coords, nan_allowed),
        polygons=lambda xy, ring_ends, polygon_ends: _from_ragged_array_multi_linear(
            xy, ring_ends, polygon_ends, geometry_type=polygon),
        bounds=lib.bounds, area=lib.area, is_valid=lib.is_valid, normalize=lib.normalize,
        to_wkb=lambda geometries: write_wkb(geometries, *wkb_options),
        # STRtree.query spends most of its time on its arguments (it broadcasts the one
        # distance); the C tree's own query and dwithin take the arrays as they are.
        tree_intersects=lambda tree, geoms: tree._tree.query(geoms, intersects),
        tree_dwithin=lambda tree, geoms, distance: tree._tree.dwithin(
            geoms, np.full(len(geoms), distance)))


def _chosen() -> SimpleNamespace:
    if shapely.__version__ != PINNED or shapely.geos_version < (3, 12, 0):
        return public_calls()
    try:
        return direct_calls()
    except (ImportError, AttributeError):    # pragma: no cover (a shapely built otherwise)
        return public_calls()


CALLS = _chosen()
DIRECT = CALLS.points is not shapely.points
points = CALLS.points                     # (N, 2) coordinates -> N points
linestrings = CALLS.linestrings           # (N, M, 2) coordinates -> N lines
polygons = CALLS.polygons                 # shapely.from_ragged_array's polygons
bounds, area, is_valid, normalize = CALLS.bounds, CALLS.area, CALLS.is_valid, CALLS.normalize
to_wkb = CALLS.to_wkb                     # shapely.to_wkb with its defaults
tree_intersects = CALLS.tree_intersects   # STRtree.query(geoms, 'intersects'), (2, K)
tree_dwithin = CALLS.tree_dwithin         # STRtree.query(geoms, 'dwithin', d), (2, K)
