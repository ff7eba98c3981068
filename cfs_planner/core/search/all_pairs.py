"""
Shortest paths between every two nodes of a small roadmap, for the searches that follow.

A roadmap of at most ``MAX_NODES`` nodes that is searched again (a map or a scene planned on
more than once: a robot's day on one map) gets, once, every tangent-compatible edge tested
and the shortest path between every two nodes (scipy's Dijkstra, in C). A later search is
then the legs of its start and goal and one table lookup. A roadmap built from such a one
by adding an obstacle (a replan) knows its graph too, but for the new nodes: until its own
table is due, each search is an A* over it (:class:`GraphSearch`, its search in
:mod:`cfs_planner.core.search.inherited_graph`). The graph is the
one A* searches (:mod:`cfs_planner.core.search.astar`): edges between nodes tangent at both
ends, legs checked as the search's :class:`~cfs_planner.core.search.endpoints.Legs` check
them, the straight lines between the ends where clear; so the answer is the same optimum.
"""
import heapq
import math
import threading

from cfs_planner.core.search.endpoints import batch_legs, confirm
from cfs_planner.core.search.inherited_graph import fresh_pairs, inherited_astar, TableGraph
from cfs_planner.core.search.table_legs import cheapest_clear, tangents
import numpy as np
import scipy.sparse as sp
# Loads much of scipy (about 0.1 s, once per process): at import, not in a plan.
from scipy.sparse.csgraph import dijkstra, shortest_path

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
# Graphs of at most this many nodes are searched by a Dijkstra in Python (scipy's set-up
# costs more than the search there).
SMALL_GRAPH_NODES = 64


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
                return _straight(sources[0], targets[0])
            if found is not None:
                best_cost, best = found[1], (s, t, int(si[found[0] // ti.size]),
                                             int(ti[found[0] % ti.size]))
        if not ways and direct.clear(0, 0):
            return _straight(sources[0], targets[0])
        # The straight lines between the ends, shortest first, where they beat the nodes.
        found = _direct(sources, targets, best_cost, direct)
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


def _straight(src, tgt):
    """Return ``(path, cost)`` of the straight line between two ends (the start and goal)."""
    return np.vstack([src.point, tgt.point]), float(np.hypot(*(tgt.point - src.point)))


def visible_edges(rm):
    """
    Return ``(i, j, length)`` of every edge of the roadmap's graph (``i < j``).

    Edges are the node pairs tangent at both ends, either way round, that are visible;
    the pairs not tested yet are tested now (and stored in the roadmap).
    """
    return _tested(rm, *tangent_pairs(rm))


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
    return _tested(rm, *inherited_pairs(rm))


def inherited_pairs(rm):
    """Return ``(i, j)``: the pairs :func:`inherited_edges` tests (the unknown) and keeps."""
    inh = rm.inherited
    bi, bj = inh.edges
    i, j = inh.new_of[bi], inh.new_of[bj]
    keep = (i >= 0) & (j >= 0)
    i, j = i[keep], j[keep]
    a, b = fresh_pairs(rm)
    return np.concatenate((np.minimum(i, j), a)), np.concatenate((np.maximum(i, j), b))


def _tested(rm, i, j):
    """Return the visible pairs of ``i[k]``, ``j[k]`` and their lengths (testing the unknown)."""
    nodes = rm.nodes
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
    return i, j, np.maximum(length, _tiny(nodes))


def _tiny(nodes) -> float:
    """Return the least weight of an edge (scipy reads a zero weight as no edge)."""
    return 1e-12 * max(float(np.ptp(nodes)) if len(nodes) else 0.0, 1.0)


class GraphSearch:
    """
    One search per query over a roadmap's whole graph, for a roadmap built from a tabled one.

    A roadmap made by adding an obstacle to one with a table (a replan after an obstacle
    message) inherits every edge the base tested, so its graph is known but for the new
    obstacle's nodes: their pairs are tested once (by the first search, with its legs),
    and each search is an A* from the start's legs to the goal's that walks the base's
    edges between unchanged nodes, those the new obstacle blocks left out (the roadmap
    tested them again: see Roadmap.with_added), and the fresh nodes' own: the same graph
    as :class:`NodeTable` would search, none of it copied (see
    :func:`~cfs_planner.core.search.inherited_graph.inherited_astar`). Given the node
    ``pairs`` to search (a small roadmap's every tangent pair) it runs one Dijkstra over
    them instead.
    """

    def __init__(self, rm, pairs=None):
        """
        Take the node ``pairs`` ``(i, j)`` (tangent at both ends), or the inherited ones.

        The pairs not known yet are tested by the first search, with its legs.
        """
        self.rm = rm
        self.base = None
        if pairs is None:
            self.base = rm.inherited.graph
            pairs = fresh_pairs(rm)
        self.pending = pairs
        self._setup = threading.Lock()   # the first search makes the graph; others wait

    def _graph(self, i, j, length):
        """Store the edges ``i[k]`` - ``j[k]`` of ``length[k]``, both ways."""
        n = len(self.rm.nodes)
        if self.base is not None:
            # The fresh nodes' edges, by node, and the maps to and from the base's nodes.
            self.extra = {}
            for a, b, w in zip(i.tolist(), j.tolist(), length.tolist()):
                self.extra.setdefault(a, []).append((b, w))
                self.extra.setdefault(b, []).append((a, w))
            self.new_of = self.rm.inherited.new_of.tolist()
            self.base_of = self.rm.inherited.base_of.tolist()
            return
        if n <= SMALL_GRAPH_NODES:
            # Each node's (neighbour, length) pairs, for the search in Python: those where
            # it is ``i`` first, then those where it is ``j``, each in the order given (the
            # compressed rows' order below).
            self.rows = [[] for _ in range(n)]
            edges = list(zip(i.tolist(), j.tolist(), length.tolist()))
            for a, b, w in edges:
                self.rows[a].append((b, w))
            for a, b, w in edges:
                self.rows[b].append((a, w))
            return
        # Both ways, as scipy's directed Dijkstra reads them (its undirected mode pays for
        # the symmetric copy on every call), in compressed rows made here (scipy's own
        # conversion costs more than the rest of the set-up).
        rows, cols = np.concatenate((i, j)), np.concatenate((j, i))
        order = np.argsort(rows, kind='stable')
        self.indices = cols[order].astype(np.int32)
        self.data = np.concatenate((length, length))[order]
        self.indptr = np.zeros(n + 1, dtype=np.int32)
        np.cumsum(np.bincount(rows, minlength=n), out=self.indptr[1:])
        self.rows = None

    def search(self, sources, targets, direct):
        """Return ``(path, cost)`` as :meth:`NodeTable.search` does, or None."""
        rm = self.rm
        nodes = rm.nodes
        n = len(nodes)
        with self._setup:
            pairs, self.pending = self.pending, None
            src_legs, tgt_legs = _all_legs(rm, sources, targets, direct, pairs)
            if pairs is not None:
                self._graph(*_tested(rm, *pairs))      # known now
        start_at, start_end = _best_legs(sources, src_legs, n)
        goal_at, goal_end = _best_legs(targets, tgt_legs, n)
        a = np.flatnonzero(np.isfinite(start_at))
        best_cost, way = math.inf, None
        if a.size and np.isfinite(goal_at).any():
            # Node n is the start, joined to the nodes of its legs (plus the ends' costs).
            first = np.maximum(start_at[a], _tiny(nodes))
            if self.base is not None:
                best_cost, way = inherited_astar(rm, self.base, self.extra, self.new_of,
                                                 self.base_of, a.tolist(), first.tolist(),
                                                 goal_at, targets)
            else:
                best_cost, way = self._dijkstra(a, first, goal_at)
        found = _direct(sources, targets, best_cost, direct)
        if found is not None:
            return found
        if way is None:
            return None
        s, t = int(start_end[way[0]]), int(goal_end[way[-1]])
        chain = sources[s].chain + [nodes[k] for k in way] + targets[t].chain[::-1]
        return np.asarray(chain, dtype=float), best_cost

    def _dijkstra(self, a, first, goal_at):
        """Return the cost and node way of the best path over the pairs' graph, or inf, None."""
        n = len(goal_at)
        if self.rows is not None:
            distance, previous = _dijkstra(self.rows, a.tolist(), first.tolist(), n)
        else:
            graph = sp.csr_matrix(
                (np.concatenate((self.data, first)),
                 np.concatenate((self.indices, a.astype(np.int32))),
                 np.append(self.indptr, np.int32(self.indptr[-1] + a.size))),
                shape=(n + 1, n + 1))
            distance, previous = dijkstra(graph, directed=True, indices=n,
                                          return_predecessors=True)
        total = distance[:n] + goal_at
        b = int(np.argmin(total))
        if not math.isfinite(total[b]):
            return math.inf, None
        way = [b]
        while previous[way[-1]] != n:
            way.append(int(previous[way[-1]]))
        return float(total[b]), way[::-1]


def _dijkstra(rows, first, first_length, n):
    """
    Return the distances (n,) from a start joined to nodes ``first`` and each one's parent.

    Dijkstra over ``rows`` (each node's (neighbour, length) pairs), the start being node
    ``n``: as scipy's, each distance the sum along the way in the same order, for a graph
    too small to pay for scipy's set-up (the sparse matrix, its checks).
    """
    distance = [math.inf] * n
    previous = [-1] * n
    heap = []
    for v, d in zip(first, first_length):
        if d < distance[v]:
            distance[v], previous[v] = d, n
            heap.append((d, v))
    heapq.heapify(heap)
    done = [False] * n
    while heap:
        d, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        for v, w in rows[u]:
            dv = d + w
            if dv < distance[v]:
                distance[v], previous[v] = dv, u
                heapq.heappush(heap, (dv, v))
    return np.asarray(distance), previous


def _best_legs(ends, legs, n):
    """Return per node the cheapest way from any of ``ends`` by a clear leg, and which end."""
    cost = np.full(n, np.inf)
    which = np.zeros(n, dtype=np.int64)
    for k, (end, (at, length)) in enumerate(zip(ends, legs)):
        length = length + end.cost
        better = length < cost[at]
        cost[at[better]] = length[better]
        which[at[better]] = k
    return cost, which


def _direct(sources, targets, best_cost, direct):
    """
    Return the shortest clear straight line between two ends cheaper than ``best_cost``.

    The line between the first of each (the start and the goal themselves) is not tested:
    the caller found it blocked (:func:`~cfs_planner.core.search.astar.astar`, or
    :meth:`NodeTable.search` with the legs). ``direct``
    is the search's :class:`~cfs_planner.core.search.endpoints.DirectLines`.
    """
    lines = sorted((src.cost + tgt.cost + float(np.hypot(*(src.point - tgt.point))), s, t)
                   for s, src in enumerate(sources) for t, tgt in enumerate(targets) if s or t)
    for cost, s, t in lines:
        if cost >= best_cost:
            break
        if direct.clear(s, t):
            chain = sources[s].chain + targets[t].chain[::-1]
            return np.asarray(chain, dtype=float), cost
    return None


def _all_legs(rm, sources, targets, direct, pairs=None):
    """
    Return each end's nodes reached by a clear leg tangent at the node, and the lengths.

    For the sources, then the targets. The legs not known yet are tested together
    (:func:`~cfs_planner.core.search.endpoints.batch_legs`, with the straight lines between
    ends in the search free space, and the node ``pairs`` not known yet); an end whose legs
    are remembered (the goal's: a replan keeps it) keeps its answer in the roadmap too.
    """
    ends_ = list(sources) + list(targets)
    found = [None if e.legs.memo_key is None else rm.reach_memo.get(e.legs.memo_key)
             for e in ends_]
    todo = [k for k, f in enumerate(found) if f is None]
    nodes = rm.nodes
    cands = tangents(rm, [ends_[k] for k in todo])
    batch_legs(rm, [ends_[k] for k in todo], cands, direct, pairs=pairs)
    for k, cand in zip(todo, cands):
        end = ends_[k]
        free = end.legs.free_among(cand)
        found[k] = free, np.hypot(nodes[free, 0] - end.point[0], nodes[free, 1] - end.point[1])
        key = end.legs.memo_key
        if key is not None:
            with rm.lock:
                rm.reach_memo[key] = found[k]
                while len(rm.reach_memo) > 8:
                    rm.reach_memo.pop(next(iter(rm.reach_memo)))
    return found[:len(sources)], found[len(sources):]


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
