"""
A cheap, sure test that sight lines from a graph node are blocked, before GEOS tests the rest.

In a field of obstacles almost every line the search asks about is blocked (97 % on 3000
obstacles), most of them close to the node it leaves, and GEOS pays microseconds for each
against the whole free space. Seen from a point ``u`` off a polyline chain of the free
space's boundary, the chain covers an arc of directions (its angles unwrapped along it, a
connected set); every ray from ``u`` strictly inside that arc meets the chain no farther
than the chain's farthest vertex. So a line from ``u`` whose direction lies strictly inside
the arc and which is longer than that distance meets the boundary: it is blocked, which is
exactly what GEOS would say. Over the chains near ``u``, the shortest such distance per
direction bin gives a profile that answers every line from ``u`` with one look-up; only the
lines it cannot call blocked go to GEOS.

A hole of the free space, seen from outside its bounding box, covers the same arc as its
convex hull, at the same farthest distance: holes are taken as their hulls (fewer vertices).
"""
import math

import numpy as np
import shapely

# Chains of the outer rings have at most this many edges.
CHAIN_EDGES = 16
# Direction bins of the profile.
BINS = 4096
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
    The chains of a free space's boundary (hull rings of holes, pieces of outer rings).

    ``free_tol`` is the region whose boundary blocks lines; ``scale`` the scene's size (for
    the margins). :meth:`blocked` gives the sure test of lines from one point.
    """

    def __init__(self, free_tol, scale: float):
        self.scale = float(scale)
        self.margin = NEAR_MARGIN * self.scale
        parts = shapely.get_parts(free_tol)
        chains = []
        if len(parts):
            exteriors = shapely.get_exterior_ring(parts)
            rings, owner = shapely.get_rings(parts, return_index=True)
            # Each part's rings come exterior first, then its holes.
            holes = rings[np.r_[False, owner[1:] == owner[:-1]]] if len(rings) else rings
            if len(holes):
                hulls = shapely.convex_hull(shapely.polygons(holes))
                hulls = hulls[shapely.get_type_id(hulls) == 3]
                coords, ring = shapely.get_coordinates(shapely.get_exterior_ring(hulls),
                                                       return_index=True)
                chains.extend(np.split(coords, np.flatnonzero(np.diff(ring)) + 1))
            coords, ring = shapely.get_coordinates(exteriors, return_index=True)
            for xy in np.split(coords, np.flatnonzero(np.diff(ring)) + 1):
                for k in range(0, len(xy) - 1, CHAIN_EDGES):
                    chains.append(xy[k:k + CHAIN_EDGES + 1])
        chains = [c for c in chains if len(c) >= 2]
        self.count = len(chains)
        if not chains:
            self.tree = None
            return
        self.sizes = np.array([len(c) for c in chains], dtype=np.int64)
        self.starts = np.concatenate(([0], np.cumsum(self.sizes)[:-1]))
        self.xy = np.concatenate(chains)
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
        # Chains whose box holds u are left out: their angles need not unwrap robustly.
        near = near[~((b[:, 0] - m <= x) & (x <= b[:, 2] + m)
                      & (b[:, 1] - m <= y) & (y <= b[:, 3] + m))]
        if not near.size:
            return out
        sizes = self.sizes[near]
        first = np.cumsum(sizes) - sizes
        rows = np.repeat(self.starts[near] - first, sizes) + np.arange(int(sizes.sum()))
        px = self.xy[rows, 0] - x
        py = self.xy[rows, 1] - y
        angle = np.arctan2(py, px)
        # Unwrap along each chain: every edge turns by less than pi seen from u.
        step = np.empty_like(angle)
        step[1:] = angle[1:] - angle[:-1]
        step = (step + math.pi) % (2.0 * math.pi) - math.pi
        step[first] = angle[first]
        lifted = np.cumsum(step)
        lifted -= np.repeat(lifted[first] - angle[first], sizes)
        lo = np.minimum.reduceat(lifted, first)
        span = np.maximum.reduceat(lifted, first) - lo
        far = np.maximum.reduceat(np.hypot(px, py), first) * (1.0 + DISTANCE_MARGIN) + m
        # The bins lying wholly inside each arc (margins kept), wrapped around the circle.
        width = 2.0 * math.pi / BINS
        start = lo % (2.0 * math.pi)
        k0 = np.ceil((start + ANGLE_MARGIN) / width).astype(np.int64)
        k1 = np.floor((start + span - ANGLE_MARGIN) / width).astype(np.int64)
        ok = (span < 2.0 * math.pi - 1e-6) & (k1 > k0)
        if not ok.any():
            return out
        k0, count, far = k0[ok], (k1 - k0)[ok], far[ok]
        offset = np.cumsum(count) - count
        bins = (np.repeat(k0 - offset, count) + np.arange(int(count.sum()))) % BINS
        profile = np.full(BINS, np.inf)
        np.minimum.at(profile, bins, np.repeat(far, count))
        direction = np.arctan2(vy, vx) % (2.0 * math.pi)
        out = length > profile[(direction / width).astype(np.int64) % BINS]
        return out
