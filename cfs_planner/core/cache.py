"""
The core's memory between plans: one bounded cache type, one registry, one way to forget.

Replans mostly see the obstacles of the plan before, so the expensive per-obstacle work
(convex pieces, shrunk polygons, the search's free space and graph) is kept in
:class:`BoundedCache` instances made with :func:`bounded_cache`. :func:`clear_caches`
forgets all of them at once, so a benchmark can time a true first plan. The caches are
keyed by the obstacles' WKB (:func:`wkb_keys`): shapely geometries are immutable, so equal
bytes mean an equal obstacle.
"""
from collections import OrderedDict
import threading
from typing import Callable, Hashable, List, Optional, Sequence

from cfs_planner.core.geometry.polygon import object_array
from cfs_planner.core.shapely_calls import to_wkb as _to_wkb

# Geometries whose WKB is remembered (by object identity, see wkb_keys): more than the
# obstacles of the largest scenes (10,000), so each plan serialises them once.
WKB_MEMO_SIZE = 16384


class BoundedCache:
    """A thread-safe least-recently-used map of at most ``size`` entries."""

    def __init__(self, name: str, size: int):
        self.name = name
        self.size = int(size)
        self._data = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._data)

    def get(self, key: Hashable, default=None):
        """Return the value of ``key`` (now the most recently used), or ``default``."""
        with self._lock:
            value = self._data.get(key, default)
            if key in self._data:
                self._data.move_to_end(key)
            return value

    def get_many(self, keys) -> List:
        """Return the values of ``keys`` (None where missing), under one lock."""
        with self._lock:
            data = self._data
            out = [data.get(key) for key in keys]
            for key, value in zip(keys, out):
                if value is not None:
                    data.move_to_end(key)
            return out

    def put_many(self, items) -> None:
        """Store several ``(key, value)`` pairs under one lock."""
        with self._lock:
            for key, value in items:
                self._data[key] = value
                self._data.move_to_end(key)
            while len(self._data) > self.size:
                self._data.popitem(last=False)

    def put(self, key: Hashable, value) -> None:
        """Store ``value`` under ``key``, dropping the least recently used beyond the size."""
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.size:
                self._data.popitem(last=False)

    def get_or_build(self, key: Hashable, build: Callable[[], object]):
        """
        Return the value of ``key``, building and storing it when missing.

        ``build`` runs outside the lock (it may take milliseconds); two threads missing the
        same key at once both build, and the later value is kept.
        """
        value = self.get(key)
        if value is None:
            value = build()
            self.put(key, value)
        return value

    def check_once(self, obj, check: Callable[[object], None]) -> None:
        """
        Run ``check(obj)`` (which raises when ``obj`` is bad) unless ``obj`` passed it here.

        By identity, for immutable objects: an equal object may not pass. The entry holds
        the object, so its id is not reused by another while remembered.
        """
        if self.get(id(obj)) is not obj:
            check(obj)
            self.put(id(obj), obj)

    def items(self) -> List:
        """Return a snapshot of the ``(key, value)`` pairs, least recently used first."""
        with self._lock:
            return list(self._data.items())

    def get_or_build_many(self, keys, build: Callable[[List[int]], Sequence]) -> List:
        """
        Return the values of ``keys``, building the missing ones in one call.

        ``build`` gets the positions (in ``keys``) of the missing values and returns them in
        that order; they are stored. Two lock acquisitions, whatever the number of keys.
        """
        values = self.get_many(keys)
        missing = [i for i, value in enumerate(values) if value is None]
        if missing:
            for i, value in zip(missing, build(missing)):
                values[i] = value
            self.put_many((keys[i], values[i]) for i in missing)
        return values

    def clear(self) -> None:
        """Forget every entry."""
        with self._lock:
            self._data.clear()


_registry: List[BoundedCache] = []
_registry_lock = threading.Lock()


def bounded_cache(name: str, size: int) -> BoundedCache:
    """Make a :class:`BoundedCache` that :func:`clear_caches` forgets."""
    cache = BoundedCache(name, size)
    with _registry_lock:
        _registry.append(cache)
    return cache


def registered() -> List[BoundedCache]:
    """Return every cache made by :func:`bounded_cache` (tests, introspection)."""
    with _registry_lock:
        return list(_registry)


class RecentBases:
    """
    Recent values by the sequence each was made for, found by a sequence they begin.

    A map's obstacles and then the same obstacles and a dropped box: what was made for the
    first serves the second, which then adds only its own. :meth:`longest_prefix` finds the
    longest recent sequence that begins a new one. A bounded cache underneath, so
    :func:`clear_caches` forgets them too.
    """

    def __init__(self, name: str, size: int):
        self._cache = bounded_cache(name, size)

    def put(self, sequence: tuple, value) -> None:
        """Remember ``value`` for ``sequence`` (the most recent base from now on)."""
        # By the entry's id: iterating a cache keyed by the long sequences would hash them.
        entry = (sequence, value)
        self._cache.put(id(entry), entry)

    def longest_prefix(self, sequence: tuple, least_added: int = 1,
                       most_added: Optional[int] = None):
        """
        Return ``(length, value)`` of the longest recent sequence that begins ``sequence``.

        Only those ``least_added`` to ``most_added`` items shorter (and not empty) count;
        among equally long ones the most recent. The one found stays recent. None: none.
        """
        best = None
        for key, (other, value) in reversed(self._cache.items()):
            size = len(other)
            added = len(sequence) - size
            if size and added >= least_added and (most_added is None or added <= most_added) \
                    and (best is None or size > best[1]) and sequence[:size] == other:
                best = (key, size, value)
        if best is None:
            return None
        self._cache.get(best[0])      # a base in use stays recent
        return best[1], best[2]


def clear_caches() -> None:
    """
    Forget everything cached per obstacle set, so the next plan is a first plan.

    The pooled QP problems (:data:`cfs_planner.core.qp.POOL`) stay: they depend only on the
    waypoint count and the weights, not on obstacles.
    """
    for cache in registered():
        cache.clear()


# id(geometry) -> (geometry, its WKB); the entry holds the geometry, so its id is not reused
# while remembered.
_wkb_memo = bounded_cache('wkb keys', WKB_MEMO_SIZE)


# Whole lists of geometries (by the identity of each) -> their keys: a plan asks for the
# keys of one scene's obstacles several times (model, roadmap, tiles).
WKB_LISTS = 16
_wkb_lists = bounded_cache('wkb key lists', WKB_LISTS)
_wkb_recent = RecentBases('recent wkb key lists', 4)


def wkb_keys(geometries) -> List[bytes]:
    """
    Return the WKB of each shapely geometry as bytes, remembered per geometry object.

    Each plan asks for the keys of the same obstacles several times (pieces, shrunk
    polygons, the search's free space); serialising them once per object saves that, and
    the same objects in the same order are answered whole.
    """
    geoms = list(geometries)
    ids = tuple(map(id, geoms))
    hit = _wkb_lists.get(ids)
    # The entry holds the geometries, so equal ids mean the same objects.
    if hit is not None:
        return list(hit[1])
    # A list that begins with one answered before (a map's obstacles and a dropped box)
    # takes that one's keys and serialises only the rest.
    base = _wkb_recent.longest_prefix(ids)
    if base is None:
        out = _wkb_keys(geoms)
    else:
        known, (_, keys) = base
        out = list(keys) + _wkb_keys(geoms[known:])
    entry = (tuple(geoms), tuple(out))
    _wkb_lists.put(ids, entry)
    _wkb_recent.put(ids, entry)      # the entry holds the geometries: their ids stay theirs
    return out


def _wkb_keys(geoms) -> List[bytes]:
    """Return :func:`wkb_keys` of a list, through the per-object memo."""
    out = [None] * len(geoms)
    missing = []
    for k, (g, hit) in enumerate(zip(geoms, _wkb_memo.get_many([id(g) for g in geoms]))):
        if hit is not None and hit[0] is g:
            out[k] = hit[1]
        else:
            missing.append(k)
    if missing:
        made = [bytes(w) for w in _to_wkb(object_array([geoms[k] for k in missing]))]
        for k, w in zip(missing, made):
            out[k] = w
        _wkb_memo.put_many((id(geoms[k]), (geoms[k], w)) for k, w in zip(missing, made))
    return out
