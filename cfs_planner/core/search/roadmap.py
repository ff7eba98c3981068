"""
The search's free space and its visibility graph, built once per obstacle set and cached.

Free space is the bounds shrunk by the inflation minus the obstacles grown by it; its
reflex vertices are the graph nodes. Edges are tested lazily (only those an A* search
asks for) and remembered in the roadmap, so a replan on unchanged obstacles costs little
more than joining the new start.
"""
from collections import Counter
import threading
from typing import Optional

from cfs_planner.core.cache import bounded_cache, wkb_keys
from cfs_planner.core.geometry.offset import inflate
from cfs_planner.core.geometry.polygon import right_turns
from cfs_planner.core.geometry.region import box_minus_union_tol, minus_local
from cfs_planner.core.search.edges import EdgeTable
from cfs_planner.core.search.grown import GrownFree
from cfs_planner.core.search.inherit import Inheritance
from cfs_planner.core.search.occlusion import Occluders
from cfs_planner.core.search.tangency import NodeDirections, PairTest
import numpy as np
import shapely

# Roadmaps kept (per obstacle set, bounds, radius and inflation).
ROADMAP_CACHE_SIZE = 16
# A new obstacle set with at most this many obstacles more than a cached one is built
# from that one (see roadmap_for).
MAX_ADDED = 8
# Batches of at least this many lines from one node first go through the sure blocked test
# (:mod:`cfs_planner.core.search.occlusion`); smaller ones go to GEOS directly.
OCCLUSION_LINES = 32
# How far beyond the shrunk bounds the grown free space may reach, in tolerances (see
# Roadmap.box_tol).
BOX_REACH = 10.0
# Free spaces of at most this many obstacles are made by one overlay and one buffer (their
# definition): below this box_minus_union_tol's bookkeeping (isolated obstacles made holes
# one by one, for fields of many) costs more than it saves.
DIRECT_OBSTACLES = 6


class Roadmap:
    """
    Free space of one scene at one inflation, with the visibility graph nodes.

    Free space is the bounds shrunk by ``inflation`` minus the union of the inflated
    obstacles (touching obstacles leave no gap); its reflex vertices are the graph nodes.
    Visibility is tested against the free space grown by a float tolerance, so touching
    or running along its boundary is allowed: a segment is visible when its first end lies
    in that grown free space and the segment does not meet its boundary (one vectorised,
    prepared ``intersects``; a batch from one node first goes through the sure blocked test
    of :mod:`cfs_planner.core.search.occlusion`, which gives the same answers for less).
    """

    def __init__(self, scene, inflation: float, max_excess: float):
        b = scene.bounds
        self.inflation = inflation
        self.max_excess = max_excess
        lo_x, lo_y = b.min_x + inflation, b.min_y + inflation
        hi_x, hi_y = b.max_x - inflation, b.max_y - inflation
        scale = max(b.max_x - b.min_x, b.max_y - b.min_y, 1.0)
        eps = 1e-9 * scale
        self.eps = eps
        # The grown free space lies in the shrunk bounds grown by eps (GEOS's mitre joins
        # reach at most 5 eps): nothing outside this box is covered.
        reach = BOX_REACH * eps
        self.box_tol = (lo_x - reach, lo_y - reach, hi_x + reach, hi_y + reach)
        if lo_x > hi_x or lo_y > hi_y:
            self.free = tol = shapely.Polygon()
        else:
            box = shapely.box(lo_x, lo_y, hi_x, hi_y)
            polys = [ob.polygon for ob in scene.obstacles]
            if 0 < len(polys) <= DIRECT_OBSTACLES:
                # The definition itself: one overlay and one buffer. (The union unites
                # only the grown obstacles that meet: those apart are parts as they are.)
                self.free = box.difference(shapely.disjoint_subset_union_all(
                    inflate(polys, inflation, max_excess)))
                tol = shapely.buffer(self.free, eps, join_style='mitre')
            elif polys:
                # Free space grown by a float tolerance: visibility is tested against it,
                # so segments between nodes (vertices of ``free``) never meet its boundary
                # (robust, and in GEOS much faster than boundary contact).
                self.free, tol = box_minus_union_tol(
                    box, inflate(polys, inflation, max_excess), eps)
            else:
                self.free = box
                tol = shapely.box(lo_x - eps, lo_y - eps, hi_x + eps, hi_y + eps)
        self._finish()
        self.grown = GrownFree(tol)   # the free space grown by eps, see free_tol

    @classmethod
    def with_added(cls, base: 'Roadmap', polygons) -> 'Roadmap':
        """
        Return ``base``'s roadmap with more obstacles (``polygons``, not yet grown).

        Adding an obstacle to a map only cuts its grown shape out of the free space: a
        local boolean operation instead of growing and uniting every obstacle again
        (:func:`~cfs_planner.core.geometry.region.minus_local`). The grown free space is
        not cut at all: its lines are tested against the base's boundary and the new
        obstacles shrunk by the tolerance (:mod:`cfs_planner.core.search.grown`), and it
        is made only when asked for (:attr:`free_tol`). The edges already found blocked
        stay blocked, and those found visible are tested again against the new obstacles
        only; the unchanged nodes keep what the base knew of their pairs
        (:mod:`cfs_planner.core.search.inherit`).
        """
        rm = cls.__new__(cls)
        rm.inflation, rm.max_excess, rm.eps = base.inflation, base.max_excess, base.eps
        rm.box_tol = base.box_tol
        grown = inflate(polygons, base.inflation, base.max_excess)
        grown = grown[0] if len(grown) == 1 else shapely.union_all(grown)
        if base.free.is_empty or grown.is_empty:
            rm.free, rm.grown = base.free, base.grown
        else:
            rm.free = minus_local(base.free, grown)
            # The grown free space loses the new obstacles shrunk by the same tolerance.
            rm.grown = GrownFree.cut_from(
                base.grown, shapely.buffer(grown, -rm.eps, join_style='mitre'))
        rm._finish()
        if len(rm.nodes) and len(base.nodes):
            new_of = base.index_of(rm.nodes)    # base node -> same place here, or -1
            rm._inherit_visibility(base, grown, new_of)
            rm.inherited = Inheritance(base, rm, new_of.copy())
        return rm

    def _inherit_visibility(self, base: 'Roadmap', grown, new_of: np.ndarray) -> None:
        """Take ``base``'s known edges between nodes both roadmaps have (see with_added)."""
        u, v, values = base.known_edges()
        if not u.size:
            return
        lo_x, hi_x, lo_y, hi_y = base.known_boxes(u, v)
        nu, nv = new_of.take(u), new_of.take(v)
        keep = (nu >= 0) & (nv >= 0)
        # A visible edge may cross the new obstacles only where its bounding box meets
        # theirs; only those are tested again (exactly). A kept node is where it was.
        x0, y0, x1, y1 = shapely.bounds(grown)
        near = keep & (values == 1) & (lo_x <= x1) & (hi_x >= x0) & (lo_y <= y1) & (hi_y >= y0)
        if near.any():
            at = near.nonzero()[0]
            lines = base.known_lines(u, v, at)
            shapely.prepare(grown)
            values = values.copy()
            values[at[shapely.intersects(grown, lines)]] = 2
        self.record_edges(nu[keep], nv[keep], values[keep])

    def record_edges(self, u, v, values) -> None:
        """
        Store tested edges ``u[i] - v[i]`` (1 visible, 2 blocked), both ways.

        Also kept as a list, so a roadmap built from this one (:meth:`with_added`) reads
        the known edges without scanning the k x k matrix.
        """
        u = np.asarray(u, dtype=np.int64).reshape(-1)
        v = np.asarray(v, dtype=np.int64).reshape(-1)
        values = np.asarray(values, dtype=np.int8).reshape(-1)
        self.vis.record(u, v, values)
        self._edge_log.append((u, v, values))

    def known_boxes(self, u, v):
        """
        Return the bounding boxes (min x, max x, min y, max y) of edges ``u``, ``v``.

        Those of :meth:`known_edges` (kept while no edge is added: the list only grows).
        """
        boxes = self._edge_boxes
        if boxes is None or len(boxes[0]) != len(u):
            a, b = self.nodes[u], self.nodes[v]
            boxes = (np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0]),
                     np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1]))
            self._edge_boxes = boxes
        return boxes

    def known_lines(self, u, v, at):
        """
        Return the lines of the edges ``u[at]``, ``v[at]`` of :meth:`known_edges`.

        Each made once and kept (the list only grows, so a line's place in it stays): the
        map's roadmap is the base of every replan on it, and their tests are of the same
        few dozen lines near the path.
        """
        lines = self._edge_lines
        if len(lines) != len(u):
            grown = np.full(len(u), None, dtype=object)
            grown[:len(lines)] = lines
            lines = self._edge_lines = grown
        out = lines[at]
        need = np.equal(out, None).nonzero()[0]
        if need.size:
            k = at[need]
            out[need] = shapely.linestrings(
                np.stack([self.nodes[u[k]], self.nodes[v[k]]], axis=1))
            lines[k] = out[need]
        return out

    def known_edges(self):
        """Return ``(u, v, values)`` of every edge stored (see :meth:`record_edges`)."""
        with self.lock:
            if not self._edge_log:
                empty = np.zeros(0, dtype=np.int64)
                return empty, empty, np.zeros(0, dtype=np.int8)
            if len(self._edge_log) > 1:
                self._edge_log[:] = [tuple(np.concatenate(c) for c in zip(*self._edge_log))]
            return self._edge_log[0]

    def index_of(self, among: np.ndarray) -> np.ndarray:
        """
        Return for each node the index of a row of ``among`` at the same place, or -1.

        The nodes' places are sorted once (a map's roadmap is the base of every replan on
        it) and each row of ``among`` looked up there.
        """
        if self._ranked is None:
            keys = self.nodes[:, 0] + 1j * self.nodes[:, 1]
            order = np.argsort(keys, kind='stable')
            self._ranked = (order, keys[order])
        order, ranked = self._ranked
        out = np.empty(len(ranked), dtype=np.int64)
        out.fill(-1)
        if not len(ranked):
            return out
        probe = among[:, 0] + 1j * among[:, 1]
        at = np.minimum(ranked.searchsorted(probe), len(ranked) - 1)
        hit = (ranked.take(at) == probe).nonzero()[0]
        out[order.take(at.take(hit))] = hit
        return out

    def _finish(self):
        """Find the graph nodes and set up what the searches keep."""
        self.empty = bool(self.free.is_empty)
        self._nodes()
        self._occluders = None
        self._covered = {}
        self._one_part = None   # whether ``free`` is one polygon (see same_part)
        self._free_parts = None     # its parts, when asked (see same_part)
        self.lock = threading.Lock()

    @property
    def free_tol(self):
        """Return the free space grown by the float tolerance (see :attr:`grown`)."""
        return self.grown.region

    @property
    def edge(self):
        """Return the prepared boundary lines are tested against (see :attr:`grown`)."""
        return self.grown.edge

    @property
    def parts(self):
        """Return the parts of :attr:`free_tol` (prepared when more than one)."""
        return self.grown.parts

    def meets_boundary(self, lines) -> np.ndarray:
        """Tell for each line (its first end covered) whether it meets the boundary."""
        return self.grown.meets(lines)

    def _nodes(self):
        """Reflex vertices of free space, with their ring neighbours for the tangent test."""
        if self.free.is_empty:
            self.nodes = self.prev = self.next = np.zeros((0, 2))
            self.rel_a = self.rel_b = self.nodes
        else:
            oriented = shapely.orient_polygons(self.free)  # exterior CCW, holes CW
            # One polygon (the usual free space) is its only part.
            rings = shapely.get_rings(oriented if isinstance(oriented, shapely.Polygon)
                                      else shapely.get_parts(oriented))
            # A right turn, free space on the left: a reflex corner.
            self.nodes, self.prev, self.next = right_turns(rings)
        self.rel_a = self.prev - self.nodes
        self.rel_b = self.next - self.nodes
        self.size_a = np.hypot(self.rel_a[:, 0], self.rel_a[:, 1])
        self.size_b = np.hypot(self.rel_b[:, 0], self.rel_b[:, 1])
        # Unit neighbour directions for the fused tangent test (the search's hot loop).
        self.directions = NodeDirections.of_nodes(self.nodes, self.rel_a, self.rel_b,
                                                  self.size_a, self.size_b)
        k = len(self.nodes)
        self.vis = EdgeTable(k)  # 0 unknown, 1 visible, 2 blocked
        # Nodes whose row of ``vis`` was filled (every known edge has an end here), so the
        # known edges are found without reading all k * k entries.
        self._edge_log = []  # (u, v, values) chunks of the stored edges, see record_edges
        self._edge_boxes = None  # their bounding boxes, see known_boxes
        self._edge_lines = np.zeros(0, dtype=object)  # their lines, see known_lines
        self._ranked = None  # the nodes' places sorted, see index_of
        self.cand = {}  # node -> nodes tangent-compatible with it
        self.inherited = None  # what with_added keeps of the base (search.inherit)
        self.pairs = PairTest(k)
        self.seen = set()  # nodes expanded in a bounded search (tested over part only)
        self.leg_memo = {}  # (x, y, clearance) -> leg status per node, for the goal
        self.reach_memo = {}  # the same key -> the goal's clear tangent legs (all_pairs)
        self.end_memo = {}  # (x, y, margin) -> the goal's place and exit point (endpoints)
        self.searches = 0  # searches so far, and their all-pairs table (search.all_pairs)
        self.table = None
        self.graph_search = None  # its search over the whole graph (search.graph_search)

    def tangent_candidates(self, u: int, view=None) -> np.ndarray:
        """
        Return the nodes v whose line to node u is tangent at both ends.

        Over every node (memoised), or over the nodes of ``view`` (a
        :class:`cfs_planner.core.search.astar.View`). A search that expands many nodes
        gets the test of all pairs at once (:class:`PairTest`), the same answers for less
        numpy overhead.
        """
        cand = self.remembered_candidates(u, view is None)
        if cand is not None:
            return cand if view is None else cand[view.member[cand]]
        own = int(view.position[u])
        own = None if own < 0 else own
        rows = None if own is None else view.pairs.rows(view.directions.matrix)
        if rows is not None:
            return view.index[rows[own].nonzero()[0]]
        return view.index[view.directions.compatible(self.directions.node(u), own)]

    def remembered_candidates(self, u: int, every: bool = False) -> Optional[np.ndarray]:
        """
        Return node u's tangent candidates over every node, when known or worth knowing.

        Known: tested before or kept from the base roadmap. Worth testing over every
        node (and remembering) with ``every``, or when u was expanded in a search over
        part of the nodes before (a replan on the same obstacles), so a node expanded
        again costs a lookup; else None, and u counts as expanded.
        """
        cand = self.cand.get(u)
        if cand is None and self.inherited is not None and self.pair_table() is None:
            cand = self.inherited.candidates(u)
            if cand is not None:
                self.cand[u] = cand
        if cand is None and (every or u in self.seen):
            rows = self.pairs.rows(self.directions.matrix)
            cand = rows[u].nonzero()[0] if rows is not None else \
                self.directions.compatible(self.directions.node(u), u)
            self.cand[u] = cand
        if cand is None:
            self.seen.add(u)
        return cand

    def pair_table(self):
        """Return the table of all pairs when made (or inherited from the base), else None."""
        if self.pairs.table is None and self.inherited is not None \
                and self.pairs.k <= PairTest.MAX_NODES:
            self.pairs.table = self.inherited.pair_table()
        return self.pairs.table

    def covers_point(self, p) -> bool:
        """Tell whether the grown free space covers ``p`` (the last few points remembered)."""
        key = (float(p[0]), float(p[1]))
        lo_x, lo_y, hi_x, hi_y = self.box_tol
        if not (lo_x <= key[0] <= hi_x and lo_y <= key[1] <= hi_y):
            return False    # (a start or goal on the bounds, NaN alike)
        hit = self._covered.get(key)
        if hit is None:
            # A start or goal is asked about once per batch of its legs.
            hit = self.grown.covers_point(shapely.Point(*key))
            if len(self._covered) >= 16:
                self._covered.clear()
            self._covered[key] = hit
        return hit

    def occluders(self) -> Occluders:
        """Return the boundary chains of the sure blocked test (made on first use)."""
        occ = self._occluders
        if occ is None:
            occ = self._occluders = Occluders(self.free_tol, self.eps * 1e9)
        return occ

    def node_edges_visible(self, u: int, idx: np.ndarray) -> np.ndarray:
        """Tell for each node v of ``idx`` whether the segment from node ``u`` is visible."""
        idx = np.asarray(idx, dtype=np.int64)
        out = np.zeros(len(idx), dtype=bool)
        rest = idx
        if len(idx) >= OCCLUSION_LINES:
            # Most lines in a field of obstacles are blocked near u: those the sure test
            # finds need no GEOS call (the same answer, see occlusion.py).
            unknown = (~self.occluders().blocked(self.nodes[u], self.nodes[idx])).nonzero()[0]
            rest = idx[unknown]
        else:
            unknown = slice(None)
        if len(rest):
            out[unknown] = self.node_pairs_visible(np.full(len(rest), u), rest)
        return out

    def node_pairs_visible(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Tell for each pair of nodes ``a[i]``, ``b[i]`` whether the segment is visible."""
        lines = np.stack([self.nodes[a], self.nodes[b]], axis=1)
        # Nodes lie inside the grown free space: meeting its boundary is all to test.
        return ~self.meets_boundary(shapely.linestrings(lines))

    def same_part(self, p, q) -> bool:
        """Tell whether ``p`` and ``q`` lie in one part of the grown free space."""
        if not (self.covers_point(p) and self.covers_point(q)):
            return False
        if self._one_part is None:
            self._one_part = bool(shapely.get_num_geometries(self.free) == 1)
        known = self.grown.parts_known()
        if not known and self._one_part:
            return True     # one part of free space makes one part grown (growing only joins)
        ends = shapely.points([(float(p[0]), float(p[1])), (float(q[0]), float(q[1]))])
        if not known:
            # A part of free space lies inside one part grown: two points in one need no
            # grown region (a replan after a box would make it for this alone).
            if self._free_parts is None:
                self._free_parts = shapely.get_parts(self.free)
            parts = self._free_parts
            if (shapely.covers(parts, ends[0]) & shapely.covers(parts, ends[1])).any():
                return True
        parts = self.parts
        if len(parts) == 1:
            return True
        return bool((shapely.covers(parts, ends[0]) & shapely.covers(parts, ends[1])).any())

    def segments_visible(self, a, b) -> np.ndarray:
        """Tell for each segment a[i] -> b[i] whether it stays in free space."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        if len(a) == 0 or self.empty:
            return np.zeros(len(a), dtype=bool)
        same = (a[:, 0] == b[:, 0]) & (a[:, 1] == b[:, 1])
        if not same.any() and (a[:, 0] == a[0, 0]).all() and (a[:, 1] == a[0, 1]).all():
            # Legs from one point (a start or goal, its exit point): test it once, and
            # the lines only when it is covered (the same answers as below, for less).
            if not self.covers_point(a[0]):
                return np.zeros(len(a), dtype=bool)
            return ~self.meets_boundary(shapely.linestrings(
                np.concatenate((a, b), axis=1).reshape(-1, 2, 2)))
        out = np.empty(len(a), dtype=bool)
        if same.any():
            out[same] = self.grown.covers(shapely.points(a[same]))
        if (~same).any():
            lines = shapely.linestrings(np.stack([a[~same], b[~same]], axis=1))
            if np.all(a == a[0]):   # legs from one point (a start or goal): test it once
                inside = self.covers_point(a[0])
            else:
                inside = self.grown.covers(shapely.points(a[~same]))
            out[~same] = ~self.meets_boundary(lines) & inside
        return out


_roadmaps = bounded_cache('search roadmaps', ROADMAP_CACHE_SIZE)


def roadmap_for(scene, inflation: float, max_excess: float) -> Roadmap:
    """
    Return the (cached) roadmap of ``scene``'s obstacles grown by ``inflation``.

    A new obstacle set that is a cached one plus at most ``MAX_ADDED`` obstacles (an
    obstacle message on a map) is built from that roadmap (:meth:`Roadmap.with_added`).
    """
    wkb = tuple(wkb_keys([ob.polygon for ob in scene.obstacles]))
    setting = (tuple(scene.bounds.as_list()), float(scene.robot_radius), inflation, max_excess)
    key = setting + (wkb,)
    found = _roadmaps.get(key)
    if found is not None:
        return found
    rm = None
    counts = Counter(wkb)
    for other, base in reversed(_roadmaps.items()):   # the most recent first
        if other[:4] != setting or not 0 < len(wkb) - len(other[4]) <= MAX_ADDED:
            continue
        added = counts - Counter(other[4])
        if sum(added.values()) == len(wkb) - len(other[4]):   # other's set lies in this one
            extra = [ob.polygon for ob, k in zip(scene.obstacles, wkb) if k in added]
            rm = Roadmap.with_added(base, extra)
            # A base in use stays recent: a map's own roadmap must outlive the many
            # map-plus-a-few-obstacles sets built from it.
            _roadmaps.get(other)
            break
    if rm is None:
        rm = Roadmap(scene, inflation, max_excess)
    _roadmaps.put(key, rm)
    return rm
