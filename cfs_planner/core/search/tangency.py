"""
The tangent test of the visibility graph: which lines can be part of a shortest path.

A shortest path around polygons only bends at reflex corners of free space, and leaves
and meets each corner along a line that is tangent there: both ring neighbours of the
corner lie on one side of it. Lines that fail the test are never checked for visibility,
which is most of the work the search saves.
"""
import math
from typing import Optional, Tuple

import numpy as np

# Relative size (sine of the angle) below which a line counts as running along an edge.
TANGENT_TOLERANCE = 1e-9
# Tables of at most this many nodes take the full test on every pair: picking the pairs
# that pass the cheap test costs more than it saves there (17 nodes: 31 -> 23 us).
DENSE_TABLE_NODES = 64


def unit(v):
    """Return the rows of ``v`` scaled to unit length (zero rows stay zero)."""
    v = np.asarray(v, dtype=float).reshape(-1, 2)
    size = np.hypot(v[:, 0], v[:, 1])
    return v / np.where(size > 0, size, 1.0)[:, None]


def tangent_at(rel_a, rel_b, d, size_a=None, size_b=None) -> np.ndarray:
    """
    Tell whether lines leaving nodes along ``d`` are tangent to the obstacle there.

    ``rel_a``/``rel_b`` are the ring neighbours of the nodes relative to them (``size_a``
    / ``size_b`` their lengths, computed when not given); a line through a convex corner
    is tangent when both neighbours lie on one side of it (a shortest path never enters
    an obstacle at a corner).
    """
    rel_a = np.asarray(rel_a, dtype=float)
    rel_b = np.asarray(rel_b, dtype=float)
    if size_a is None:
        size_a = np.hypot(rel_a[..., 0], rel_a[..., 1])
    if size_b is None:
        size_b = np.hypot(rel_b[..., 0], rel_b[..., 1])
    dx, dy = d[..., 0], d[..., 1]
    return tangent_by_axis(dx, dy, rel_a[..., 0], rel_a[..., 1], rel_b[..., 0], rel_b[..., 1],
                           size_a, size_b, np.hypot(dx, dy))


def tangent_by_axis(dx, dy, ax, ay, bx, by, size_a, size_b, length) -> np.ndarray:
    """
    Do :func:`tangent_at` on coordinates by axis: ``dx, dy`` the lines, ``length`` theirs.

    ``ax, ay`` / ``bx, by`` are the neighbours relative to the nodes, ``size_a`` /
    ``size_b`` their lengths (all broadcast together).
    """
    ca = dx * ay - dy * ax
    cb = dx * by - dy * bx
    # A line along an edge (a start or goal on the inflated boundary, collinear nodes) is
    # tangent: crosses within float noise of zero count as zero.
    tol = TANGENT_TOLERANCE * length
    return (ca * cb >= 0) | (np.abs(ca) <= tol * size_a) | (np.abs(cb) <= tol * size_b)


def not_tangent(dx, dy, ca, cb, ax, ay, bx, by) -> np.ndarray:
    """
    Tell for each pair (u, v) whether the line u -> v is not tangent at u or at v.

    ``dx, dy``: v - u; ``ca, cb``: its crosses with u's unit neighbour directions; ``ax ..
    by``: v's unit neighbour directions. Not tangent at a node: its neighbours lie
    strictly (beyond float noise) on opposite sides of the line.
    """
    tol = TANGENT_TOLERANCE * (np.abs(dx) + np.abs(dy))
    bad = opposite_sides(ca, cb, tol)
    bad |= opposite_sides(dx * ay - dy * ax, dx * by - dy * bx, tol)
    return bad


def opposite_sides(ca, cb, tol) -> np.ndarray:
    """Tell where a node's two neighbours lie strictly (beyond ``tol``) on opposite sides."""
    return (ca * cb < 0) & (np.abs(ca) > tol) & (np.abs(cb) > tol)


def _unit_columns(v, size=None):
    """Return the x and y columns of :func:`unit` of ``v`` (``size``: its row lengths)."""
    if size is None:
        v = unit(v)
        return np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1])
    # Both columns divided at once, by rows (the same divisions, contiguous results).
    return np.divide(np.asarray(v, dtype=float).reshape(-1, 2).T,
                     np.where(size > 0, size, 1.0), order='C')


class NodeDirections:
    """
    Graph nodes with their unit ring-neighbour directions, one contiguous array each.

    The layout of the fused tangent test (the hot loop of the search). ``noise`` is the
    largest float-noise allowance of the test over any pair of the nodes:
    |cross| <= TANGENT_TOLERANCE * (|dx| + |dy|) with unit neighbours and
    |dx| + |dy| <= 2 * span, so a rejected pair has a product below -noise.
    """

    def __init__(self, x, y, ax, ay, bx, by, noise: float):
        self.x, self.y = x, y
        self.ax, self.ay, self.bx, self.by = ax, ay, bx, by
        self.noise = noise

    @classmethod
    def of_nodes(cls, nodes, rel_a, rel_b, size_a=None, size_b=None) -> 'NodeDirections':
        """
        Build them from node coordinates and their neighbours relative to them.

        ``size_a`` / ``size_b``: the neighbours' distances when known (as :func:`unit`
        computes them, so the same directions).
        """
        xy = np.asarray(nodes, dtype=float).reshape(-1, 2).T.copy()   # (rows contiguous)
        x, y = xy
        ax, ay = _unit_columns(rel_a, size_a)
        bx, by = _unit_columns(rel_b, size_b)
        span = float((xy.max(axis=1) - xy.min(axis=1)).max()) if len(x) else 0.0
        return cls(x, y, ax, ay, bx, by, TANGENT_TOLERANCE * 2.0 * (2.0 * span) ** 2)

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, index: np.ndarray) -> 'NodeDirections':
        """Return the nodes at ``index`` (copies), with the same noise allowance."""
        return NodeDirections(self.x[index], self.y[index], self.ax[index], self.ay[index],
                              self.bx[index], self.by[index], self.noise)

    def node(self, u: int) -> Tuple[float, ...]:
        """Node ``u``'s coordinates and unit neighbour directions."""
        return (self.x[u], self.y[u], self.ax[u], self.ay[u], self.bx[u], self.by[u])

    def matrix(self) -> np.ndarray:
        """
        Return the (k, k) table of :meth:`compatible` over all the nodes.

        Row i tells which nodes are tangent-compatible with node i (False on the
        diagonal), by the same floating-point operations element by element, so a row
        equals the per-node answer.
        """
        x, y, ax, ay, bx, by = self.x, self.y, self.ax, self.ay, self.bx, self.by
        k = len(x)
        dx = x[None, :] - x[:, None]
        dy = y[None, :] - y[:, None]
        ca = dx * ay[:, None] - dy * ax[:, None]
        cb = dx * by[:, None] - dy * bx[:, None]
        if k <= DENSE_TABLE_NODES:
            # The full test on every pair: a pair the cheap test rejects fails it too (see
            # the class notes), so the same answers.
            out = ~not_tangent(dx, dy, ca, cb, ax, ay, bx, by)
            np.fill_diagonal(out, False)
            return out
        # The cheap test at the first end, then the full test on the pairs that pass it.
        pre = ca * cb >= -self.noise
        np.fill_diagonal(pre, False)
        i, j = np.nonzero(pre)
        bad = not_tangent(dx[i, j], dy[i, j], ca[i, j], cb[i, j], ax[j], ay[j], bx[j], by[j])
        out = np.zeros((k, k), dtype=bool)
        out[i[~bad], j[~bad]] = True
        return out

    def compatible(self, node: Tuple[float, ...], own: Optional[int]) -> np.ndarray:
        """
        Return the positions of the nodes whose line to ``node`` is tangent at both ends.

        ``node`` is as :meth:`node` gives it; ``own`` its position here (left out), or
        None. At most nodes (the vertices of round corners) few directions are tangent,
        so a cheap test at ``node`` alone (a superset: its float-noise allowance is the
        largest any pair can have) comes first and the full test only runs on what
        passes it.
        """
        ux, uy, uax, uay, ubx, uby = node
        dx = self.x - ux
        dy = self.y - uy
        ca = dx * uay - dy * uax
        cb = dx * uby - dy * ubx
        prod = ca * cb
        pre = (prod >= -self.noise).nonzero()[0]
        if own is not None:
            pre = pre[pre != own]
        # not_tangent, with its test at ``node`` only where that can fail (a negative
        # product, rare past the cheap test): the same operations, the same answers.
        dx, dy = dx[pre], dy[pre]
        tol = TANGENT_TOLERANCE * (np.abs(dx) + np.abs(dy))
        ca2 = dx * self.ay[pre] - dy * self.ax[pre]
        cb2 = dx * self.by[pre] - dy * self.bx[pre]
        bad = (ca2 * cb2 < 0) & (np.abs(ca2) > tol) & (np.abs(cb2) > tol)
        neg = (prod[pre] < 0).nonzero()[0]
        if neg.size:
            ca, cb = ca[pre[neg]], cb[pre[neg]]
            bad[neg] |= (np.abs(ca) > tol[neg]) & (np.abs(cb) > tol[neg])
        return pre[~bad]


class PairTest:
    """
    When to test all pairs of k nodes for tangency at once instead of node by node.

    One node's test costs about ``PER_CALL + PER_NODE * k`` and the table of all pairs
    about ``BASE + PER_PAIR * k**2`` (microseconds, numpy overhead included); the table is
    made once the per-node tests so far have cost as much (so at most about twice the
    cheaper way), and never for more than ``MAX_NODES`` nodes (its memory).
    """

    PER_CALL, PER_NODE, BASE, PER_PAIR = 20.0, 0.005, 20.0, 0.012
    MAX_NODES = 400

    def __init__(self, k: int):
        self.k = int(k)
        self.calls = 0
        self.table = None
        self.worth = (self.BASE + self.PER_PAIR * self.k * self.k) / (
            self.PER_CALL + self.PER_NODE * self.k) if self.k <= self.MAX_NODES else math.inf

    def rows(self, make) -> Optional[np.ndarray]:
        """Count one node's test; return the table (``make()``) once worth it, else None."""
        if self.table is None:
            self.calls += 1
            if self.calls < self.worth:
                return None
            self.table = make()
        return self.table
