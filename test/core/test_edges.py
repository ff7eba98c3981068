"""The roadmap's table of tested edges, dense and sparse, against a plain k x k array."""
from cfs_planner.benchmark.dense_fields import lattice_field
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.scene import Scene
from cfs_planner.core.search import edges
from cfs_planner.core.search.edges import EdgeTable
import numpy as np
import pytest
from search_helpers import search, search_roadmap
import shapely


@pytest.mark.parametrize('dense_nodes', [10 ** 6, 0], ids=['dense', 'sparse'])
def test_table_reads_what_was_recorded_both_ways(dense_nodes, monkeypatch):
    monkeypatch.setattr(edges, 'DENSE_NODES', dense_nodes)
    k = 300
    rng = np.random.default_rng(3)
    table, plain = EdgeTable(k), np.zeros((k, k), dtype=np.int8)
    assert (table.dense is None) == (dense_nodes == 0)
    for _ in range(6):
        for _ in range(20):
            u = np.full(40, rng.integers(k))
            v = rng.choice(k, size=40, replace=False)
            values = np.where(rng.random(40) < 0.2, 1, 2).astype(np.int8)
            values[(v == u)] = 0
            table.record(u, v, values)
            plain[u, v] = values
            plain[v, u] = values
        # Every pair, through the indexing of a k x k array, and after a settle by rows.
        i, j = np.meshgrid(np.arange(k), np.arange(k), indexing='ij')
        np.testing.assert_array_equal(table[i.ravel(), j.ravel()], plain.ravel())
        table.settle()
        for u in rng.choice(k, size=30, replace=False).tolist():
            idx = rng.permutation(k)
            np.testing.assert_array_equal(table.row(u, idx), plain[u, idx])


def test_sparse_table_holds_the_geos_answers_and_serves_a_second_search(monkeypatch):
    scene = lattice_field(400, 'mixed', radius=0.05)
    other = Scene(scene.bounds, (scene.start[0], 0.55 * scene.bounds.max_y), scene.goal,
                  scene.obstacles, robot_radius=scene.robot_radius)
    clear_caches()
    dense = [search(scene), search(other)]
    monkeypatch.setattr(edges, 'DENSE_NODES', 0)
    clear_caches()
    first = search(scene)
    rm = search_roadmap(scene)
    assert rm.vis.dense is None
    tested = len(rm.known_edges()[0])
    second = search(other)
    assert search_roadmap(other) is rm
    np.testing.assert_array_equal(first, dense[0])
    np.testing.assert_array_equal(second, dense[1])
    u, v, _ = rm.known_edges()
    clear_caches()
    search(other)
    alone = len(search_roadmap(other).known_edges()[0])
    # The second search read what the first had found: it tested fewer edges of its own.
    assert 0 < len(u) - tested < alone
    # Each edge tested, read both ways from the table, is what GEOS says of its segment.
    lines = shapely.linestrings(np.stack([rm.nodes[u], rm.nodes[v]], axis=1))
    meets = shapely.intersects(shapely.boundary(rm.free_tol), lines)
    np.testing.assert_array_equal(rm.vis[u, v], np.where(meets, 2, 1))
    np.testing.assert_array_equal(rm.vis[v, u], np.where(meets, 2, 1))
