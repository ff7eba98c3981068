"""
Polygon pieces of a map-sized scene, decomposed only near the paths the CFS loop looks at.

A map's obstacles (and the tiles of its walls) are decomposed into convex pieces as the
plans' paths come near them; what is decomposed is kept as one padded
:class:`~cfs_planner.core.obstacles.model.ObstacleModel`, grown by merging the new units'
pieces in, so the feasible sets built from it are those of the whole model.
"""
from dataclasses import replace
import threading
from typing import List, Tuple

from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.geometry.region import tiled_parts
from cfs_planner.core.obstacles.model import assemble, cached_pieces, ObstacleModel, readonly
from cfs_planner.core.separation import merged_piece_arrays, TREE_PIECES
import numpy as np
import shapely

# Scenes with at most this many obstacles (after tiling) get all their pieces at once. A
# small map's first plan gains from the lazy ones too (tb3_sandbox's 13 tiles and
# obstacles: 16.0 -> 13.6 ms including the conversion, its later plans no slower).
LAZY_UNITS = 8
# A lazy model grows as a plan's iterations reach new units (a dense field's first plan
# needs new ones at each of its first three), at most this many times per plan; a plan that
# needs more decomposes everything. A growth adds the new units' pieces to the arrays of
# those decomposed before (no re-assembly), so a later plan takes only what its path needs
# (the first one on a map had decomposed all the rest: 20-30 ms on a Nav2 100by100 map).
PLAN_GROWTHS = 8
# Up to this many (segment, unit) pairs, the units near a path are found by comparing
# boxes in numpy (making a shapely box per segment for the tree costs more there).
BOX_PAIRS = 20000
# A unit counts as out of reach beyond the reach plus this much (relative to the scene's
# coordinates): GEOS's distance and the half-planes' own may differ by rounding.
FAR_SLACK = 1e-9
# The first later plan that needs new units decomposes all the rest at once when it has at
# most this many vertices (about 10 ms, once per map: the depot's or the warehouse's rest),
# so no plan after it grows; a larger rest (a Nav2 100by100 map's, 20-30 ms) is left to
# grow by what each plan needs (never all at once later: one plan would pay for it).
REST_VERTICES = 2500


def _widen(vertices: np.ndarray, width: int) -> np.ndarray:
    """Pad (P, V, 2) ``vertices`` to ``width`` columns by repeating each row's last one."""
    if vertices.shape[1] >= width:
        return vertices
    return np.concatenate([vertices, np.repeat(vertices[:, -1:], width - vertices.shape[1],
                                               axis=1)], axis=1)


def merge_models(a: ObstacleModel, a_keys: np.ndarray, b: ObstacleModel,
                 b_keys: np.ndarray) -> Tuple[ObstacleModel, np.ndarray]:
    """
    Merge two models' pieces in the order of their (P,) sort keys; return it and its keys.

    Rows with equal keys keep ``a``'s before ``b``'s. The result is the model
    :func:`assemble` makes of the merged pieces (same arrays, same padding); ``a``'s scale.
    """
    if b.num_pieces == 0:
        return a, a_keys
    if a.num_pieces == 0:
        return replace(b, scale=a.scale), b_keys
    width = max(a.vertices.shape[1], b.vertices.shape[1])
    keys = np.concatenate([a_keys, b_keys])
    order = np.argsort(keys, kind='stable')

    def rows(x, y):
        return readonly(np.concatenate([x, y])[order])
    model = ObstacleModel(a.kind, rows(_widen(a.vertices, width), _widen(b.vertices, width)),
                          rows(a.counts, b.counts), rows(a.radii, b.radii),
                          rows(a.owner, b.owner), rows(a.bbox, b.bbox), a.scale)
    # a's rows keep their arrays of the feasible sets (computed row by row).
    merged_piece_arrays(model, a, np.where(order < a.num_pieces, order, -1))
    return model, keys[order]


def _units(obstacles, keys):
    """Return the units (obstacles and tiles) of ``obstacles``: parts, ids and cache keys."""
    parts, owner = tiled_parts(object_array(ob.polygon for ob in obstacles))
    ids = [obstacles[k].id for k in owner.tolist()]
    tile = np.zeros(len(owner), dtype=np.int64)
    if len(owner) > 1:   # position of each tile among its obstacle's tiles
        first = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
        tile = np.arange(len(owner)) - np.repeat(first, np.diff(np.r_[first, len(owner)]))
    tiled = np.bincount(owner, minlength=len(obstacles))[owner] > 1
    unit_keys = [keys[k] + (('tile', int(t)),) if big else keys[k]
                 for k, t, big in zip(owner.tolist(), tile.tolist(), tiled.tolist())]
    return parts, ids, unit_keys


class LazyObstacleModel:
    """
    The polygon pieces of a scene's obstacles, decomposed only where the loop looks.

    Obstacles of more than ``TILE_VERTICES`` vertices (a map's walls) are taken as their
    tiles (:func:`cfs_planner.core.geometry.region.tiled_parts`), each tile decomposed on
    its own; every obstacle or tile is a *unit*. :meth:`near` decomposes the units whose
    boxes come within reach of a path and returns an :class:`ObstacleModel` of every unit
    decomposed so far, in unit order: a superset of the pieces within reach, whose pieces
    in reach come in the same order as in the whole model, so the feasible sets built from
    it are those of the whole model. The attributes of an :class:`ObstacleModel`
    (``vertices``, ``num_pieces``, ``piece()``, ...) are the whole model's (every unit
    decomposed once, on first use). Scenes of at most ``LAZY_UNITS`` units are decomposed
    whole at the first request; any other model grows as each plan needs new units (see
    :func:`plan_starts`), up to ``PLAN_GROWTHS`` times per plan, and is decomposed whole
    when a plan needs more, or when the first later plan that needs new units finds a rest
    of at most ``REST_VERTICES`` vertices. Thread-safe.
    """

    kind = 'polygon'

    def __init__(self, obstacles, keys):
        self._parts, self._ids, self._keys = _units(obstacles, keys)
        self._num_obstacles = len(obstacles)
        self._bounds = shapely.bounds(self._parts)
        self._vertices = shapely.get_num_coordinates(self._parts)
        self._scale = float(np.abs(self._bounds).max()) if len(self._parts) else 0.0
        self._tree = None
        self._done = np.zeros(len(self._parts), dtype=bool)
        self._model = None
        self._model_units = np.zeros(0, dtype=np.int64)   # the unit of each of its pieces
        self._full = None
        self._growths = 0       # in the current plan
        self._plans = 0
        self._grown_later = False   # a later plan needed new units
        self._lock = threading.Lock()

    @classmethod
    def with_added(cls, base: 'LazyObstacleModel', obstacles, keys) -> 'LazyObstacleModel':
        """
        Return the model of ``obstacles``: ``base``'s obstacles followed by a few more.

        A map's replan after a dropped box: the base's units and (up to ``TREE_PIECES``
        pieces) what it has decomposed are taken as they are (the new units come after
        them, as in a model made whole), so only the new obstacles are tiled, and
        decomposed when a path comes near them.
        """
        extra = obstacles[base._num_obstacles:]
        parts, ids, unit_keys = _units(extra, keys[base._num_obstacles:])
        model = cls.__new__(cls)
        model._parts = np.concatenate([base._parts, parts])
        model._ids = base._ids + ids
        model._keys = base._keys + unit_keys
        model._num_obstacles = len(obstacles)
        bounds = shapely.bounds(parts)
        model._bounds = np.concatenate([base._bounds, bounds])
        model._vertices = np.concatenate([base._vertices, shapely.get_num_coordinates(parts)])
        model._scale = max(base._scale, float(np.abs(bounds).max()) if len(parts) else 0.0)
        model._tree = None
        with base._lock:
            kept = base._model is not None and base._model.num_pieces <= TREE_PIECES
            if kept:
                model._done = np.concatenate([base._done, np.zeros(len(parts), dtype=bool)])
                model._model = base._model
                model._model_units = base._model_units
            else:
                # A model of more pieces than that finds its pairs through a tree over its
                # boxes, which a merge would build again (more than decomposing what the
                # path needs from the cached pieces, as a new model does).
                model._done = np.zeros(len(model._parts), dtype=bool)
                model._model = None
                model._model_units = np.zeros(0, dtype=np.int64)
            model._grown_later = base._grown_later
        if model._model is not None and model._model.scale != model._scale:
            model._model = replace(model._model, scale=model._scale)
        model._full = None
        model._growths = 0
        model._plans = 0
        model._lock = threading.Lock()
        return model

    def plan_starts(self) -> None:
        """Tell the model a plan begins: its growths (see near) count from zero again."""
        with self._lock:
            self._plans += 1
            self._growths = 0

    @property
    def num_units(self) -> int:
        """Return the number of units (obstacles and tiles)."""
        return len(self._parts)

    @property
    def num_decomposed(self) -> int:
        """Return how many units have been decomposed so far."""
        return int(np.count_nonzero(self._done))

    def _decompose(self, units) -> None:
        """Decompose ``units`` (not done yet); add their pieces to the model in unit order."""
        units = np.asarray(units, dtype=np.int64)
        pieces: List[np.ndarray] = []
        owners: List[int] = []
        of_unit: List[int] = []
        for u in units.tolist():
            entry = cached_pieces(self._parts[u], self._keys[u], 'polygon', 0.0, self._ids[u])
            pieces.extend(entry[0])
            owners.extend([self._ids[u]] * len(entry[0]))
            of_unit.extend([u] * len(entry[0]))
        self._done[units] = True
        added = assemble('polygon', pieces, [0.0] * len(pieces), owners, self._scale)
        if self._model is None:
            self._model = added
            self._model_units = np.array(of_unit, dtype=np.int64)
        else:
            self._model, self._model_units = merge_models(
                self._model, self._model_units, added, np.array(of_unit, dtype=np.int64))
        if self._done.all():
            self._full = self._model

    def _undone_near(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Return the units not decomposed yet whose boxes meet a box ``lo[i]``-``hi[i]``."""
        undone = np.flatnonzero(~self._done)
        if len(undone) * len(lo) <= BOX_PAIRS:
            # What the tree's query answers (closed boxes meet), without making the boxes.
            b = self._bounds[undone]
            meet = ((b[None, :, 0] <= hi[:, None, 0]) & (b[None, :, 2] >= lo[:, None, 0])
                    & (b[None, :, 1] <= hi[:, None, 1]) & (b[None, :, 3] >= lo[:, None, 1]))
            return undone[meet.any(axis=0)]
        if self._tree is None:
            self._tree = shapely.STRtree(self._parts)
        units = np.unique(self._tree.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0],
                                                       hi[:, 1]))[1])
        return units[~self._done[units]]

    def near(self, path, reach: float) -> ObstacleModel:
        """
        Return a model holding at least every piece within ``reach`` of a segment of ``path``.

        ``path`` is (M, 2); a piece is within reach when its box is (the test of
        :func:`cfs_planner.core.separation.candidate_pairs`) and the piece itself is (the
        test the half-planes keep a pair by): a unit farther than ``reach`` from the path
        is not decomposed for it.
        """
        if self._full is not None:
            return self._full
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        reach = float(reach)
        with self._lock:
            if self._full is not None:
                return self._full
            if len(self._done) <= LAZY_UNITS or not np.isfinite(reach) \
                    or not np.all(np.isfinite(path)):
                self._decompose(np.flatnonzero(~self._done))
                return self._full
            a, b = (path[:-1], path[1:]) if len(path) > 1 else (path, path)
            lo = np.minimum(a, b) - reach
            hi = np.maximum(a, b) + reach
            new = self._undone_near(lo, hi)
            if new.size:
                # A unit farther from the path than the reach holds no piece that can get
                # a half-plane (a piece is no nearer than its unit): not decomposed yet.
                line = shapely.linestrings(path) if len(path) > 1 else shapely.points(path[0])
                far = shapely.distance(self._parts[new], line) > reach + FAR_SLACK * (
                    1.0 + self._scale)
                new = new[~far]
            rest = False
            if new.size and self._plans > 1 and not self._grown_later:
                self._grown_later = True
                rest = int(self._vertices[~self._done].sum()) <= REST_VERTICES
            if new.size and (rest or self._growths >= PLAN_GROWTHS):
                self._decompose(np.flatnonzero(~self._done))
                return self._full
            if new.size or self._model is None:
                self._growths += bool(new.size)
                self._decompose(new)
            return self._model

    def full(self) -> ObstacleModel:
        """Return the whole model (every unit decomposed)."""
        if self._full is None:
            with self._lock:
                if self._full is None:
                    self._decompose(np.flatnonzero(~self._done))
        return self._full

    @property
    def vertices(self) -> np.ndarray:
        """Return the whole model's ``vertices`` (see :class:`ObstacleModel`)."""
        return self.full().vertices

    @property
    def counts(self) -> np.ndarray:
        """Return the whole model's ``counts``."""
        return self.full().counts

    @property
    def radii(self) -> np.ndarray:
        """Return the whole model's ``radii``."""
        return self.full().radii

    @property
    def owner(self) -> np.ndarray:
        """Return the whole model's ``owner``."""
        return self.full().owner

    @property
    def bbox(self) -> np.ndarray:
        """Return the whole model's ``bbox``."""
        return self.full().bbox

    @property
    def scale(self) -> float:
        """Return the largest coordinate magnitude of the obstacles."""
        return self._scale

    @property
    def num_pieces(self) -> int:
        """P, the number of pieces of the whole model."""
        return self.full().num_pieces

    def piece(self, p: int) -> np.ndarray:
        """Return the real vertices of piece ``p`` of the whole model."""
        return self.full().piece(p)
