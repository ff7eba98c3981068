"""
Start/goal pairs on a map: Nav2's planner-benchmark protocol, and the same kind elsewhere.

Nav2's tools/planner_benchmarking/metrics.py draws its pairs with Python's ``random``
seeded 33: a start is a random cell at least ``side_buffer`` = 100 cells from the map's
edge whose cost is below 210, the goal another such cell more than 3 m from it (each
accepted pose also draws a random yaw). :func:`nav2_pairs` draws the same sequence of
cells, with "cost below 210" read as a clearance: Nav2's inflation gives a cell at distance
d beyond the inscribed radius the cost 252 * exp(-3.0 * d) (its default
``cost_scaling_factor``), below 210 for d > ln(252/210) / 3 = 0.061 m. Poses are the cells'
centres (Nav2 uses their lower-left corners). On maps that are not Nav2's benchmark maps,
:func:`map_pairs` draws pairs the same way from the largest connected free region (so every
pair has a path) without the side buffer, and :func:`long_pairs` keeps routes of a given
grid length (the warehouse's 60 m routes).
"""
import math
import random
from typing import List, Optional, Tuple

import numpy as np

NAV2_SEED = 33
NAV2_SIDE_BUFFER = 100
NAV2_MIN_DISTANCE = 3.0
# Clearance beyond the robot radius that Nav2's "cost < 210" stands for (see above).
NAV2_COST_MARGIN = math.log(252.0 / 210.0) / 3.0
MAX_DRAWS = 1_000_000
MAX_STARTS = 1000

Cell = Tuple[int, int]


def eligible_cells(clear: np.ndarray, radius: float) -> np.ndarray:
    """Cells a start or goal may take: clearance above the radius plus Nav2's cost margin."""
    return clear > radius + NAV2_COST_MARGIN


def nav2_pairs(eligible: np.ndarray, resolution: float, count: int, seed: int = NAV2_SEED,
               side_buffer: int = NAV2_SIDE_BUFFER,
               min_distance: float = NAV2_MIN_DISTANCE) -> List[Tuple[Cell, Cell]]:
    """
    Return the first ``count`` (start, goal) cells of Nav2's random sequence on this grid.

    As metrics.py: ``randint(side_buffer, shape - side_buffer)`` for the row, then the
    column, until the cell is eligible; one ``uniform(0, 1)`` for the yaw; the goal the same
    way and also more than ``min_distance`` from the start.
    """
    rng = random.Random(seed)
    h, w = eligible.shape
    if not eligible[side_buffer:h - side_buffer + 1, side_buffer:w - side_buffer + 1].any():
        raise ValueError('nav2_pairs: no eligible cell inside the side buffer')
    return [_pair(rng, eligible, side_buffer, h - side_buffer, w - side_buffer,
                  min_distance / resolution) for _ in range(count)]


def _pair(rng, eligible, lo, row_hi, col_hi, cells_apart) -> Tuple[Cell, Cell]:
    # A start with no eligible cell far enough would make the goal loop spin for ever
    # (Nav2's too, on a small map): such a start is drawn again. The test draws nothing,
    # so on Nav2's maps the sequence is Nav2's.
    rows, cols = np.nonzero(eligible[lo:row_hi + 1, lo:col_hi + 1])
    for _ in range(MAX_STARTS):
        start = _draw(rng, eligible, lo, row_hi, col_hi)
        if np.any(np.hypot(rows + lo - start[0], cols + lo - start[1]) > cells_apart):
            return start, _draw(rng, eligible, lo, row_hi, col_hi, start, cells_apart)
    raise ValueError(f'no pair of eligible cells {cells_apart:g} cells apart')


def _draw(rng, eligible, lo, row_hi, col_hi, other: Optional[Cell] = None,
          cells_apart: float = 0.0) -> Cell:
    h, w = eligible.shape
    for _ in range(MAX_DRAWS):
        row = rng.randint(lo, row_hi)
        col = rng.randint(lo, col_hi)
        if row >= h or col >= w or not eligible[row, col]:
            continue
        if other is not None and math.hypot(row - other[0], col - other[1]) <= cells_apart:
            continue
        rng.uniform(0, 1)        # the yaw Nav2 draws for every accepted pose
        return (row, col)
    raise ValueError(f'no eligible cell found in {MAX_DRAWS} draws')


def largest_region(eligible: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Return the eligible cells of the largest 8-connected region of ``free`` cells."""
    from scipy.ndimage import label
    labels, n = label(free, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return np.zeros_like(eligible)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return eligible & (labels == int(np.argmax(sizes)))


def map_pairs(eligible: np.ndarray, resolution: float, count: int,
              seed: int = NAV2_SEED) -> List[Tuple[Cell, Cell]]:
    """Nav2's sequence without the side buffer (for maps smaller than Nav2's 100 m ones)."""
    rng = random.Random(seed)
    h, w = eligible.shape
    if not eligible.any():
        raise ValueError('map_pairs: no eligible cell')
    return [_pair(rng, eligible, 0, h - 1, w - 1, NAV2_MIN_DISTANCE / resolution)
            for _ in range(count)]


def long_pairs(eligible: np.ndarray, mcp, resolution: float, count: int, min_length: float,
               seed: int = NAV2_SEED, tries: int = 20) -> List[Tuple[Cell, Cell]]:
    """
    Pairs whose 8-connected grid route is at least ``min_length`` metres.

    A start is drawn as in :func:`map_pairs`; one full Dijkstra from it (``mcp``, a
    scikit-image MCP over the map's free cells) gives every cell's route length, and the
    goal is drawn among the eligible cells that far. Starts with no such goal are skipped.
    """
    rng = random.Random(seed + 1)
    h, w = eligible.shape
    pairs = []
    for _ in range(tries):
        if len(pairs) == count:
            break
        start = _draw(rng, eligible, 0, h - 1, w - 1)
        cost, _ = mcp.find_costs([start])
        far = np.argwhere(eligible & np.isfinite(cost) & (cost * resolution >= min_length))
        if len(far):
            pairs.append((start, tuple(int(v) for v in far[rng.randrange(len(far))])))
    return pairs
