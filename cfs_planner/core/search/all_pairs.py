"""
Shortest paths between every two nodes of a small roadmap, for the searches that follow.

A roadmap of at most ``MAX_NODES`` nodes that is searched again (a map or a scene planned on
more than once: a robot's day on one map) gets, once, every tangent-compatible edge tested
and the shortest path between every two nodes (scipy's Dijkstra, in C). A later search is
then the legs of its start and goal and one table lookup. A roadmap built from such a one
by adding an obstacle (a replan) knows its graph too, but for the new nodes: until its own
table is due, each search is an A* over it
(:class:`~cfs_planner.core.search.graph_search.GraphSearch`, its search in
:mod:`cfs_planner.core.search.inherited_graph`). The graph is the
one A* searches (:mod:`cfs_planner.core.search.astar`): edges between nodes tangent at both
ends, legs checked as the search's :class:`~cfs_planner.core.search.endpoints.Legs` check
them, the straight lines between the ends where clear; so the answer is the same optimum.
"""
import math

from cfs_planner.core.search.endpoints import batch_legs, confirm
from cfs_planner.core.search.graph_search import GraphSearch, shortest_direct, straight, \
    tested_edges
from cfs_planner.core.search.inherited_graph import fresh_pairs, TableGraph
from cfs_planner.core.search.table_legs import cheapest_clear, tangents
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
# Roadmaps of at most this many nodes are searched over their whole graph from their first
# search on (every tangent pair tested in one batch, one Dijkstra: GraphSearch): on a few
# dozen nodes that costs less than the A*'s batch of tests per expanded node.
WHOLE_GRAPH_NODES = 40


class NodeTable:
    """Every node pair's shortest distance over the roadmap's visibility graph, and the way."""

    def __init__(self, rm):
        n = len(rm.nodes)
        i, j, length = visible_edges(rm)
        self.edges = (i, j)               # for a roadmap built from this one (GraphSearch)
        self.graph = TableGraph(n, i, j, length)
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

    def search(self, sources, targets, direct):
        """
        Return ``(path, cost)`` of the shortest way from any source to any target, or None.

        ``sources`` / ``targets`` are the :class:`~cfs_planner.core.search.endpoints.End`
        options of the start and the goal, as A* gets them, ``direct`` their
        :class:`~cfs_planner.core.search.endpoints.DirectLines`. The straight line from
        the start to the goal, when the caller left it unknown, is tested with the first
        legs and returned when clear. The legs are tested in the order of the ways
        through them (:func:`~cfs_planner.core.search.table_legs.cheapest_clear`): the
        way A* would find, for a few legs.
        """
        rm = self.rm
        nodes = rm.nodes
        ends_ = list(sources) + list(targets)
        cands = tangents(rm, ends_)
        lengths = [e.tangent_length for e in ends_]
        n_src = len(sources)
        ways = []
        for s, (si, sd) in enumerate(zip(cands[:n_src], lengths[:n_src])):
            for t, (ti, td) in enumerate(zip(cands[n_src:], lengths[n_src:])):
                if si.size and ti.size:
                    ways.append((s, t, si, ti, sd[:, None] + self.distance[si[:, None], ti]
                                 + td[None, :]))
        best_cost, best = math.inf, None
        for w, (s, t, si, ti, total) in enumerate(ways):
            found = cheapest_clear(rm, sources[s], targets[t], si, ti, total, best_cost,
                                   direct)
            if w == 0 and direct.clear(0, 0):   # tested with those legs, unless known
                return straight(sources[0], targets[0])
            if found is not None:
                best_cost, best = found[1], (s, t, int(si[found[0] // ti.size]),
                                             int(ti[found[0] % ti.size]))
        if not ways and direct.clear(0, 0):
            return straight(sources[0], targets[0])
        # The straight lines between the ends, shortest first, where they beat the nodes.
        found = shortest_direct(sources, targets, best_cost, direct)
        if found is not None:
            return found
        if best is None:
            return None
        s, t, a, b = best
        way, head, tail = self.way(a, b), sources[s].chain, targets[t].chain[::-1]
        chain = np.empty((len(head) + len(way) + len(tail), 2))
        chain[len(head):len(head) + len(way)] = nodes[way]
        for k, p in enumerate(head):     # a point or two each: a row at a time
            chain[k] = p
        for k, p in enumerate(tail, len(head) + len(way)):
            chain[k] = p
        return chain, best_cost


def visible_edges(rm):
    """
    Return ``(i, j, length)`` of every edge of the roadmap's graph (``i < j``).

    Edges are the node pairs tangent at both ends, either way round, that are visible;
    the pairs not tested yet are tested now (and stored in the roadmap).
    """
    return tested_edges(rm, *tangent_pairs(rm))


def tangent_pairs(rm):
    """Return ``(i, j)`` of the node pairs tangent at both ends, either way round (i < j)."""
    compatible = rm.pair_table()
    if compatible is None:
        compatible = rm.directions.matrix()
    # Either way round: a pair tangent at both ends by one float evaluation is an edge.
    i, j = np.nonzero(compatible | compatible.T)
    return i[i < j], j[i < j]             # (np.triu costs more than this, on a bool table)


def inherited_edges(rm):
    """
    Return :func:`visible_edges` of a roadmap built from a base with its table.

    The base's edges between nodes both roadmaps have (unchanged) stay edges unless the
    added obstacle blocks them (the roadmap tested them again: see Roadmap.with_added);
    its other pairs were tested blocked. So only the pairs with a fresh node are new.
    """
    return tested_edges(rm, *inherited_pairs(rm))


def inherited_pairs(rm):
    """Return ``(i, j)``: the pairs :func:`inherited_edges` tests (the unknown) and keeps."""
    inh = rm.inherited
    bi, bj = inh.edges
    i, j = inh.new_of[bi], inh.new_of[bj]
    keep = (i >= 0) & (j >= 0)
    i, j = i[keep], j[keep]
    a, b = fresh_pairs(rm)
    return np.concatenate((np.minimum(i, j), a)), np.concatenate((np.maximum(i, j), b))


def exact_first(rm, sources, targets, direct) -> bool:
    """
    Test the exact legs and straight lines of a search that goes through the whole graph.

    For a search :func:`searched_whole` foresees: the ends' legs that are checked exactly
    go in one call with the exact straight lines, the line from the start to the goal among
    them (the search asks for that one first), and with the legs to the exit points that
    :func:`~cfs_planner.core.search.endpoints.ends` left unchecked. Returns False when one
    of those is blocked (see :func:`~cfs_planner.core.search.endpoints.confirm`).
    """
    every = list(sources) + list(targets)
    # Only the legs of ends outside the search free space are exact (batch_legs skips the
    # others): with none of those and no exit leg waiting, there is nothing to test.
    ends_ = [e for e in every if not e.legs.inside
             and (e.legs.memo_key is None or e.legs.memo_key not in rm.reach_memo)]
    exits = [e for e in every if e.unchecked is not None]
    if not ends_ and not exits:
        return True
    clear = batch_legs(rm, ends_, tangents(rm, ends_), direct, exact_only=True, exits=exits)
    return confirm(rm, exits, clear)


def searched_whole(rm) -> bool:
    """Tell whether :func:`table_for` gives the roadmap's next search something."""
    if rm.table is not None:
        return True
    n = len(rm.nodes)
    if not 0 < n <= MAX_NODES:
        return False
    return (rm.graph_search is not None or rm.searches + 1 > max(MIN_SEARCHES,
                                                                 n // NODES_PER_SEARCH)
            or (rm.inherited is not None and rm.inherited.edges is not None)
            or n <= WHOLE_GRAPH_NODES)


def table_for(rm):
    """
    Return the roadmap's table (built once it has been searched often enough), or None.

    Before its table is due, a roadmap built from a base with one (see
    :meth:`~cfs_planner.core.search.roadmap.Roadmap.with_added`) gets a
    :class:`GraphSearch` instead: the same answers from the same graph; so does a roadmap
    of at most ``WHOLE_GRAPH_NODES`` nodes, over every tangent pair.
    """
    if rm.table is not None:
        return rm.table
    if not 0 < len(rm.nodes) <= MAX_NODES:
        return None
    with rm.lock:
        rm.searches += 1
        due = rm.searches > max(MIN_SEARCHES, len(rm.nodes) // NODES_PER_SEARCH)
    if not due:
        if rm.graph_search is None:
            if rm.inherited is not None and rm.inherited.edges is not None:
                rm.graph_search = GraphSearch(rm)
            elif len(rm.nodes) <= WHOLE_GRAPH_NODES:
                rm.graph_search = GraphSearch(rm, tangent_pairs(rm))
            else:
                return None
        return rm.graph_search
    table = NodeTable(rm)
    rm.table = table
    return table
