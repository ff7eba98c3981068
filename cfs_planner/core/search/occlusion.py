"""
A cheap, sure test that sight lines from a graph node are blocked, before GEOS tests the rest.

In a field of obstacles almost every line the search asks about is blocked (97 % on 3000
obstacles), most of them close to the node it leaves, and GEOS pays microseconds for each
against the whole free space. Seen from a point ``u`` off a polyline chain of the free
space's boundary, the directions to the chain's points form an arc (the chain is
connected); every ray from ``u`` strictly inside that arc meets the chain no farther than
the chain's farthest vertex. So a line from ``u`` whose direction lies strictly inside
the arc and which is longer than that distance meets the boundary: it is blocked, which is
exactly what GEOS would say. Over the chains near ``u``, the shortest such distance per
direction bin gives a profile that answers every line from ``u`` with one look-up; only the
lines it cannot call blocked go to GEOS.

A hole of the free space, seen from outside its bounding box, covers the same arc as its
convex hull, at the same farthest distance: holes are taken as their hulls (fewer vertices,
and convex), the outer rings edge by edge.
"""
import math

import numpy as np
import shapely

# Direction bins of the profile.
BINS = 1024
# The profile looks at the chains in a square around the node holding about this many
# chains on average (the scene's area per chain sets its size).
WINDOW_CHAINS = 200
# Angular margin (radians) kept inside each arc, far above the rounding of the angles.
ANGLE_MARGIN = 1e-9
# Relative margin on distances, and on the distance of a node from the chains it uses.
DISTANCE_MARGIN = 1e-9
NEAR_MARGIN = 1e-7


class Occluders:
    """
    The chains of a free space's boundary: hull rings of its holes, edges of its outer rings.

    Each chain is convex and seen from outside its box (chains whose box holds the node are
    not used), so it covers less than a half-turn around the direction to its mean vertex:
    the arc is the least and greatest angle relative to that direction, no unwrapping.
    ``free_tol`` is the region whose boundary blocks lines; ``scale`` the scene's size (for
    the margins). :meth:`blocked` gives the sure test of lines from one point.
    """

    def __init__(self, free_tol, scale: float):
        self.scale = float(scale)
        self.margin = NEAR_MARGIN * self.scale
        parts = shapely.get_parts(free_tol)
        xy, sizes = [np.zeros((0, 2))], [np.zeros(0, dtype=np.int64)]
        if len(parts):
            rings, owner = shapely.get_rings(parts, return_index=True)
            # Each part's rings come exterior first, then its holes.
            hole = np.r_[False, owner[1:] == owner[:-1]] if len(rings) else np.zeros(0, bool)
            if hole.any():
                hulls = shapely.convex_hull(shapely.polygons(rings[hole]))
                hulls = hulls[shapely.get_type_id(hulls) == 3]
                coords, ring = shapely.get_coordinates(shapely.get_exterior_ring(hulls),
                                                       return_index=True)
                xy.append(coords)
                sizes.append(np.bincount(ring)[np.unique(ring)])
            coords, ring = shapely.get_coordinates(rings[~hole], return_index=True)
            if len(coords) > 1:
                # Outer rings edge by edge (an edge is convex, a longer chain need not be).
                same = ring[1:] == ring[:-1]
                edges = np.stack([coords[:-1][same], coords[1:][same]], axis=1)
                xy.append(edges.reshape(-1, 2))
                sizes.append(np.full(len(edges), 2, dtype=np.int64))
        self.sizes = np.concatenate(sizes)
        self.count = len(self.sizes)
        if not self.count:
            self.tree = None
            return
        self.starts = np.cumsum(self.sizes) - self.sizes
        self.xy = np.concatenate(xy)
        self.anchor = np.add.reduceat(self.xy, self.starts) / self.sizes[:, None]
        self.boxes = np.stack([np.minimum.reduceat(self.xy[:, 0], self.starts),
                               np.minimum.reduceat(self.xy[:, 1], self.starts),
                               np.maximum.reduceat(self.xy[:, 0], self.starts),
                               np.maximum.reduceat(self.xy[:, 1], self.starts)], axis=1)
        self.tree = shapely.STRtree(shapely.box(*self.boxes.T))
        x0, y0 = self.boxes[:, :2].min(axis=0)
        x1, y1 = self.boxes[:, 2:].max(axis=0)
        area = max((x1 - x0) * (y1 - y0), 1e-12)
        self.window = 0.5 * math.sqrt(WINDOW_CHAINS * area / self.count)

    def blocked(self, u, targets) -> np.ndarray:
        """
        Tell for each line ``u`` -> ``targets[i]`` whether it surely meets the boundary.

        True answers are certain (GEOS would find the contact); False ones are unknown.
        """
        targets = np.asarray(targets, dtype=float).reshape(-1, 2)
        out = np.zeros(len(targets), dtype=bool)
        if self.tree is None or not len(targets):
            return out
        x, y = float(u[0]), float(u[1])
        vx = targets[:, 0] - x
        vy = targets[:, 1] - y
        length = np.hypot(vx, vy)
        reach = min(float(length.max()), self.window)
        near = self.tree.query(shapely.box(x - reach, y - reach, x + reach, y + reach))
        b = self.boxes[near]
        m = self.margin
        # Chains whose box holds u are left out (u may lie inside a hull there).
        near = near[~((b[:, 0] - m <= x) & (x <= b[:, 2] + m)
                      & (b[:, 1] - m <= y) & (y <= b[:, 3] + m))]
        if not near.size:
            return out
        sizes = self.sizes[near]
        first = np.cumsum(sizes) - sizes
        rows = np.repeat(self.starts[near] - first, sizes) + np.arange(int(sizes.sum()))
        px = self.xy[rows, 0] - x
        py = self.xy[rows, 1] - y
        a = self.anchor[near]
        mid = np.arctan2(a[:, 1] - y, a[:, 0] - x)
        # Angles relative to the mean vertex's direction: within a half-turn of it.
        rel = (np.arctan2(py, px) - np.repeat(mid, sizes) + math.pi) % (2.0 * math.pi) \
            - math.pi
        lo = np.minimum.reduceat(rel, first)
        span = np.maximum.reduceat(rel, first) - lo
        far = np.maximum.reduceat(px * px + py * py, first)
        far = np.sqrt(far) * (1.0 + DISTANCE_MARGIN) + m
        # The bins lying wholly inside each arc (margins kept), wrapped around the circle.
        width = 2.0 * math.pi / BINS
        start = (lo + mid) % (2.0 * math.pi)
        k0 = np.ceil((start + ANGLE_MARGIN) / width).astype(np.int64)
        count = np.floor((start + span - ANGLE_MARGIN) / width).astype(np.int64) - k0
        ok = count > 0
        if not ok.any():
            return out
        k0, count, far = k0[ok], count[ok], far[ok]
        offset = np.cumsum(count) - count
        bins = (np.repeat(k0 - offset, count) + np.arange(int(count.sum()))) % BINS
        profile = np.full(BINS, np.inf)
        np.minimum.at(profile, bins, np.repeat(far, count))
        direction = np.arctan2(vy, vx) % (2.0 * math.pi)
        return length > profile[(direction / width).astype(np.int64) % BINS]
