"""
Shortest paths over the visibility graph: A* inside a growing ellipse around start and goal.

:func:`shortest_polyline` is the search's entry point: the exact optimum of the visibility
graph of the free space with obstacles grown by the radius plus a margin.
"""
import heapq
import math
from typing import Optional

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.search.all_pairs import exact_first, searched_whole, table_for
from cfs_planner.core.search.endpoints import DirectLines, ends
from cfs_planner.core.search.margins import MIN_SEARCH_MARGIN, search_margin, ZERO_WIDTH_FACTOR
from cfs_planner.core.search.roadmap import Roadmap, roadmap_for
from cfs_planner.core.search.tangency import PairTest, tangent_at
import numpy as np

# The bounded search: first ellipse bound, straight distance * (1 + slack); growth factor of
# the slack after a failed bound; a bound whose ellipse holds this share of the nodes
# searches them all. The first slack is ELLIPSE_SLACK_WIDE when that ellipse holds at most
# ELLIPSE_WIDE_NODES nodes, else ELLIPSE_SLACK: A* expands the same nodes in a wider
# ellipse, and a failed round costs a whole search (2 % failed on most detours round a box
# dropped on a map), but where nodes are many each expansion's candidates cost in proportion
# to the ellipse (the 3000-obstacle field took 0.9 s at 10 %, 0.54 s at 2 %).
ELLIPSE_SLACK = 0.02
ELLIPSE_SLACK_WIDE = 0.1
ELLIPSE_WIDE_NODES = 1500
ELLIPSE_GROWTH = 4.0
ELLIPSE_FULL = 0.6
# Graphs this small are searched whole at once: a search over a few hundred nodes costs
# little more than one over a few, and a failed bounded round costs a whole search.
ELLIPSE_MIN_NODES = 400

# An expanded node's edges whose f = g + h lies above a bound a little past the cost the
# search has reached wait until it gets there (most lines from a node in a field of
# obstacles lead away from the goal and are never needed): the bound starts DEFER_STEP
# times the first cost above that cost, and the step grows by DEFER_GROWTH each time the
# search passes the bound.
DEFER_STEP = 0.002
DEFER_GROWTH = 2.0
# Fewer edges than this are tested at once: a later batch of its own would cost more.
DEFER_LINES = 64
# A graph of at least this many nodes, once an ellipse holds as many, is searched whole in
# the order of the nodes' ellipse sums, each expanded node's tangents tested only among
# those an edge of f within the bound can reach (see _search): a failed round had cost a
# whole search (a wall across 3000 obstacles: two failed rounds, then a full search that
# tested every node's tangents over all 26,000). REACH_NOISE: the relative margin on the
# bound for the rounding of the ellipse sums.
NARROW_NODES = 2000
REACH_NOISE = 1e-9

# Kinds of heap entries.
_REGULAR, _FROM_START, _TO_GOAL, _DIRECT = 0, 1, 2, 3


def shortest_polyline(scene, config=None, checker: Optional[CollisionChecker] = None,
                      margin: Optional[float] = None, max_excess: Optional[float] = None):
    """
    Return the shortest start -> goal polyline around the inflated obstacles, or None.

    Obstacles are grown by ``robot_radius + margin`` (``margin`` defaults to
    :func:`search_margin` of ``config``) with circumscribing polygonal arcs (at most
    ``max_excess`` too large, default ``margin``), the bounds shrunk by the same amount.
    The result is the exact optimum of the visibility graph of that free space: with
    ``margin=0`` and a point robot it is the true shortest path (``margin`` is raised to
    a few float tolerances, so zero-width passages, which the exact collision rule would
    allow along an obstacle that touches the bounds, are not used). Returns a (K, 2) array
    from start to goal, or None when no path exists. A start or goal that is free for the
    robot but closer than the margin to an obstacle is connected with legs that are
    checked exactly (``checker``) instead.
    """
    if margin is None:
        margin = search_margin(config)
    b = scene.bounds
    # A few float tolerances at least: zero-width passages (along an obstacle touching the
    # bounds, between touching obstacles) are closed rather than half open.
    floor = ZERO_WIDTH_FACTOR * 1e-9 * max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
    margin = max(float(margin), floor)
    if max_excess is None:
        max_excess = max(margin, MIN_SEARCH_MARGIN)
    r = float(scene.robot_radius)
    start = np.asarray(scene.start, dtype=float)
    goal = np.asarray(scene.goal, dtype=float)
    if checker is None:
        checker = CollisionChecker(scene)
    if not (checker.point_is_free(start) and checker.point_is_free(goal)):
        return None
    if start.tolist() == goal.tolist():     # (finite: checked just above)
        return np.vstack([start, goal])
    rm = roadmap_for(scene, r + margin, max_excess)
    return astar(rm, start, goal, checker, margin)


class View:
    """
    The graph nodes a bounded search may use (global indices and their local copies).

    Contiguous copies of the node coordinates and unit neighbour directions, so the
    tangent test of every expansion runs over the subset only. Given ``reach`` (each
    node's |start v| + |v goal|, ascending along ``index``), the search tests each
    expanded node's tangents in slices of that order (:meth:`extents`, :meth:`between`),
    as far as its bound needs them.
    """

    def __init__(self, rm: Roadmap, index: np.ndarray, reach: Optional[np.ndarray] = None):
        self.index = index
        self.directions = rm.directions.subset(index)
        self.reach = reach
        self.position = np.full(len(rm.nodes), -1, dtype=np.int64)
        self.position[index] = np.arange(len(index))
        self.member = np.zeros(len(rm.nodes), dtype=bool)
        self.member[index] = True
        self.pairs = PairTest(len(index))
        if reach is not None:
            self.reach_of = np.full(len(rm.nodes), np.inf)
            self.reach_of[index] = reach

    def extents(self, bounds) -> np.ndarray:
        """Return how many first nodes have a reach <= each of ``bounds`` (float noise over)."""
        return np.searchsorted(self.reach, np.asarray(bounds) + REACH_NOISE * self.reach[-1],
                               side='right')

    def between(self, u: int, start: int, stop: int, rm: Roadmap) -> np.ndarray:
        """Return the nodes at positions ``start:stop`` whose line to ``u`` is tangent at both."""
        part = self.directions.subset(slice(start, stop))
        own = int(self.position[u]) - start
        found = part.compatible(rm.directions.node(u), own if 0 <= own < stop - start else None)
        return self.index[start:stop][found]


def astar(rm: Roadmap, start, goal, checker, margin):
    """
    Search the visibility graph with A*, over nodes in a growing ellipse around start/goal.

    A node v on a path of cost c satisfies |start v| + |v goal| <= c, so a search over
    the nodes in the ellipse of bound ``ub`` that finds a path of cost <= ``ub`` has found
    the optimum of the whole graph. The bound starts just above the straight distance
    (in open fields the shortest path is barely longer, and the ellipse holds a small
    share of the nodes) and grows by ``ELLIPSE_GROWTH`` (or to the cost of the path
    found, which then suffices) until the search succeeds or the ellipse holds every
    node. A large graph (``NARROW_NODES``) is searched whole instead, once the ellipse
    holds that many nodes or a round has failed, its tangent tests narrowed to the
    bound the search has reached. See :func:`_search` for the search itself.
    """
    nodes = rm.nodes
    # A search through the table or the whole graph checks the legs to the exit points
    # with its other exact lines (exact_first), else they are checked here.
    whole = searched_whole(rm)
    sources = ends(rm, start, checker, margin, memo=False, defer=whole)
    targets = ends(rm, goal, checker, margin, memo=True, defer=whole)
    lines = DirectLines(sources, targets, checker)
    if whole and not exact_first(rm, sources, targets, lines):
        # A leg to a nearest exit point is blocked: the exit points the full way.
        sources = ends(rm, start, checker, margin, memo=False)
        targets = ends(rm, goal, checker, margin, memo=True)
        lines = DirectLines(sources, targets, checker)
        exact_first(rm, sources, targets, lines)
    inside = sources[0].legs.inside and targets[0].legs.inside
    # A search through the table or the whole graph tests the straight line in its one call
    # with the legs when both ends are inside, after the parts are compared (a clear line
    # lies in one part: the same answer either way); else the line is tested first.
    if not (inside and whole) and lines.clear(0, 0):
        return np.vstack([start, goal])
    if inside:
        # Both in the search free space (so no exit points): a path needs them in one part.
        if not rm.same_part(start, goal):
            return None
    table = table_for(rm)
    # (Known by now unless a whole search was foreseen and table_for gave none.)
    if table is None and lines.clear(0, 0):
        return np.vstack([start, goal])
    if table is not None:
        # A small roadmap searched before: every node pair's shortest way is known.
        found = table.search(sources, targets, lines)
        return None if found is None else found[0]
    if len(nodes) <= ELLIPSE_MIN_NODES:
        found = _search(rm, sources, targets, goal, lines, None)
        return None if found is None else found[0]
    direct = float(np.hypot(*(goal - start)))
    ellipse = np.hypot(nodes[:, 0] - start[0], nodes[:, 1] - start[1]) \
        + np.hypot(nodes[:, 0] - goal[0], nodes[:, 1] - goal[1])
    wide = np.count_nonzero(ellipse <= direct * (1.0 + ELLIPSE_SLACK_WIDE))
    slack = (ELLIPSE_SLACK_WIDE if wide <= ELLIPSE_WIDE_NODES else ELLIPSE_SLACK) \
        * max(direct, 1e-9)
    first = slack
    while True:
        ub = direct + slack
        inside = ellipse <= ub
        if len(nodes) >= NARROW_NODES and (
                slack > first or np.count_nonzero(inside) >= NARROW_NODES):
            # Every node, in the order of reach: it cannot fail, and its tangent tests
            # reach no further than a round's that succeeds.
            index = np.argsort(ellipse, kind='stable')
            found = _search(rm, sources, targets, goal, lines,
                            View(rm, index, ellipse[index]))
            return None if found is None else found[0]
        if np.count_nonzero(inside) >= ELLIPSE_FULL * len(nodes):
            found = _search(rm, sources, targets, goal, lines, None)
            return None if found is None else found[0]
        index = np.flatnonzero(inside)
        if len(index) >= NARROW_NODES:
            index = index[np.argsort(ellipse[index], kind='stable')]
            view = View(rm, index, ellipse[index])
        else:
            view = View(rm, index)
        found = _search(rm, sources, targets, goal, lines, view)
        if found is not None and found[1] <= ub:
            return found[0]
        slack *= ELLIPSE_GROWTH
        if found is not None:
            # Every node of the path found lies in the ellipse of its cost.
            slack = min(slack, found[1] - direct)


def _search(rm: Roadmap, sources, targets, goal, direct, view: Optional[View]):
    """
    Run A* over the graph nodes (those of ``view`` only, when given), edges checked lazily.

    Edges between nodes are checked in one vectorised call per expanded node (only those
    that are tangent at both ends, turn towards the obstacle at the expanded node and
    improve the best known cost) and remembered in the roadmap; those whose f lies far
    above the cost reached wait until the search gets there (see DEFER_STEP), and in a
    view sorted by reach the tangent tests wait likewise for the nodes no edge within
    that cost can reach (NARROW_NODES). Legs from the start and to the goal are checked
    in small batches, only when the search reaches them in cost order (see
    :class:`Legs`). A start or goal
    inside the search margin of an obstacle is joined both directly (exact legs) and
    through its exit point (see :func:`exit_point`): the search has several sources and
    targets and returns the shortest way through any of them (the straight lines between
    them tested by ``direct``, their :class:`DirectLines`). Returns ``(path, cost)``
    or None.
    """
    nodes, rel_a, rel_b = rm.nodes, rm.rel_a, rm.rel_b
    n = len(nodes)

    def chain_of(s, t, mid):
        pts = sources[s].chain + mid + targets[t].chain[::-1]
        return np.asarray(pts, dtype=float)

    heap = []
    for s, src in enumerate(sources):
        for t, tgt in enumerate(targets):
            if s or t:
                cost = src.cost + tgt.cost + float(np.hypot(*(src.point - tgt.point)))
                heap.append((cost, -1, _DIRECT, cost, s, t))
    h = np.hypot(nodes[:, 0] - goal[0], nodes[:, 1] - goal[1])
    to_goal = [tangent_at(rel_a, rel_b, tgt.point - nodes, rm.size_a, rm.size_b)
               for tgt in targets]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    origin = np.zeros(n, dtype=np.int64)
    closed = np.zeros(n, dtype=bool)
    for s, src in enumerate(sources):
        ok = tangent_at(rel_a, rel_b, src.point - nodes, rm.size_a, rm.size_b)
        if view is not None:
            ok &= view.member
        cand = np.flatnonzero(ok)
        d0 = src.cost + np.hypot(nodes[cand, 0] - src.point[0], nodes[cand, 1] - src.point[1])
        heap.extend((float(d + h[k]), int(k), _FROM_START, float(d), s, 0)
                    for k, d in zip(cand, d0))
        src.legs.order = cand[np.argsort(d0 + h[cand], kind='stable')]
        src.legs.cursor = 0
    heapq.heapify(heap)
    vis = rm.vis
    dense = vis.dense   # read directly: the hot loop's one look-up per expansion
    with rm.lock:
        vis.settle()   # what earlier searches found, readable by this one
    xs, ys, hs = rm.directions.x.tolist(), rm.directions.y.tolist(), h.tolist()
    rax, ray = rel_a[:, 0].tolist(), rel_a[:, 1].tolist()
    rbx, rby = rel_b[:, 0].tolist(), rel_b[:, 1].tolist()
    tgt_xy = [(float(tgt.point[0]), float(tgt.point[1])) for tgt in targets]

    def relax(u, idx, newg):
        """Test the edges u -> idx that improve g, and take the visible ones."""
        fresh = ~closed[idx]
        idx, newg = idx[fresh], newg[fresh]
        better = newg < g[idx]
        idx, newg = idx[better], newg[better]
        if idx.size == 0:
            return
        with rm.lock:
            known = dense[u, idx] if dense is not None else vis.row(u, idx)
            unknown = known == 0
            far = idx[unknown]
            if far.size:
                marks = np.where(rm.node_edges_visible(u, far), 1, 2)
                known[unknown] = marks
                rm.record_edges(np.full(far.size, u), far, marks)
        visible = known == 1
        idx, newg = idx[visible], newg[visible]
        g[idx] = newg
        parent[idx] = u
        origin[idx] = origin[u]
        for k, gk in zip(idx.tolist(), newg.tolist()):
            heapq.heappush(heap, (gk + hs[k], k, _REGULAR, gk, 0, 0))

    def take(u, gu, ix, iy, side, idx):
        """Relax node u's tangent candidates ``idx`` of f <= bound; return the rest, or None."""
        dx = rm.directions.x[idx] - xs[u]
        dy = rm.directions.y[idx] - ys[u]
        keep = (ix * dy - iy * dx) * side >= 0
        idx, dx, dy = idx[keep], dx[keep], dy[keep]
        if idx.size == 0:
            return None
        newg = gu + np.hypot(dx, dy)
        later = None
        if idx.size >= least:
            fk = newg + h[idx]
            over = fk > bound
            if np.count_nonzero(over) >= least:
                later = idx[over], newg[over], fk[over]
                now = ~over
                idx, newg = idx[now], newg[now]
        relax(u, idx, newg)
        return later

    def keep_later(rec, later):
        """Add the edges ``take`` left (or None) to record ``rec``."""
        if later is not None:
            rec[1], rec[2], rec[3] = (np.concatenate([a, b]) for a, b in zip(rec[1:4], later))
            rec[4] = float(rec[3].min())

    # Edges whose f (cost so far + h at the far end) lies above ``bound`` wait in their
    # node's record (in expansion order) and are taken, in that order, just before the
    # search pops a cost above the bound: every relaxation of f <= the cost popped has
    # then been made, so it pops what a plain A* pops (the parent taken between two ways
    # of exactly equal cost aside), the same path at the same cost. In a view sorted by
    # reach, an edge u -> v has f >= reach(v) + excess(u) (excess = f(u) - reach(u), by
    # |u v| >= |start v| - |start u|), so each node's tangents are tested only as far
    # as that can lie within the bound, the next slice each time the bound is raised.
    records = []   # [u, idx, newg, f, least f, positions tested, gu, ix, iy, side, excess]
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    step = DEFER_STEP * max(heap[0][0] if heap else 0.0, 1e-9)
    bound = (heap[0][0] if heap else 0.0) + step
    narrowed = view is not None and view.reach is not None
    # A large view's batches are tested in hundreds of lines: any edge deferred pays.
    least = 1 if narrowed else DEFER_LINES
    size = len(view.index) if narrowed else 0
    while heap or records:
        if not heap or heap[0][0] > bound:
            if heap:
                low = heap[0][0]
            else:
                # Nothing queued: the least f any record can still give.
                low = min(r[4] if r[5] >= size else min(r[4], r[10] + view.reach[r[5]])
                          for r in records)
            bound = max(bound, low) + step
            step *= DEFER_GROWTH
            if narrowed:
                reach = view.extents(bound - np.array([r[10] for r in records]))
            kept = []
            for i, r in enumerate(records):
                if r[4] <= bound:
                    now = r[3] <= bound
                    relax(r[0], r[1][now], r[2][now])
                    rest = ~now
                    r[1], r[2], r[3] = r[1][rest], r[2][rest], r[3][rest]
                    r[4] = float(r[3].min()) if r[3].size else math.inf
                if narrowed and reach[i] > r[5]:
                    first, r[5] = r[5], int(reach[i])
                    keep_later(r, take(r[0], r[6], r[7], r[8], r[9],
                                       view.between(r[0], first, r[5], rm)))
                if r[3].size or r[5] < size:
                    kept.append(r)
            records = kept
            continue
        f, u, kind, gu, s, t = heapq.heappop(heap)
        if kind == _DIRECT:
            if direct.clear(s, t):
                return chain_of(s, t, []), f
            continue
        if kind == _TO_GOAL:
            if targets[t].legs.free(u):
                mid = []
                while u >= 0:
                    mid.append(nodes[u])
                    u = parent[u]
                return chain_of(s, t, mid[::-1]), f
            continue
        if closed[u] or gu > g[u]:
            continue
        if kind == _FROM_START:
            if not sources[s].legs.free(u):
                continue
            g[u], parent[u], origin[u] = gu, -2, s
        closed[u] = True
        # Scalars as Python floats: numpy on 2-vectors costs more than the arithmetic.
        hx, hy = xs[u], ys[u]
        if parent[u] == -2:
            p = sources[origin[u]].point
            ix, iy = hx - float(p[0]), hy - float(p[1])
        else:
            ix, iy = hx - xs[parent[u]], hy - ys[parent[u]]
        side = ix * (ray[u] + rby[u]) - iy * (rax[u] + rbx[u])
        for t, tgt in enumerate(targets):
            if to_goal[t][u]:
                tx, ty = tgt_xy[t][0] - hx, tgt_xy[t][1] - hy
                if (ix * ty - iy * tx) * side >= 0:
                    gt = gu + math.hypot(tx, ty)
                    heapq.heappush(heap, (gt + tgt.cost, u, _TO_GOAL, gu, origin[u], t))
        if narrowed:
            cand = rm.remembered_candidates(u)
            excess = f - view.reach_of[u]
            if cand is not None:
                cand, tested = cand[view.member[cand]], size
            else:
                tested = int(view.extents(bound - excess))
                cand = view.between(u, 0, tested, rm)
        else:
            cand = rm.tangent_candidates(u, view)
        later = take(u, gu, ix, iy, side, cand)
        if later is not None or (narrowed and tested < size):
            rec = [u, none_i, none_f, none_f, math.inf, tested if narrowed else 0,
                   gu, ix, iy, side, excess if narrowed else 0.0]
            keep_later(rec, later)
            records.append(rec)
    return None
