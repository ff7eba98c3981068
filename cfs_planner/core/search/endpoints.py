"""
Joining the start and the goal to the visibility graph.

A start or goal inside the search free space is joined by legs tested against it; one
closer than the search margin to an obstacle (the normal case of a replan from a pose on
the previous plan) is joined by legs checked exactly, and also through its exit point into
the search free space, whichever gives the shorter path.
"""
import math

from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.search.roadmap import Roadmap
import numpy as np
import shapely

# Rays cast from a start or goal inside the search margin to find its way into free space.
EXIT_RAYS = 32


class Legs:
    """
    Legs between one point (the start or the goal) and the graph nodes.

    A point inside the search free space has its legs tested against it; a point closer
    than the margin to an obstacle (but free for the robot) has them checked exactly
    against the original obstacles, keeping half its own clearance (so legs never come
    closer than the point itself is). Legs are checked in small batches in the order the
    search asks for them, and remembered (for the goal, across replans: see ``memo``).
    ``place`` is the point's ``(inside, extra)`` when the caller knows it already.
    """

    BATCH = 16

    def __init__(self, rm: Roadmap, point, checker: CollisionChecker, margin: float,
                 memo: bool = False, place=None):
        self.rm = rm
        self.point = point
        if place is None:
            place = _place(rm, point, checker, margin)
        self.inside, self.extra = place
        self.checker = checker
        n = len(rm.nodes)
        key = (float(point[0]), float(point[1]), self.extra)
        self.memo_key = key if memo else None   # for what is derived from the legs
        status = rm.leg_memo.get(key) if memo else None
        if status is None:
            status = np.zeros(n, dtype=np.int8)  # 0 unknown, 1 free, 2 blocked
            if memo:
                with rm.lock:
                    rm.leg_memo[key] = status
                    while len(rm.leg_memo) > 8:
                        rm.leg_memo.pop(next(iter(rm.leg_memo)))
        self.status = status
        self.order = np.zeros(0, dtype=np.int64)
        self.cursor = 0

    def segments(self, b) -> np.ndarray:
        """Tell for each end b[i] whether the leg point -> b[i] is free."""
        a = np.broadcast_to(self.point, (len(b), 2))
        if self.inside:
            return self.rm.segments_visible(a, b)
        return self.checker.segments_clear(a, b, self.extra)

    def free_among(self, nodes: np.ndarray) -> np.ndarray:
        """Return the nodes of ``nodes`` the point reaches by a clear leg (all checked now)."""
        unknown = nodes[self.status[nodes] == 0]
        if unknown.size:
            self.status[unknown] = np.where(self.segments(self.rm.nodes[unknown]), 1, 2)
        return nodes[self.status[nodes] == 1]

    def free(self, u: int) -> bool:
        """Tell whether the leg to node ``u`` is clear (checking a batch around it)."""
        st = self.status[u]
        if st:
            return st == 1
        batch = [u]
        order, k = self.order, self.cursor
        while k < len(order) and len(batch) < self.BATCH:
            v = order[k]
            k += 1
            if self.status[v] == 0 and v != u:
                batch.append(v)
        self.cursor = k
        batch = np.asarray(batch, dtype=np.int64)
        ok = self.segments(self.rm.nodes[batch])
        self.status[batch] = np.where(ok, 1, 2)
        return bool(ok[0])


def nearest_exit(rm: Roadmap, point):
    """Return the nearest point of the search free space when it is covered, else None."""
    if rm.empty:
        return None
    q = np.asarray(shapely.get_coordinates(shapely.shortest_line(
        shapely.Point(float(point[0]), float(point[1])), rm.free))[-1], dtype=float)
    return q if np.all(np.isfinite(q)) and rm.covers_point(q) else None


def exit_point(rm: Roadmap, point, checker: CollisionChecker, extra: float):
    """
    Return a point of the search free space that ``point`` reaches by a clear leg, or None.

    For a start or goal closer than the search margin to an obstacle (the normal case of a
    replan from a pose on the previous plan): no line from it is tangent to the inflated
    obstacle it sits in, so it is joined to the graph through this point instead. The
    nearest point of the search free space is tried first; when its leg is blocked (in a
    narrow wedge the nearest free point can lie behind the tip), the first free point
    along each of ``EXIT_RAYS`` rays, in growing radii, and the nearest one with a clear
    leg is taken. Legs are checked exactly, keeping ``extra`` beyond the radius.
    """
    if rm.free.is_empty:
        return None
    point = np.asarray(point, dtype=float)
    p = shapely.Point(float(point[0]), float(point[1]))
    q = np.asarray(shapely.get_coordinates(shapely.shortest_line(p, rm.free))[-1],
                   dtype=float)
    if not np.all(np.isfinite(q)):
        return None
    if rm.covers_point(q) and checker.segments_clear(point[None], q[None], extra)[0]:
        return q
    angles = np.arange(EXIT_RAYS) * (2.0 * math.pi / EXIT_RAYS)
    unit = np.c_[np.cos(angles), np.sin(angles)]
    x0, y0, x1, y1 = shapely.bounds(rm.free)
    size = max(x1 - x0, y1 - y0, abs(point[0] - x0), abs(point[0] - x1),
               abs(point[1] - y0), abs(point[1] - y1))
    reach = max(4.0 * float(np.hypot(*(q - point))), 4.0 * rm.inflation)
    while True:
        local = shapely.clip_by_rect(rm.free, point[0] - reach, point[1] - reach,
                                     point[0] + reach, point[1] + reach)
        rays = shapely.linestrings(np.stack(
            [np.broadcast_to(point, unit.shape), point + reach * unit], axis=1))
        cut = shapely.intersection(rays, local)
        hit = ~shapely.is_empty(cut)
        if hit.any():
            entry = shapely.get_coordinates(shapely.shortest_line(p, cut[hit])).reshape(
                -1, 2, 2)[:, 1]
            entry = entry[np.argsort(np.hypot(*(entry - point).T), kind='stable')]
            ok = checker.segments_clear(np.broadcast_to(point, entry.shape), entry, extra)
            for e in entry[ok]:
                if rm.covers_point(e):
                    return e
        if reach >= size:
            return None
        reach *= 4.0


class End:
    """
    One way to join the start or the goal to the graph: the point itself or its exit.

    ``point`` is where the legs to the graph nodes begin, ``chain`` the fixed points
    between it and the real start or goal (ordered from the real end), ``cost`` their
    length, ``legs`` the :class:`Legs` of ``point``.
    """

    def __init__(self, legs: 'Legs', chain, cost: float):
        self.legs = legs
        self.point = legs.point
        self.chain = chain
        self.cost = cost
        self.tangent = None   # the nodes whose line from ``point`` is tangent, when asked
        self.tangent_length = None   # the lengths of the legs to them
        self.unchecked = None   # (memo key, place, extra) while the leg to it waits (ends)


def _place(rm, point, checker, margin):
    """Return ``(inside, extra)`` of a point: in the search free space, and its legs' extra."""
    inside = rm.covers_point(point)
    extra = margin if inside else min(
        max(checker.clearance(point, 2.0 * margin), 0.0) / 2.0, margin)
    return inside, extra


# Remembered goals per roadmap (a replan keeps its goal: its place and exit point stay).
END_MEMO = 8


def ends(rm, point, checker, margin, memo, defer: bool = False):
    """
    Return the :class:`End` options of a start or goal (its exit point as well).

    With ``memo`` (the goal) the point's place and exit point are remembered in the roadmap,
    which belongs to one obstacle set and inflation, as are its legs (see :class:`Legs`).
    With ``defer`` the leg to the nearest exit point is not checked here: that End is
    marked ``unchecked`` for the caller to check with other lines (see
    :func:`batch_legs`) and to :func:`confirm`; when it is blocked, :func:`ends` again
    without ``defer`` finds the exit point the full way.
    """
    key = (float(point[0]), float(point[1]), float(margin))
    known = rm.end_memo.get(key) if memo else None
    unchecked = False
    if known is None:
        place = _place(rm, point, checker, margin)
        q = None
        if not place[0]:
            q = nearest_exit(rm, point) if defer else None
            unchecked = q is not None
            if q is None:
                q = exit_point(rm, point, checker, place[1])
        exit_place = None if q is None else _place(rm, q, checker, margin)
        known = (place, q, exit_place)
        if memo and not unchecked:
            _remember(rm, key, known)
    place, q, exit_place = known
    out = [End(Legs(rm, point, checker, margin, memo=memo, place=place), [point], 0.0)]
    if q is not None:
        out.append(End(Legs(rm, q, checker, margin, memo=memo, place=exit_place), [point, q],
                       float(np.hypot(*(q - point)))))
        if unchecked:
            out[1].unchecked = (key if memo else None, known, place[1])
    return out


def _remember(rm, key, known) -> None:
    """Remember a goal's place and exit point in its roadmap (the last END_MEMO)."""
    with rm.lock:
        rm.end_memo[key] = known
        while len(rm.end_memo) > END_MEMO:
            rm.end_memo.pop(next(iter(rm.end_memo)))


def confirm(rm, ends_, clear) -> bool:
    """
    Settle the ``unchecked`` exit legs of ``ends_`` (``clear``: their answers, in order).

    Returns False when one is blocked (the caller makes the ends again, without deferring);
    else the goal's exit point is remembered as :func:`ends` would have.
    """
    if not all(clear):
        return False
    for end in ends_:
        if end.unchecked is not None:
            key, known, _ = end.unchecked
            end.unchecked = None
            if key is not None:
                _remember(rm, key, known)
    return True


class DirectLines:
    """
    The straight lines between the start's and the goal's ends, checked when first asked.

    A line is tested as :func:`direct_clear` tests it; the first one asked takes with it
    every line not yet known that is tested the same way (in the search free space, or
    exactly with the same extra), in one vectorised call: a plan asks for most of them (the
    lines between the ends and their exit points are shorter than any way round), and a call
    per line cost more than the lines.
    """

    def __init__(self, sources, targets, checker):
        self.sources, self.targets, self.checker = sources, targets, checker
        self.known = {}

    def _kind(self, s: int, t: int):
        a, b = self.sources[s].legs, self.targets[t].legs
        return None if a.inside and b.inside else min(a.extra, b.extra)

    def clear(self, s: int, t: int) -> bool:
        """Tell whether the line from source ``s`` to target ``t`` is clear."""
        found = self.known.get((s, t))
        if found is not None:
            return found
        kind = self._kind(s, t)
        group = [(i, j) for i in range(len(self.sources)) for j in range(len(self.targets))
                 if (i, j) not in self.known and self._kind(i, j) == kind]
        a = np.array([self.sources[i].point for i, _ in group], dtype=float)
        b = np.array([self.targets[j].point for _, j in group], dtype=float)
        if kind is None:
            ok = self.sources[s].legs.rm.segments_visible(a, b)
        else:
            ok = self.checker.segments_clear(a, b, kind)
        self.known.update(zip(group, (bool(v) for v in ok)))
        return self.known[(s, t)]


def batch_legs(rm, ends_, candidates, direct: DirectLines, exact_only: bool = False,
               exits=(), pairs=None) -> list:
    """
    Test the unknown legs of several ends to their ``candidates`` (nodes) at once.

    One call for every line in the search free space (the legs of the ends inside it and
    the straight lines between such ends not yet known to ``direct``) and one exact call
    per extra for the legs of the others and the other straight lines, instead of a call
    per end and per line: their answers as :meth:`Legs.free_among` and
    :meth:`DirectLines.clear` get them (a leg of zero length is left to those). With
    ``exact_only`` the exact calls alone. ``exits``: Ends whose leg from the real start or
    goal is ``unchecked`` (see :func:`ends`), checked in the same exact calls; returns
    whether each is clear. ``pairs`` ``(i, j)``: node pairs whose lines not known yet go in
    the call in the search free space (stored in the roadmap; the test of
    Roadmap.node_pairs_visible).
    """
    nodes = rm.nodes
    inside, exact = [], {}      # (legs, nodes, their points), per kind
    for end, cand in zip(ends_, candidates):
        legs = end.legs
        if exact_only and legs.inside:
            continue
        todo = cand[legs.status[cand] == 0]
        if not todo.size:
            continue
        at = nodes[todo]
        if legs.inside:
            inside.append((legs, todo, at))   # legs of zero length: see below
            continue
        moved = (at[:, 0] != legs.point[0]) | (at[:, 1] != legs.point[1])
        if not moved.all():
            todo, at = todo[moved], at[moved]
            if not todo.size:
                continue
        exact.setdefault(legs.extra, []).append((legs, todo, at))
    waiting = {}
    for k, end in enumerate(exits):
        waiting.setdefault(end.unchecked[2], []).append(k)
        exact.setdefault(end.unchecked[2], [])
    lines, exact_lines = [], {}
    for s, src in enumerate(direct.sources):
        for t, tgt in enumerate(direct.targets):
            p, q = src.point, tgt.point
            if (s, t) not in direct.known and (p[0] != q[0] or p[1] != q[1]):
                kind = direct._kind(s, t)
                if kind is None:
                    lines.append((s, t))
                elif kind in exact:
                    exact_lines.setdefault(kind, []).append((s, t))
    unknown = None
    if pairs is not None and not exact_only:
        with rm.lock:
            unknown = (rm.vis[pairs[0], pairs[1]] == 0).nonzero()[0]
        if not unknown.size:
            unknown = None
    if inside or unknown is not None:
        # The first end of each line is covered (an end inside, or a node): meeting the
        # boundary of the grown free space is all to test, as segments_visible does. The
        # lines' coordinates are filled into one array (numpy's per-call cost on a few
        # dozen lines is most of the work around the test).
        size = sum(todo.size for _, todo, _ in inside) + len(lines) + (
            0 if unknown is None else unknown.size)
        ends = np.empty((size, 2, 2))
        k = 0
        for legs, todo, at in inside:
            ends[k:k + todo.size, 0] = legs.point
            ends[k:k + todo.size, 1] = at
            k += todo.size
        if unknown is not None:
            ends[k:k + unknown.size, 0] = nodes[pairs[0][unknown]]
            ends[k:k + unknown.size, 1] = nodes[pairs[1][unknown]]
            k += unknown.size
        for s, t in lines:
            ends[k, 0], ends[k, 1] = direct.sources[s].point, direct.targets[t].point
            k += 1
        # 1 where clear, 2 where blocked (the status codes of Legs and the roadmap); a
        # leg of zero length (a node at the point) stays unknown (0), for Legs.
        mark = 1 + rm.meets_boundary(shapely.linestrings(ends))
        legs_end = size - len(lines) - (0 if unknown is None else unknown.size)
        same = (ends[:legs_end, 0] == ends[:legs_end, 1]).all(axis=1)
        if same.any():
            mark[:legs_end][same] = 0
        k = 0
        for legs, todo, _ in inside:
            legs.status[todo] = mark[k:k + todo.size]
            k += todo.size
        if unknown is not None:
            with rm.lock:
                rm.record_edges(pairs[0][unknown], pairs[1][unknown], mark[k:k + unknown.size])
            k += unknown.size
        direct.known.update(zip(lines, (v == 1 for v in mark[k:].tolist())))
    clear = [False] * len(exits)
    for extra, group in exact.items():
        these = exact_lines.get(extra, [])
        mine = waiting.get(extra, [])
        spans = [(legs.point, at) for legs, _, at in group]
        spans += [(direct.sources[s].point, direct.targets[t].point) for s, t in these]
        spans += [(exits[k].chain[0], exits[k].point) for k in mine]
        a, b = _stacked(spans)
        ok = direct.checker.segments_clear(a, b, extra)
        k = 0
        for legs, todo, _ in group:
            legs.status[todo] = np.where(ok[k:k + todo.size], 1, 2)
            k += todo.size
        direct.known.update(zip(these, ok[k:k + len(these)].tolist()))
        for j, v in zip(mine, ok[k + len(these):].tolist()):
            clear[j] = v
    return clear


def _stacked(spans):
    """Return the ends ``(a, b)`` of lines given as runs ``(a, b)`` (``a`` may be one point)."""
    size = sum(len(b) if np.ndim(b) == 2 else 1 for _, b in spans)
    a, b = np.empty((size, 2)), np.empty((size, 2))
    k = 0
    for first, second in spans:
        n = len(second) if np.ndim(second) == 2 else 1
        a[k:k + n] = first
        b[k:k + n] = second
        k += n
    return a, b


def direct_clear(a: End, b: End, checker) -> bool:
    """Tell whether the line between two end points is clear (exactly where needed)."""
    if a.legs.inside and b.legs.inside:
        return bool(a.legs.rm.segments_visible(a.point[None], b.point[None])[0])
    return bool(checker.segments_clear(a.point[None], b.point[None],
                                       min(a.legs.extra, b.legs.extra))[0])
