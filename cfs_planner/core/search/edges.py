"""
The roadmap's table of tested edges: which node pairs were found visible or blocked.

A search tests an edge once and a later search on the same obstacles reads the answer.
Up to ``DENSE_NODES`` nodes the table is a k x k array (a read is one fancy index); past
that its k * k bytes are too many (0.7 GB of address space at 26,000 nodes, a page fault
on each first touch) and the edges are kept as sorted keys instead, of which a search
tests a few per cent.
"""
import numpy as np

# Roadmaps of at most this many nodes keep a dense k x k table (64 MB at most).
DENSE_NODES = 8000

UNKNOWN, VISIBLE, BLOCKED = 0, 1, 2


class EdgeTable:
    """
    Tested edges of ``k`` nodes, both ways: 0 untested, 1 visible, 2 blocked.

    :meth:`record` stores, :meth:`row` reads one node's edges for a search: in a sparse
    table (more than ``DENSE_NODES`` nodes) it answers from the edges settled at the last
    :meth:`settle`, so an edge recorded since may read as untested (the caller tests it
    again and gets the same answer). ``table[i, j]`` reads pairs of index arrays, as
    numpy indexing of the k x k table would, with every edge recorded so far.
    """

    def __init__(self, k: int):
        self.k = int(k)
        self.dense = np.zeros((self.k, self.k), dtype=np.int8) \
            if self.k <= DENSE_NODES else None
        self._keys = np.zeros(0, dtype=np.int64)   # u * k + v, ascending
        self._values = np.zeros(0, dtype=np.int8)
        self._pending = []

    def record(self, u: np.ndarray, v: np.ndarray, values: np.ndarray) -> None:
        """Store edges ``u[i] - v[i]`` with ``values[i]`` (int64, int64, int8 arrays)."""
        if self.dense is not None:
            self.dense[u, v] = values
            self.dense[v, u] = values
        elif len(u):
            self._pending.append((u, v, values))

    def settle(self) -> None:
        """Make the edges recorded so far readable by :meth:`row` (sparse tables)."""
        if not self._pending:
            return
        k = self.k
        keys = [self._keys] + [w for u, v, _ in self._pending for w in (u * k + v, v * k + u)]
        values = [self._values] + [x for _, _, x in self._pending for _ in (0, 1)]
        self._pending = []
        keys, values = np.concatenate(keys), np.concatenate(values)
        # Already sorted keys first: the stable sort merges runs, and the latest of equal
        # keys (an edge recorded again) is kept.
        order = np.argsort(keys, kind='stable')
        keys, values = keys[order], values[order]
        last = np.ones(len(keys), dtype=bool)
        last[:-1] = keys[1:] != keys[:-1]
        self._keys, self._values = keys[last], values[last]

    def _lookup(self, keys: np.ndarray) -> np.ndarray:
        if not len(self._keys):
            return np.zeros(keys.shape, dtype=np.int8)
        at = np.minimum(np.searchsorted(self._keys, keys), len(self._keys) - 1)
        return np.where(self._keys[at] == keys, self._values[at], np.int8(UNKNOWN))

    def row(self, u: int, idx: np.ndarray) -> np.ndarray:
        """Return the values of edges ``u - idx[i]`` (a new array; see the class notes)."""
        if self.dense is not None:
            return self.dense[u, idx]
        return self._lookup(int(u) * self.k + np.asarray(idx, dtype=np.int64))

    def __getitem__(self, pair) -> np.ndarray:
        """Return the values of edges ``i[n] - j[n]`` for ``table[i, j]`` (index arrays)."""
        i, j = pair
        if self.dense is not None:
            return self.dense[i, j]
        self.settle()
        i, j = np.broadcast_arrays(np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64))
        return self._lookup(i * self.k + j)
