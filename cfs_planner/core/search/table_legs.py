"""
The legs of a search's start and goal to a small roadmap's nodes, as the table tests them.

:func:`tangents` finds the nodes a start or goal may join (the lines tangent there) for the
searches over a whole graph (:mod:`cfs_planner.core.search.all_pairs`); :func:`cheapest_clear`
reads a table search's ways in cost order and tests only the legs the cheapest ways need,
a few at a time, in one call with the straight lines between the ends. Every leg and line
is tested as :func:`~cfs_planner.core.search.endpoints.batch_legs` tests it.
"""
import math

from cfs_planner.core.search.endpoints import batch_legs
from cfs_planner.core.search.tangency import tangent_by_axis
import numpy as np
import shapely

# The ways whose legs a table search tests first (then twice as many each time).
FIRST_WAYS = 8


def cheapest_clear(rm, src, tgt, si, ti, total, bound, direct):
    """
    Return ``(k, cost)`` of the cheapest way of ``total`` with both legs clear, or None.

    ``total[i, j]``: the way from ``src`` by a leg to node ``si[i]``, through the table to
    ``ti[j]`` and by a leg to ``tgt`` (overwritten here); ``k`` is its index in
    ``total.flat``, ``cost`` adds the ends' costs and must lie below ``bound``. The least
    over the ways whose legs are not known blocked (the first of equal ones, as
    ``argmin`` over the clear ones gives) is the answer once its legs are known clear;
    until then the unknown legs of the ``FIRST_WAYS`` cheapest ways (then twice as many)
    are tested in one call (:func:`~cfs_planner.core.search.endpoints.batch_legs`, with
    the straight lines between the ends not known yet), and the ways through blocked legs
    are dropped. Most searches test a few legs instead of all.
    """
    size = FIRST_WAYS
    n = ti.size
    while True:
        a, b = src.legs.status[si], tgt.legs.status[ti]
        if a.any():
            total[a == 2] = math.inf
        if b.any():
            total[:, b == 2] = math.inf
        k = int(total.argmin())
        i, j = divmod(k, n)
        cost = total.item(k) + src.cost + tgt.cost
        if not cost < bound:
            return None
        if a[i] == 1 and b[j] == 1:
            return k, cost
        near = total.argpartition(size, axis=None)[:size].tolist() if size < total.size \
            else range(total.size)
        a_known, b_known = a.tolist(), b.tolist()
        rows = sorted({r for r in (w // n for w in near) if not a_known[r]} | (
            set() if a_known[i] else {i}))   # this way's legs in any case
        cols = sorted({c for c in (w % n for w in near) if not b_known[c]} | (
            set() if b_known[j] else {j}))
        _test_legs(rm, src, tgt, si, ti, rows, cols, direct)
        if src.legs.status[si[i]] == 1 and tgt.legs.status[ti[j]] == 1:
            return k, cost   # still the least: the ways dropped since were not below it
        size *= 2


def _test_legs(rm, src, tgt, si, ti, rows, cols, direct) -> None:
    """Test the legs of ``src`` to nodes ``si[rows]`` and of ``tgt`` to ``ti[cols]`` (one call)."""
    need = [si[rows], ti[cols]]
    nodes = rm.nodes
    a_len, b_len = src.tangent_length.tolist(), tgt.tangent_length.tolist()
    if src.legs.inside and tgt.legs.inside and len(direct.sources) == len(direct.targets) == 1 \
            and all(a_len[r] for r in rows) and all(b_len[c] for c in cols):
        # The common case (both ends in the search free space, no leg of zero length):
        # what batch_legs does for it, in fewer numpy calls (a few dozen us a search).
        p, q = src.point, tgt.point
        line = (0, 0) not in direct.known and (p[0] != q[0] or p[1] != q[1])
        na, nb = len(rows), len(cols)
        ends = np.empty((na + nb + line, 2, 2))
        ends[:na, 0], ends[:na, 1] = p, nodes[need[0]]
        ends[na:na + nb, 0], ends[na:na + nb, 1] = q, nodes[need[1]]
        if line:
            ends[-1] = p, q
        # The first end of each line is covered: meeting the boundary is all to test.
        mark = 1 + rm.meets_boundary(shapely.linestrings(ends))
        src.legs.status[need[0]] = mark[:na]
        tgt.legs.status[need[1]] = mark[na:na + nb]
        if line:
            direct.known[(0, 0)] = bool(mark[-1] == 1)
        return
    batch_legs(rm, [src, tgt], need, direct)
    for end, nodes in zip((src, tgt), need):
        # A leg of zero length (a node at the point) is left to Legs (see batch_legs).
        if not end.legs.status[nodes].all():
            end.legs.free_among(nodes)


def tangents(rm, ends_) -> list:
    """Return per end the nodes whose line from it is tangent there (kept on the end)."""
    todo = [e for e in ends_ if e.tangent is None]
    if todo:
        # One broadcast test for all the ends, in columns (no (ends, nodes, 2) array).
        p = np.array([e.point for e in todo], dtype=float)
        nodes, ra, rb = rm.nodes, rm.rel_a, rm.rel_b
        dx, dy = p[:, :1] - nodes[:, 0], p[:, 1:] - nodes[:, 1]
        # The legs' lengths too, kept on the end (hypot ignores the signs).
        length = np.hypot(dx, dy)
        ok = tangent_by_axis(dx, dy, ra[:, 0], ra[:, 1], rb[:, 0], rb[:, 1], rm.size_a,
                             rm.size_b, length)
        for e, row, size in zip(todo, ok, length):
            e.tangent = row.nonzero()[0]
            e.tangent_length = size[e.tangent]
    return [e.tangent for e in ends_]
