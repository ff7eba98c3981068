"""
Shortest paths between every two nodes of a small roadmap, for the searches that follow.

A roadmap of at most ``MAX_NODES`` nodes that is searched again (a map or a scene planned on
more than once: a robot's day on one map) gets, once, every tangent-compatible edge tested
and the shortest path between every two nodes (scipy's Dijkstra, in C). A later search is
then the legs of its start and goal and one table lookup. The graph is the one A* searches
(:mod:`cfs_planner.core.search.astar`): edges between nodes tangent at both ends, legs
checked as the search's :class:`~cfs_planner.core.search.endpoints.Legs` check them, the
straight lines between the ends where clear; so the answer is the same optimum.
"""
import math
from typing import Optional

from cfs_planner.core.search.endpoints import direct_clear
from cfs_planner.core.search.tangency import tangent_at
import numpy as np
import scipy.sparse as sp
# Loads much of scipy (about 0.1 s, once per process): at import, not in a plan.
from scipy.sparse.csgraph import shortest_path

# Roadmaps with more nodes keep the A* (the table's set-up grows with the pairs).
MAX_NODES = 600
# Searches of one roadmap before its table is built (a first plan never pays for it), and
# one more per this many nodes: the set-up (14 ms for tb3_sandbox's 287 nodes) should be
# earned back by the searches it saves (about 0.5 ms each there), not spent on a roadmap
# that a dropped box replaces after a plan or two.
MIN_SEARCHES = 1
NODES_PER_SEARCH = 50


class NodeTable:
    """Every node pair's shortest distance over the roadmap's visibility graph, and the way."""

    def __init__(self, rm):
        nodes = rm.nodes
        n = len(nodes)
        compatible = rm.directions.matrix()
        # Either way round: a pair tangent at both ends by one float evaluation is an edge.
        i, j = np.nonzero(np.triu(compatible | compatible.T, 1))
        with rm.lock:
            known = rm.vis[i, j]              # a copy (fancy indexing)
        unknown = known == 0
        if unknown.any():
            values = np.where(rm.node_pairs_visible(i[unknown], j[unknown]), 1, 2)
            with rm.lock:
                rm.record_edges(i[unknown], j[unknown], values)
            known[unknown] = values
        visible = known == 1
        i, j = i[visible], j[visible]
        length = np.hypot(*(nodes[j] - nodes[i]).T)
        # Coincident nodes (touching obstacles): a zero weight would read as no edge.
        length = np.maximum(length, 1e-12 * max(float(np.ptp(nodes)), 1.0))
        graph = sp.csr_matrix((length, (i, j)), shape=(n, n))
        self.distance, self.previous = shortest_path(graph, method='D', directed=False,
                                                     return_predecessors=True)
        self.rm = rm

    def way(self, a: int, b: int) -> list:
        """Return the node indices from ``a`` to ``b`` (both included)."""
        out = [b]
        while out[-1] != a:
            out.append(int(self.previous[a, out[-1]]))
        return out[::-1]

    def search(self, sources, targets, checker):
        """
        Return ``(path, cost)`` of the shortest way from any source to any target, or None.

        ``sources`` / ``targets`` are the :class:`~cfs_planner.core.search.endpoints.End`
        options of the start and the goal, as A* gets them; the caller has found the straight
        line between the first of each (the start and the goal themselves) blocked.
        """
        rm = self.rm
        nodes = rm.nodes
        best_cost, best = math.inf, None
        src_legs = [_legs(rm, e) for e in sources]
        tgt_legs = [_legs(rm, e) for e in targets]
        for s, (si, sd) in enumerate(src_legs):
            for t, (ti, td) in enumerate(tgt_legs):
                if not (si.size and ti.size):
                    continue
                total = sd[:, None] + self.distance[np.ix_(si, ti)] + td[None, :]
                k = int(np.argmin(total))
                cost = float(total.flat[k]) + sources[s].cost + targets[t].cost
                if cost < best_cost:
                    best_cost, best = cost, (s, t, int(si[k // ti.size]), int(ti[k % ti.size]))
        # The straight lines between the ends, shortest first, where they beat the nodes.
        direct = sorted((src.cost + tgt.cost + float(np.hypot(*(src.point - tgt.point))), s, t)
                        for s, src in enumerate(sources) for t, tgt in enumerate(targets))
        for cost, s, t in direct:
            if cost >= best_cost:
                break
            if (s or t) and direct_clear(sources[s], targets[t], checker):
                chain = sources[s].chain + targets[t].chain[::-1]
                return np.asarray(chain, dtype=float), cost
        if best is None:
            return None
        s, t, a, b = best
        mid = [nodes[k] for k in self.way(a, b)]
        chain = sources[s].chain + mid + targets[t].chain[::-1]
        return np.asarray(chain, dtype=float), best_cost


def _legs(rm, end):
    """Return the nodes an end reaches by a clear leg tangent at the node, and the lengths."""
    nodes = rm.nodes
    cand = np.flatnonzero(tangent_at(rm.rel_a, rm.rel_b, end.point - nodes, rm.size_a,
                                     rm.size_b))
    free = end.legs.free_among(cand)
    return free, np.hypot(nodes[free, 0] - end.point[0], nodes[free, 1] - end.point[1])


def table_for(rm) -> Optional[NodeTable]:
    """Return the roadmap's table (built once it has been searched often enough), or None."""
    if rm.table is not None:
        return rm.table
    if not 0 < len(rm.nodes) <= MAX_NODES:
        return None
    with rm.lock:
        rm.searches += 1
        due = rm.searches > max(MIN_SEARCHES, len(rm.nodes) // NODES_PER_SEARCH)
    if not due:
        return None
    table = NodeTable(rm)
    rm.table = table
    return table
