"""
An independent check that a path is free in a scene, for the tests: shapely on raw polygons.

The package's own checker (cfs_planner.core.collision) must not be the oracle of the code
that uses it, so this shares nothing with it (no STRtree, no shrunk-polygon cache, not its
tolerance). Two checks, each enough on its own to catch a segment through an obstacle:

- exact: the distance of every segment (a shapely LineString) to every raw obstacle polygon
  is at least the robot radius; for a point robot, no segment meets the polygon shrunk by
  ``TOL`` (touching a corner or running along an edge is allowed, as the package promises);
- dense sampling: points every ``STEP`` metres along every segment, none inside the
  obstacles grown by the radius with shapely's ``buffer`` (whose chords lie inside the true
  offset, so a sample inside is a real collision).

``TOL`` is looser than the package's 1e-9, so the oracle never rejects what the package may
legitimately accept; a real collision goes deeper than that.
"""
import math

import numpy as np
import shapely

TOL = 1e-8
STEP = 0.01


def _segments(path):
    """Return one shapely geometry per segment (a Point where both ends are equal)."""
    out = []
    for a, b in zip(path[:-1], path[1:]):
        out.append(shapely.Point(a) if np.array_equal(a, b) else shapely.LineString([a, b]))
    return out


def _samples(path, step):
    """Return points along every segment, at most ``step`` apart, with the segment index."""
    pts, idx = [path[:1]], [np.zeros(1, dtype=int)]
    for i, (a, b) in enumerate(zip(path[:-1], path[1:])):
        n = max(1, int(math.ceil(float(np.hypot(*(b - a))) / step)))
        t = np.linspace(0.0, 1.0, n + 1)[1:, None]
        pts.append(a + t * (b - a))
        idx.append(np.full(n, i))
    return np.vstack(pts), np.concatenate(idx)


def path_problem(scene, path, step=STEP):
    """Return why ``path`` (M, 2) is not free in ``scene``, or None when it is."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
        return f'not a path: shape {path.shape}'
    if not np.all(np.isfinite(path)):
        return 'a point is not finite'
    r = float(scene.robot_radius)
    b = scene.bounds
    lo = np.array([b.min_x + r, b.min_y + r]) - TOL
    hi = np.array([b.max_x - r, b.max_y - r]) + TOL
    out = np.any((path < lo) | (path > hi), axis=1)
    if out.any():
        i = int(np.flatnonzero(out)[0])
        return f'point {i} {path[i].tolist()} leaves the bounds shrunk by the radius'
    if not scene.obstacles:
        return None
    if len(path) == 1:
        path = np.vstack([path, path])
    segs = _segments(path)
    for ob in scene.obstacles:
        raw = ob.polygon
        if r > TOL:
            d = shapely.distance(segs, raw)
            bad = np.flatnonzero(d < r - TOL)
            if len(bad):
                return (f'segment {bad[0]} comes within {d[bad[0]]:.9g} of obstacle {ob.id} '
                        f'(radius {r:g}; exact distance)')
        else:
            core = shapely.buffer(raw, -TOL)
            bad = np.flatnonzero(shapely.intersects(segs, core))
            if len(bad):
                return f'segment {bad[0]} enters obstacle {ob.id} (exact intersection)'
    pts, idx = _samples(path, step)
    for ob in scene.obstacles:
        grown = shapely.buffer(ob.polygon, r - TOL) if r > TOL else \
            shapely.buffer(ob.polygon, -TOL)
        inside = shapely.contains_xy(grown, pts[:, 0], pts[:, 1])
        if inside.any():
            k = int(np.flatnonzero(inside)[0])
            return (f'segment {idx[k]}: the sample {pts[k].tolist()} lies within the radius '
                    f'{r:g} of obstacle {ob.id} (dense sampling)')
    return None


def assert_path_free(scene, path):
    """Assert ``path`` is free in ``scene`` by the independent checks above."""
    problem = path_problem(scene, path)
    assert problem is None, problem


def segment_clearance(scene, path):
    """Return, per segment of ``path``, its exact distance to the nearest raw obstacle."""
    path = np.asarray(path, dtype=float)
    segs = _segments(path)
    if not scene.obstacles:
        return np.full(len(segs), np.inf)
    return np.min([shapely.distance(segs, ob.polygon) for ob in scene.obstacles], axis=0)
