"""
Growing polygons by a distance with polygonal arcs that lie outside the true ones.

The global search needs obstacles grown by the robot radius (and a margin) as polygons
that contain the true Minkowski sums, yet with few vertices; :func:`inflate` picks mitre
or round corners to keep the excess below a bound. :func:`mitre_offset` moves the rings
of many polygons out by a tiny distance at once (the map cover's growth), without GEOS.
"""
import math

from cfs_planner.core.geometry.polygon import object_array, ring_neighbours
import numpy as np
import shapely

# Mitre ratio limit of the inflation (corners sharper than this are inflated round).
MITRE_LIMIT = 2.0

# Cap on the quadrant segments of the round inflation.
MAX_QUAD_SEGS = 8

# A polygon whose convex corners are at least this share gentle (a mitre corner inside the
# round one) gets mitre corners where they are (see _mitre_gentle_corners), if none of its
# corners has a mitre ratio above MAX_MITRE_RATIO (a spike that long is all cut off).
GENTLE_SHARE = 0.5
# ... and at least this many of them (fewer save too little for the intersection's cost).
GENTLE_CORNERS = 16
MAX_MITRE_RATIO = 10.0
# The mitre offset is this much (relative) farther out, so its edges never fall short of
# the distance by rounding.
MITRE_SLACK = 1e-9
# Up to this many polygons of this many vertices in all are tested for sharp corners in
# Python floats (numpy's calls cost more than the arithmetic there: the seed's four, 42 ->
# 20 us).
SMALL_SHARP_POLYGONS = 8
SMALL_SHARP_VERTICES = 128


def inflate(polygons, distance: float, max_excess: float):
    """
    Grow polygons by ``distance`` with polygonal arcs that circumscribe the true arcs.

    The result contains the Minkowski sum of each polygon with a disc of radius
    ``distance`` and exceeds it by at most ``max_excess`` (mitre corners when that allows,
    else round corners of the needed number of segments, at a slightly larger distance).
    """
    polys = object_array(polygons)
    if distance <= 0:
        return polys
    mitre_excess = distance * (MITRE_LIMIT - 1.0)
    if mitre_excess <= max_excess:
        # A mitre corner is exact offset lines meeting beyond the corner (circumscribing);
        # GEOS bevels corners sharper than the limit with a chord that can cut the true
        # offset, so polygons with such corners (or odd geometry) take the round way.
        sharp = _has_sharp_corner(polys, MITRE_LIMIT * 0.98)
        # The usual case, no sharp corner, mitres them all without the masks.
        some = ~sharp if sharp.any() else None
        if some is None or some.any():
            mitred = shapely.buffer(polys if some is None else polys[some], distance,
                                    join_style='mitre', mitre_limit=MITRE_LIMIT)
            # An empty result has NaN bounds: one test for both.
            failed = ~np.isfinite(shapely.bounds(mitred)).all(axis=1)
        if some is None:
            out, bad = mitred, failed
        else:
            out, bad = np.empty(len(polys), dtype=object), sharp.copy()
            if some.any():
                out[some], bad[some] = mitred, failed
        if bad.any():
            out[bad] = _round_inflate(polys[bad], distance, mitre_excess)
        return out
    counts = shapely.get_num_coordinates(polys)
    if not (counts > GENTLE_CORNERS).any():
        # None has the corners to be mitred where gentle (a box dropped on a map): all round.
        return _round_inflate(polys, distance, max_excess)
    out = np.empty(len(polys), dtype=object)
    rest = ~_mitre_gentle_corners(polys, out, distance, max_excess, counts)
    if rest.any():
        out[rest] = _round_inflate(polys[rest], distance, max_excess)
    return out


def _corner_ratios(polys):
    """Return every convex corner's mitre ratio and the position of its polygon."""
    ring_geoms, ring_owner = _oriented_rings(polys)
    c, p, n, rid, _ = ring_neighbours(ring_geoms)
    e1, e2 = c - p, n - c
    turn = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0],
                      e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1])
    convex = turn > 0       # interior on the left: a left turn is a convex corner
    ratio = 1.0 / np.maximum(np.cos(0.5 * turn[convex]), 1e-300)
    return ratio, ring_owner[rid[convex]]


def _mitre_gentle_corners(polys, out, distance: float, max_excess: float,
                          counts) -> np.ndarray:
    """
    Put in ``out`` the offsets of the polygons whose corners are mostly gentle; tell which.

    A round join puts two vertices at every corner, however gently it turns (a Nav2 map's
    round obstacles: 43 corners of about 8 degrees each); a mitre corner within
    ``max_excess`` of the true arc is one vertex. A polygon all of whose corners are such
    gets its mitre offset (no corner bevelled); one with sharper corners too gets the
    intersection of its mitre and round offsets, which both contain the true offset, so
    it does too, within the round one's excess: mitre corners where they are close, the
    round chords elsewhere. The others (and any GEOS gives no finite polygon for) are
    left to the round offset. ``counts``: the polygons' numbers of coordinates.
    """
    done = np.zeros(len(polys), dtype=bool)
    many = np.flatnonzero(counts > GENTLE_CORNERS)
    if len(many) == 0:
        return done
    ratio, owner = _corner_ratios(polys[many])
    if len(ratio) == 0:
        return done
    k = len(many)
    corners = np.bincount(owner, minlength=k)
    # Gentle: the mitre point lies inside the round join's chord (ratio**2 < grow / d), so
    # the intersection has one vertex there instead of two.
    gentle = np.bincount(owner, weights=ratio * ratio < _round_grow(distance, max_excess)[1]
                         / distance, minlength=k)
    worst = np.zeros(k)
    np.maximum.at(worst, owner, ratio)
    use = (gentle >= np.maximum(GENTLE_SHARE * corners, GENTLE_CORNERS)) \
        & (worst <= MAX_MITRE_RATIO)
    if not use.any():
        return done
    # Where every corner's mitre is within the excess, the mitre offset is the answer (one
    # vertex a corner); elsewhere its intersection with the round one.
    pure = distance * (worst[use] - 1.0) <= max_excess
    for group, cut in ((many[use][pure], False), (many[use][~pure], True)):
        if len(group) == 0:
            continue
        limit = float(worst[np.isin(many, group)].max()) * 1.05
        grown = shapely.buffer(polys[group], distance * (1.0 + MITRE_SLACK), join_style='mitre',
                               mitre_limit=limit)
        if cut:
            grown = shapely.intersection(
                grown, _round_inflate(polys[group], distance, max_excess))
        # An empty result has NaN bounds: one test for both, as for the mitre offsets.
        ok = np.all(np.isfinite(shapely.bounds(grown)), axis=1) \
            & np.isin(shapely.get_type_id(grown), (3, 6))
        out[group[ok]] = grown[ok]
        done[group[ok]] = True
    return done


def _oriented_rings(polys):
    """Return the rings of the polygons oriented (exterior CCW) and the polygon of each."""
    oriented = shapely.orient_polygons(polys)
    if np.all(shapely.get_type_id(oriented) == 3):    # Polygons: each its only part
        return shapely.get_rings(oriented, return_index=True)
    parts, part_owner = shapely.get_parts(oriented, return_index=True)
    ring_geoms, ring_owner = shapely.get_rings(parts, return_index=True)
    return ring_geoms, part_owner[ring_owner]


def _has_sharp_corner(polys, limit: float) -> np.ndarray:
    """Tell for each polygon whether a convex corner has a mitre ratio above ``limit``."""
    if 0 < len(polys) <= SMALL_SHARP_POLYGONS:
        oriented = shapely.orient_polygons(polys)
        if not shapely.get_num_interior_rings(oriented).any() \
                and np.all(shapely.get_type_id(oriented) == 3):
            # Polygons without holes: each one's coordinates are its one ring.
            coords, owner = shapely.get_coordinates(oriented, return_index=True)
            if len(coords) <= SMALL_SHARP_VERTICES:
                return np.array(_sharp_rings(coords.tolist(), owner.tolist(), len(polys),
                                             limit), dtype=bool)
    ring_geoms, ring_owner = _oriented_rings(polys)
    out = np.zeros(len(polys), dtype=bool)
    c, p, n, rid, _ = ring_neighbours(ring_geoms)
    if len(c) == 0:
        return out
    e1, e2 = c - p, n - c
    turn = np.arctan2(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0],
                      e1[:, 0] * e2[:, 0] + e1[:, 1] * e2[:, 1])
    # Interior on the left: a left turn is a convex corner; its mitre ratio is
    # 1 / cos(turn / 2).
    sharp_vertex = np.cos(0.5 * np.clip(turn, 0.0, math.pi)) < 1.0 / limit
    out[ring_owner[rid[sharp_vertex]]] = True
    return out


def _sharp_rings(coords: list, owner: list, count: int, limit: float) -> list:
    """
    Do :func:`_has_sharp_corner`'s test in Python floats on closed rings, one per polygon.

    ``coords`` (x, y) pairs, ``owner`` the polygon of each (rings oriented, interior on the
    left). The same operations on floats (math's atan2 and cos may differ from numpy's in
    the last bit: that moves only a corner at the limit, 0.98 of the mitre limit, so it
    is mitred safely either way).
    """
    out = [False] * count
    bound = 1.0 / limit
    start, n = 0, len(coords)
    while start < n:
        k = owner[start]
        end = start
        while end + 1 < n and owner[end + 1] == k:
            end += 1
        ring = coords[start:end]      # without the closing point
        start = end + 1
        for (px, py), (cx, cy), (nx, ny) in zip(ring[-1:] + ring[:-1], ring,
                                                ring[1:] + ring[:1]):
            e1x, e1y, e2x, e2y = cx - px, cy - py, nx - cx, ny - cy
            turn = math.atan2(e1x * e2y - e1y * e2x, e1x * e2x + e1y * e2y)
            # A left turn is a convex corner; its mitre ratio is 1 / cos(turn / 2).
            if turn > 0 and math.cos(0.5 * min(turn, math.pi)) < bound:
                out[k] = True
                break
    return out


def _round_inflate(polys, distance, max_excess):
    # GEOS splits a corner of angle A into round(A / quantum) chords (quantum = pi / 2q),
    # none when A < quantum / 2, so a chord spans at most 1.5 quanta: growing by
    # distance / cos(0.75 quantum) puts every chord outside the true arc.
    q, grow = _round_grow(distance, max_excess)
    return shapely.buffer(polys, grow, quad_segs=q)


def _round_grow(distance: float, max_excess: float):
    """Return the quadrant segments and the distance of the round inflation."""
    ratio = 1.0 / (1.0 + max_excess / distance)
    q = int(math.ceil(3.0 * math.pi / (8.0 * math.acos(ratio))))
    q = max(1, min(q, MAX_QUAD_SEGS))
    return q, distance / math.cos(3.0 * math.pi / (8.0 * q))


def mitre_offset(xy: np.ndarray, rings: np.ndarray, distance: float):
    """
    Return closed rings (polygon on their left) with every edge ``distance`` out, in numpy.

    ``xy`` (N, 2) holds the rings one after another (first vertex repeated last),
    ``rings`` (R + 1, int64) where each starts, as in shapely's ragged arrays.

    Each vertex moves to where its two edges' offset lines meet (a mitre join): GEOS's
    mitre buffer while no edge is shorter than the moves at its ends (else the ring
    crosses itself) and no join is longer than the mitre limit, 5 times the distance.
    Returns the moved vertices, a mask of those that are not straight (off the line of
    their neighbours by 1e-3 of the distance or more; GEOS drops the others too) and a
    bool per ring: its joins are within the limit and none of its edges has length 0.
    """
    start, closing = rings[:-1], rings[1:] - 1
    edge = np.diff(xy, axis=0)      # edge k: vertex k to k + 1 (or the next ring's start)
    length = np.hypot(edge[:, 0], edge[:, 1])
    normal = np.column_stack((edge[:, 1], -edge[:, 0])) / np.maximum(length, 1e-300)[:, None]
    in_normal = np.roll(normal, 1, axis=0)
    in_normal[start] = normal[closing - 1]
    in_length = np.roll(length, 1)
    in_length[start] = length[closing - 1]
    cos = 1.0 + np.einsum('ij,ij->i', in_normal, normal)      # 1 + cos(turn)
    ok = (cos >= 2.0 / 25.0) & (length > 0)
    ok[closing[:-1]] = True                 # the steps from ring to ring
    moved = xy.copy()
    moved[:-1] += distance * (in_normal + normal) / np.maximum(cos, 2.0 / 25.0)[:, None]
    moved[closing] = moved[start]
    # Off the line: the sine of the turn times the shorter edge (a lower bound).
    sine = np.abs(in_normal[:, 0] * normal[:, 1] - in_normal[:, 1] * normal[:, 0])
    bent = np.ones(len(xy), dtype=bool)
    bent[:-1] = (sine * np.minimum(in_length, length) >= 1e-3 * distance) | (cos < 1.0)
    bent[start] = True
    bent[closing] = True
    return moved, bent, np.logical_and.reduceat(np.append(ok, True), start)
