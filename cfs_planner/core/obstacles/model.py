"""
The obstacles as the CFS loop sees them: padded arrays of convex pieces.

A piece is a convex polygon plus a disc of radius ``radii[p]`` (a Minkowski sum). The
``polygon`` model keeps the exact convex pieces of every obstacle (radius 0); the
``circle`` model is the seed's: small pieces enclosed in their smallest circles, stored as
the centre (one vertex) and the radius. Building the pieces is cached per obstacle
geometry, because the node replans often with mostly unchanged obstacles; on a scene of
many obstacles the polygon pieces are built lazily, only near the paths the loop looks at
(:mod:`cfs_planner.core.obstacles.lazy`).
"""
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

from cfs_planner.core.cache import bounded_cache, RecentBases, wkb_keys
from cfs_planner.core.geometry.decomposition import convex_decomposition
from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.geometry.region import TILE_VERTICES
import numpy as np
import shapely
from shapely.geometry import Polygon

KINDS = ('polygon', 'circle')

# Cached pieces per obstacle geometry; an obstacle with many vertices costs milliseconds
# to decompose, an unchanged one costs a dictionary look-up.
PIECE_CACHE_SIZE = 4096
MODEL_CACHE_SIZE = 64
# A polygon model of a cached one's obstacles plus at most this many more is built on it.
MAX_ADDED = 8
# Up to this many pieces a model's padded vertices are written row by row (assemble).
FEW_PIECES = 16


@dataclass(frozen=True, eq=False)
class ObstacleModel:
    """
    Convex pieces of all obstacles as padded arrays (read-only).

    ``vertices`` (P, V, 2): piece vertices, CCW, padded by repeating the last real vertex;
    ``counts`` (P,): real vertex counts; ``radii`` (P,): disc radius added to each piece
    (0 for polygon pieces); ``owner`` (P,): the obstacle id of each piece; ``bbox`` (P, 4):
    ``[min_x, min_y, max_x, max_y]`` of each piece including its radius; ``scale``: the
    largest coordinate magnitude of the obstacles the pieces come from (None: of the pieces;
    a part of a model keeps the whole model's, so its touching tolerance is the same).
    """

    kind: str
    vertices: np.ndarray
    counts: np.ndarray
    radii: np.ndarray
    owner: np.ndarray
    bbox: np.ndarray
    scale: Optional[float] = None

    @property
    def num_pieces(self) -> int:
        """P, the number of pieces."""
        return int(self.counts.shape[0])

    def piece(self, p: int) -> np.ndarray:
        """Return the real vertices of piece ``p`` as a (k, 2) array."""
        return self.vertices[p, :self.counts[p]]


def readonly(a: np.ndarray) -> np.ndarray:
    """Return ``a`` made read-only (the arrays of a model are shared)."""
    a.setflags(write=False)
    return a


def assemble(kind: str, pieces: Sequence[np.ndarray], radii: Sequence[float],
             owners: Sequence[int], scale: Optional[float] = None) -> ObstacleModel:
    """Pad a list of (k, 2) CCW pieces into an :class:`ObstacleModel`."""
    if kind not in KINDS:
        raise ValueError(f'kind: must be one of {", ".join(KINDS)}, got {kind!r}')
    n = len(pieces)
    sizes = [len(p) for p in pieces]
    counts = np.array(sizes, dtype=np.int64).reshape(n)
    width = max(sizes) if n else 1
    radii = np.asarray(radii, dtype=float).reshape(n)
    owner = np.asarray(owners, dtype=np.int64).reshape(n)
    if n and n <= FEW_PIECES:
        # A few pieces: each row written in place (its vertices, then its last repeated);
        # the general form's index arrays cost a cold plan more than these rows.
        vertices = np.empty((n, width, 2))
        for row, p, k in zip(vertices, pieces, sizes):
            row[:k] = p
            row[k:] = row[k - 1]
    elif n:
        # All pieces in one array; row p takes its own vertices, then repeats its last.
        flat = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in pieces])
        first = np.cumsum(counts) - counts
        vertices = flat[first[:, None] + np.minimum(np.arange(width), counts[:, None] - 1)]
    if n:
        # Written in place (no hstack): the same boxes.
        bbox = np.empty((n, 4))
        grow = radii[:, None]
        np.subtract(np.minimum.reduce(vertices, axis=1), grow, out=bbox[:, 0:2])
        np.add(np.maximum.reduce(vertices, axis=1), grow, out=bbox[:, 2:4])
    else:
        vertices = np.empty((0, width, 2), dtype=float)
        bbox = np.zeros((0, 4))
    return ObstacleModel(kind, readonly(vertices), readonly(counts), readonly(radii),
                         readonly(owner), readonly(bbox), scale)


def empty_model(kind: str = 'polygon') -> ObstacleModel:
    """Return a model with no pieces (P = 0) and correctly shaped arrays."""
    return assemble(kind, [], [], [])


_lazy = None    # cfs_planner.core.obstacles.lazy, once a polygon model needs it
_pieces_cache = bounded_cache('obstacle pieces', PIECE_CACHE_SIZE)
_model_cache = bounded_cache('obstacle models', MODEL_CACHE_SIZE)
# The recent polygon models that a model of a few more obstacles may build on.
_bases = RecentBases('obstacle model bases', 8)


def obstacle_pieces(geometry, kind: str, circle_max_edge: float
                    ) -> Tuple[Tuple[np.ndarray, ...], Tuple[float, ...]]:
    """Return the pieces and radii of one obstacle geometry under ``kind`` (uncached)."""
    if kind == 'polygon':
        # (Most pieces are contiguous already: the flag read costs less than the call.)
        pieces = tuple(readonly(p if type(p) is np.ndarray and p.flags.c_contiguous
                                else np.ascontiguousarray(p))
                       for p in convex_decomposition(geometry))
        return pieces, (0.0,) * len(pieces)
    if kind == 'circle':
        from cfs_planner.core.obstacles.circles import enclosing_circles
        centres, radii = enclosing_circles(geometry, circle_max_edge)
        pieces = tuple(readonly(c.reshape(1, 2).copy()) for c in centres)
        return pieces, tuple(float(r) for r in radii)
    raise ValueError(f'obstacle_model: must be one of {", ".join(KINDS)}, got {kind!r}')


def cached_pieces(geometry, key, kind: str, edge: float, ob_id):
    """Return the cached pieces and radii of one obstacle or tile (built when missing)."""
    entry = _pieces_cache.get(key)
    if entry is None:
        try:
            entry = obstacle_pieces(geometry, kind, edge)
        except Exception as exc:  # name the obstacle, keep the cause
            raise ValueError(f'obstacle {ob_id}: cannot build its {kind} pieces: '
                             f'{exc}') from exc
        _pieces_cache.put(key, entry)
    return entry


def build_obstacle_model(scene, config):
    """
    Build the pieces of every obstacle of ``scene`` under ``config.obstacle_model``.

    Cached per obstacle (keyed by its geometry, the model kind and, for circles,
    ``config.circle_max_edge``) and per whole scene. Polygon pieces come as a
    :class:`~cfs_planner.core.obstacles.lazy.LazyObstacleModel` (read like an
    :class:`ObstacleModel`, built where used), or, for at most ``LAZY_UNITS`` obstacles
    none of which is tiled, as the :class:`ObstacleModel` such a lazy model would make
    whole at its first request; circles as an :class:`ObstacleModel`.
    """
    kind = config.obstacle_model
    if kind not in KINDS:
        raise ValueError(f'obstacle_model: must be one of {", ".join(KINDS)}, got {kind!r}')
    edge = float(config.circle_max_edge) if kind == 'circle' else 0.0
    obstacles = scene.obstacles
    if not obstacles:
        return empty_model(kind)
    keys = [(w, kind, edge) for w in wkb_keys([ob.polygon for ob in obstacles])]
    model_key = (kind, edge, tuple(zip((ob.id for ob in obstacles), (k[0] for k in keys))))
    model = _model_cache.get(model_key)
    if model is not None:
        return model
    if kind == 'polygon':
        # (lazy.py builds on this module: imported at the first polygon model, and kept.)
        global _lazy
        if _lazy is None:
            from cfs_planner.core.obstacles import lazy as _lazy
        base = _base_model(model_key)
        polygons = object_array([ob.polygon for ob in obstacles])
        if base is None and len(obstacles) <= _lazy.LAZY_UNITS \
                and shapely.get_num_coordinates(polygons).max() <= TILE_VERTICES:
            # A few obstacles, none tiled: the lazy model would decompose them all at the
            # first request, into this same model (its units are the obstacles, in order).
            model = _whole(obstacles, keys, kind, edge,
                           float(np.abs(shapely.bounds(polygons)).max()))
        else:
            model = (_lazy.LazyObstacleModel(obstacles, keys) if base is None
                     else _lazy.LazyObstacleModel.with_added(base, obstacles, keys))
            _bases.put(model_key[2], model)
    else:
        model = _whole(obstacles, keys, kind, edge)
    _model_cache.put(model_key, model)
    return model


def _whole(obstacles, keys, kind: str, edge: float,
           scale: Optional[float] = None) -> ObstacleModel:
    """
    Return the model of every piece of ``obstacles`` (each obstacle's pieces cached).

    For polygons with ``scale`` the obstacles' largest coordinate magnitude: the model a
    lazy one makes whole at its first request.
    """
    pieces: List[np.ndarray] = []
    radii: List[float] = []
    owners: List[int] = []
    for ob, key in zip(obstacles, keys):
        entry = cached_pieces(ob.polygon, key, kind, edge, ob.id)
        pieces.extend(entry[0])
        radii.extend(entry[1])
        owners.extend([ob.id] * len(entry[0]))
    return assemble(kind, pieces, radii, owners, scale)


def _base_model(model_key):
    """
    Return a recent polygon model whose obstacles begin this one's, a few short (or None).

    A dropped box comes after the map's obstacles (the node keeps the static ones first):
    the replan's model builds on the map's own (the longest such).
    """
    # Only polygon models are bases (their edge is 0): the obstacles' (id, key) pairs tell.
    base = _bases.longest_prefix(model_key[2], least_added=1, most_added=MAX_ADDED)
    return None if base is None else base[1]


def plan_starts(model) -> None:
    """Tell ``model`` that a plan begins with it (only a lazy model keeps count)."""
    starts = getattr(model, 'plan_starts', None)
    if starts is not None:
        starts()


def pieces_near(model, path, reach: float):
    """
    Return the part of ``model`` the feasible sets of ``path`` need (within ``reach``).

    For a :class:`~cfs_planner.core.obstacles.lazy.LazyObstacleModel` its ``near``; any
    other model is returned as it is.
    """
    near = getattr(model, 'near', None)
    return model if near is None else near(path, reach)


def pieces_as_polygons(model: ObstacleModel, resolution: int = 16) -> List[Polygon]:
    """
    Every piece as a shapely polygon (discs buffered with ``resolution`` per quarter).

    For drawing and markers; the CFS loop works on the arrays.
    """
    out = []
    for p in range(model.num_pieces):
        ring = model.piece(p)
        r = float(model.radii[p])
        if len(ring) >= 3:
            geom = Polygon(ring)
        elif len(ring) == 2:
            geom = shapely.LineString(ring)
        else:
            geom = shapely.Point(ring[0])
        if r > 0:
            geom = geom.buffer(r, quad_segs=resolution)
        out.append(geom)
    return out
