"""
One search over a roadmap's known graph: the legs of start and goal, then a Dijkstra or an A*.

:class:`GraphSearch` serves a roadmap whose graph is known before its table is due
(:func:`~cfs_planner.core.search.all_pairs.table_for`): a small roadmap's every tangent pair,
tested once with the first search's legs, searched by one Dijkstra (in Python on a few dozen
nodes, scipy's in C beyond); or a roadmap built from a tabled one by adding an obstacle,
searched by an A* over the base's edge lists and the fresh nodes' own
(:mod:`cfs_planner.core.search.inherited_graph`). The helpers here (the tested edges, the
cheapest legs per node, the straight lines between the ends) serve the table's search too.
"""
import heapq
import math
import threading

from cfs_planner.core.search.endpoints import batch_legs
from cfs_planner.core.search.inherited_graph import fresh_pairs, inherited_astar
from cfs_planner.core.search.table_legs import tangents
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

# Graphs of at most this many nodes are searched by a Dijkstra in Python (scipy's set-up
# costs more than the search there).
SMALL_GRAPH_NODES = 64


def tested_edges(rm, i, j):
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
    return i, j, np.maximum(length, least_weight(nodes))


def least_weight(nodes) -> float:
    """Return the least weight of an edge (scipy reads a zero weight as no edge)."""
    return 1e-12 * max(float(nodes.max() - nodes.min()) if len(nodes) else 0.0, 1.0)


class GraphSearch:
    """
    One search per query over a roadmap's whole graph, for a roadmap built from a tabled one.

    A roadmap made by adding an obstacle to one with a table (a replan after an obstacle
    message) inherits every edge the base tested, so its graph is known but for the new
    obstacle's nodes: their pairs are tested once (by the first search, with its legs),
    and each search is an A* from the start's legs to the goal's that walks the base's
    edges between unchanged nodes, those the new obstacle blocks left out (the roadmap
    tested them again: see Roadmap.with_added), and the fresh nodes' own: the same graph
    as :class:`~cfs_planner.core.search.all_pairs.NodeTable` would search, none of it copied (see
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
        """Return ``(path, cost)`` as ``all_pairs.NodeTable.search`` does, or None."""
        rm = self.rm
        nodes = rm.nodes
        n = len(nodes)
        with self._setup:
            pairs, self.pending = self.pending, None
            src_legs, tgt_legs = _all_legs(rm, sources, targets, direct, pairs)
            if pairs is not None:
                self._graph(*tested_edges(rm, *pairs))      # known now
        if direct.clear(0, 0):      # tested with the legs (astar leaves it to this search)
            return straight(sources[0], targets[0])
        start_at, start_end = _best_legs(sources, src_legs, n)
        goal_at, goal_end = _best_legs(targets, tgt_legs, n)
        a = np.isfinite(start_at).nonzero()[0]
        best_cost, way = math.inf, None
        if a.size and np.isfinite(goal_at).any():
            # Node n is the start, joined to the nodes of its legs (plus the ends' costs).
            first = np.maximum(start_at[a], least_weight(nodes))
            if self.base is not None:
                best_cost, way = inherited_astar(rm, self.base, self.extra, self.new_of,
                                                 self.base_of, a.tolist(), first.tolist(),
                                                 goal_at, targets)
            else:
                best_cost, way = self._dijkstra(a, first, goal_at)
        found = shortest_direct(sources, targets, best_cost, direct)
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


def straight(src, tgt):
    """Return ``(path, cost)`` of the straight line between two ends (the start and goal)."""
    return np.vstack([src.point, tgt.point]), float(np.hypot(*(tgt.point - src.point)))


def shortest_direct(sources, targets, best_cost, direct):
    """
    Return the shortest clear straight line between two ends cheaper than ``best_cost``.

    The line between the first of each (the start and the goal themselves) is not tested:
    the caller found it blocked (:func:`~cfs_planner.core.search.astar.astar`, or
    ``all_pairs.NodeTable.search`` and :meth:`GraphSearch.search` with the legs). ``direct``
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
