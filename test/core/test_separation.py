"""The pair geometry's vectorised kernel against its formulas written out per pair."""
import math

from cfs_planner.core.separation import MIN_SQUARE, pair_geometry
import numpy as np
import pytest

TOUCH = 1e-9


def _clip(x):
    return min(max(x, 0.0), 1.0)


def _first_min(values):
    best = 0
    for i, x in enumerate(values):
        if x < values[best]:
            best = i
    return best


def _one_pair(a, b, ring, count, scale):
    """Return (distance, nx, ny, support, penetrating) of one pair in Python floats."""
    v = len(ring)
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    dd = dx * dx + dy * dy
    seg_ok = dd > MIN_SQUARE
    inv_dd = 1.0 / (dd if seg_ok else 1.0)
    edges = []
    for j in range(v):
        ex, ey = ring[(j + 1) % v][0] - ring[j][0], ring[(j + 1) % v][1] - ring[j][1]
        ee = ex * ex + ey * ey
        ok = ee > MIN_SQUARE
        edges.append((ex, ey, 1.0 / ee if ok else 0.0, 1.0 / math.sqrt(ee) if ok else 0.0,
                      0.0 if ok else -math.inf))
    av = [(x - ax, y - ay) for x, y in ring]
    bv = [(x - dx, y - dy) for x, y in av]
    gaps = []
    for x, y in av:                          # each vertex against the segment
        t = _clip((x * dx + y * dy) * inv_dd)
        gaps.append((t * dx - x, t * dy - y))
    for end in (av, bv):                     # each end against the edges
        for (x, y), (ex, ey, inv_ee, _, _) in zip(end, edges):
            s = _clip(-(x * ex + y * ey) * inv_ee)
            gaps.append((-x - s * ex, -y - s * ey))
    squares = [gx * gx + gy * gy for gx, gy in gaps]
    best = _first_min(squares)
    distance = math.sqrt(squares[best])
    touch = distance <= TOUCH * scale
    inv = 1.0 / (1.0 if touch else distance)
    nx, ny = gaps[best][0] * inv, gaps[best][1] * inv
    sep = [min((ex * ya - ey * xa) * il, (ex * yb - ey * xb) * il) + no
           for (xa, ya), (xb, yb), (ex, ey, _, il, no) in zip(av, bv, edges)]
    inv_d = math.sqrt(inv_dd)
    w = [(y * dx - x * dy) * inv_d for x, y in av]
    sep += [-max(w), min(w)] if seg_ok else [-math.inf, -math.inf]
    axis = _first_min([-x for x in sep])
    penetrating = touch or (count >= 3 and sep[axis] <= 0.0)
    if penetrating:
        if axis < v:
            ex, ey, _, il, _ = edges[axis]
            nx, ny = ey * il, -ex * il
        else:
            sign = -1.0 if axis == v + 1 else 1.0
            nx, ny = -dy * inv_d * sign, dx * inv_d * sign
        if not math.isfinite(sep[axis]):
            nx, ny = 0.0, 1.0
        distance = 0.0
    support = max(nx * x + ny * y for x, y in ring)
    return distance, nx, ny, support, penetrating


def _pieces(rng, k, width):
    """K padded CCW pieces of 1 to ``width`` vertices (points, segments, polygons)."""
    verts = np.empty((k, width, 2))
    counts = rng.integers(1, width + 1, size=k)
    for i, c in enumerate(counts):
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, c))
        size = rng.uniform(0.2, 2.0)
        ring = rng.normal(0.0, 3.0, 2) + size * np.c_[np.cos(angles), np.sin(angles)]
        verts[i, :c] = ring
        verts[i, c:] = ring[-1]
    return verts, counts


@pytest.mark.parametrize('seed, k', [(seed, 40) for seed in range(6)] + [(6, 900)])
def test_the_kernel_gives_the_numbers_of_its_formulas_pair_by_pair(seed, k):
    # (900 pairs: beyond REPEAT_ELEMENTS, the pairs' values broadcast, not repeated.)
    rng = np.random.default_rng(seed)
    width = int(rng.integers(1, 9)) if k < 100 else 8
    verts, counts = _pieces(rng, k, width)
    a = rng.normal(0.0, 3.0, (k, 2))
    b = a + rng.normal(0.0, 2.0, (k, 2))
    b[::7] = a[::7]                               # points
    b[3::11] = a[3::11] + 1e-170                  # float-tiny segments
    a[5::9] = verts[5::9].mean(axis=1)            # ends inside the pieces
    dist, normal, support, pen = pair_geometry(a, b, verts, counts)
    scale = 1.0 + max(float(np.abs(verts).max()), float(np.abs(a).max()))
    for i in range(k):
        want = _one_pair(a[i].tolist(), b[i].tolist(), verts[i].tolist(), counts[i], scale)
        got = (float(dist[i]), float(normal[i, 0]), float(normal[i, 1]), float(support[i]),
               bool(pen[i]))
        assert got == want, i
    assert pen.any() and not pen.all()
