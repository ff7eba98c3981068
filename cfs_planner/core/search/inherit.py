"""
What a roadmap built by adding obstacles to another takes from it (Roadmap.with_added).

Whether two nodes are tangent-compatible depends only on their places and ring neighbours,
so the nodes an added obstacle leaves unchanged keep what the base knew about their pairs:
tangent candidates, rows of the table of all pairs, and (search.all_pairs) the edges of its
graph. Only the fresh nodes (the obstacle's corners, nodes whose neighbours changed) are
tested, once, against every node.
"""
from cfs_planner.core.search.tangency import NodeDirections, opposite_sides, \
    TANGENT_TOLERANCE
import numpy as np


class Inheritance:
    """
    What a roadmap takes of its base: matched nodes, candidates, tables, graph edges.

    The base's tangent candidates, its table of all pairs, its graph's edges (``edges``,
    when it has its all-pairs table, and ``graph``, the same as lists per node), and the
    fresh nodes' pairs.

    ``new_of`` maps each base node to the node at the same place in ``rm`` (or -1); it is
    narrowed to those whose ring neighbours are unchanged too. ``base_of`` is the inverse
    (-1 for the ``fresh`` nodes).
    """

    def __init__(self, base, rm, new_of: np.ndarray):
        at = (new_of >= 0).nonzero()[0]
        old, new = base.directions, rm.directions
        m = new_of.take(at)
        # (``take``: fancy indexing costs several times as much on a map's few hundred.)
        moved = ~((old.ax.take(at) == new.ax.take(m)) & (old.ay.take(at) == new.ay.take(m))
                  & (old.bx.take(at) == new.bx.take(m)) & (old.by.take(at) == new.by.take(m)))
        new_of[at[moved]] = -1
        base_of = np.empty(len(rm.nodes), dtype=np.int64)
        base_of.fill(-1)
        kept = (new_of >= 0).nonzero()[0]
        base_of[new_of.take(kept)] = kept
        # What is needed of the base, not the base itself: a roadmap built from one built
        # from another must not keep the whole chain of roadmaps alive.
        self.base_cand = base.cand
        self.base_pairs = base.pairs.table
        self.edges = None if base.table is None else base.table.edges
        # The same edges as each base node's (neighbour, length) lists, made once per base
        # (search.all_pairs.TableGraph): a replan's search walks them.
        self.graph = None if base.table is None else base.table.graph
        self.directions = new
        self.new_of, self.base_of = new_of, base_of
        self.fresh = (base_of < 0).nonzero()[0]
        self._blocks = None
        self._fresh_dirs = None

    def blocks(self):
        """
        Return ``(rows, cols)``: the fresh nodes' rows and columns of the table of all pairs.

        ``rows[r, x]`` tells whether ``fresh[r]`` -> ``x`` is tangent-compatible (the
        per-node test of ``fresh[r]``), ``cols[x, r]`` the same of ``x`` -> ``fresh[r]``;
        made once. The table is symmetric (the line the other way round has the same
        crosses, negated exactly), so ``cols`` is ``rows`` transposed.
        """
        if self._blocks is None:
            rows = compatible_rows(self.directions, self.fresh)
            self._blocks = (rows, rows.T)
        return self._blocks

    def pair_table(self):
        """Return the new roadmap's table of all pairs from the base's, or None without one."""
        table = self.base_pairs
        if table is None:
            return None
        # Rows then columns by ``take`` (a 2-D fancy index costs about eight times as much);
        # the fresh nodes read row and column 0 until they are overwritten.
        at = np.where(self.base_of >= 0, self.base_of, 0)
        out = table.take(at, axis=0).take(at, axis=1)
        if self.fresh.size:
            rows, cols = self.blocks()
            out[self.fresh, :] = rows
            out[:, self.fresh] = cols
        return out

    def candidates(self, u: int):
        """Return node ``u``'s candidates from the base roadmap's, or None."""
        b = self.base_of[u]
        if b < 0:
            return None
        known = self.base_cand.get(int(b))
        if known is None:
            return None
        if self._fresh_dirs is None:
            self._fresh_dirs = self.directions.subset(self.fresh)
        # Against the fresh nodes one node at a time: a search on a large roadmap asks a few
        # dozen nodes, fewer than the whole block would cost.
        near = self._fresh_dirs.compatible(self.directions.node(u), None)
        mapped = self.new_of[known]
        return np.union1d(mapped[mapped >= 0], self.fresh[near])


def compatible_rows(dirs: NodeDirections, rows: np.ndarray) -> np.ndarray:
    """
    Return ``dirs.matrix()[rows]`` without the rest of the table.

    The same floating-point operations element by element as :meth:`NodeDirections.matrix`,
    so the same answers.
    """
    x, y, ax, ay, bx, by = dirs.x, dirs.y, dirs.ax, dirs.ay, dirs.bx, dirs.by
    i = rows[:, None]
    dx = x[None, :] - x[i]
    dy = y[None, :] - y[i]
    ca = dx * ay[i] - dy * ax[i]
    cb = dx * by[i] - dy * bx[i]
    # As the matrix: the cheap test at the row's node, the full test on what passes it.
    prod = ca * cb
    pre = prod >= -dirs.noise
    pre[np.arange(len(rows)), rows] = False
    at = np.flatnonzero(pre)            # (flat positions: one gather per array)
    j = at % len(x)
    dx, dy = dx.reshape(-1)[at], dy.reshape(-1)[at]
    # not_tangent, its test at the row's node only where that can fail (a negative
    # product, rare past the cheap test): the same operations, the same answers.
    tol = TANGENT_TOLERANCE * (np.abs(dx) + np.abs(dy))
    bad = opposite_sides(dx * ay[j] - dy * ax[j], dx * by[j] - dy * bx[j], tol)
    neg = np.flatnonzero(prod.reshape(-1)[at] < 0)
    if neg.size:
        bad[neg] |= opposite_sides(ca.reshape(-1)[at[neg]], cb.reshape(-1)[at[neg]], tol[neg])
    out = np.zeros(pre.size, dtype=bool)
    out[at[~bad]] = True
    return out.reshape(pre.shape)
