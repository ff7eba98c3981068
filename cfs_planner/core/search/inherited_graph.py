"""
The replan's search over the graph a roadmap inherits from a tabled base (Roadmap.with_added).

A box dropped on a map changes a few nodes of the map's roadmap: its graph is the base's
edges between the unchanged nodes, less those the box blocks, plus the fresh nodes' own
(:func:`fresh_pairs`). :func:`inherited_astar` searches it where it goes: the base's edge
lists (:class:`TableGraph`, made once per base) read in place, an A* by the straight
distance to the goal (a consistent heuristic: the first cost it settles at the goal is the
optimum), which on a small map's replan settles a few dozen of some 300 nodes. (The base's
shortest distances are no lower bound here: the graph keeps only the lines tangent at both
ends, so a base node's way out into the open can be longer in it than a new way past a
corner of the box.)
"""
import heapq
import math

import numpy as np


class TableGraph:
    """
    A tabled roadmap's graph as each node's (neighbour, length) lists, made on first use.

    For the searches of the roadmaps built from it (graph_search.GraphSearch): their edges
    between unchanged nodes are these, read where the search goes, not copied.
    """

    def __init__(self, n: int, i, j, length):
        self._edges = (n, i, j, length)
        self._rows = None

    @property
    def rows(self) -> list:
        """Return each node's (neighbour, length) pairs (both ways round)."""
        if self._rows is None:
            n, i, j, length = self._edges
            rows = [[] for _ in range(n)]
            for a, b, w in zip(i.tolist(), j.tolist(), length.tolist()):
                rows[a].append((b, w))
                rows[b].append((a, w))
            self._rows = rows
        return self._rows


def fresh_pairs(rm):
    """Return ``(i, j)`` (i < j) of the tangent pairs of a built roadmap with a fresh node."""
    inh = rm.inherited
    rows, _ = inh.blocks()     # the columns are the rows transposed
    r, x = np.nonzero(rows)
    f = inh.fresh[r]
    # Pairs of two fresh nodes come twice (once from each); kept-kept pairs never here.
    a, b = np.minimum(f, x), np.maximum(f, x)
    key = np.unique(a * len(rm.nodes) + b)
    return key // len(rm.nodes), key % len(rm.nodes)


def inherited_astar(rm, graph: TableGraph, extra: dict, new_of: list, base_of: list,
                    first: list, first_length: list, goal_at: np.ndarray, targets):
    """
    Return the cost and node way of the best path over a replan's graph, or inf, None.

    The graph: ``graph``'s edges (the base's, by base node) between the nodes ``base_of``
    maps to the base (``new_of`` the other way, -1 for none) that the roadmap ``rm`` holds
    visible, and ``extra`` (node -> (neighbour, length) pairs: the fresh nodes' edges).
    A* from a start joined to nodes ``first`` (legs of ``first_length``) to the goal legs
    ``goal_at`` (inf where none), ``targets`` the goal's ends (their points and costs). A
    path's cost is the sum along it in the order Dijkstra adds it, so the optimum is the
    same number.
    """
    nodes = rm.nodes
    n = len(nodes)
    h = None
    for end in targets:
        d = np.hypot(nodes[:, 0] - end.point[0], nodes[:, 1] - end.point[1]) + end.cost
        h = d if h is None else np.minimum(h, d)
    h, goal = h.tolist(), goal_at.tolist()
    rows = graph.rows
    # The roadmap's answers, read in place as ints (numpy scalars cost a microsecond).
    known = memoryview(rm.vis.dense.reshape(-1))
    push, pop = heapq.heappush, heapq.heappop
    distance, previous = [math.inf] * n, [-1] * n
    heap = []
    for v, d in zip(first, first_length):
        if d < distance[v]:
            distance[v], previous[v] = d, n
            heap.append((d + h[v], d, v))
    heapq.heapify(heap)
    best, end = math.inf, -1
    while heap:
        f, d, u = pop(heap)
        if f >= best:
            break       # no way through an open node costs less than the best found
        if d > distance[u]:
            continue
        if d + goal[u] < best:
            best, end = d + goal[u], u
        b = base_of[u]
        if b >= 0:
            # The base's edges between unchanged nodes, those still visible (the
            # roadmap holds each one's answer: see Roadmap.with_added).
            row = u * n
            for c, w in rows[b]:
                v = new_of[c]
                if v < 0:
                    continue
                seen = known[row + v]
                if seen != 1 and (seen == 2 or not _clear(rm, u, v)):
                    continue
                dv = d + w
                if dv < distance[v]:
                    distance[v], previous[v] = dv, u
                    push(heap, (dv + h[v], dv, v))
        for v, w in extra.get(u, ()):
            dv = d + w
            if dv < distance[v]:
                distance[v], previous[v] = dv, u
                push(heap, (dv + h[v], dv, v))
    if end < 0:
        return math.inf, None
    way = [end]
    while previous[way[-1]] != n:
        way.append(previous[way[-1]])
    return best, way[::-1]


def _clear(rm, u: int, v: int) -> bool:
    """Test (and store) an inherited edge the roadmap holds no answer for."""
    ok = bool(rm.node_pairs_visible(np.array([u]), np.array([v]))[0])
    with rm.lock:
        rm.record_edges([u], [v], [1 if ok else 2])
    return ok
