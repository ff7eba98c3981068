"""The search's sure blocked test and its free space grown by a tolerance, against shapely."""
import math

from cfs_planner.benchmark.dense_fields import lattice_field
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.region import box_minus_union_tol
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.search import roadmap
from cfs_planner.core.search.astar import shortest_polyline
from cfs_planner.core.search.margins import search_excess, search_margin
from cfs_planner.core.search.occlusion import Occluders
import numpy as np
from path_oracle import assert_path_free
import pytest
import shapely

CFG = PlannerConfig()


def the_roadmap(scene):
    return roadmap.roadmap_for(scene, scene.robot_radius + search_margin(CFG),
                               search_excess(scene, CFG))


def walled_scene():
    """Walls from the bounds (a long outer ring), a U with a node inside it, and boxes."""
    obs = [make_obstacle(1, [(0, 4), (6, 4), (6, 4.4), (0, 4.4)]),
           make_obstacle(2, [(14, 10), (14, 6), (14.4, 6), (14.4, 10)]),
           make_obstacle(3, [(8, 1), (12, 1), (12, 3.5), (11.6, 3.5), (11.6, 1.4), (8.4, 1.4),
                             (8.4, 3.5), (8, 3.5)])]
    rng = np.random.default_rng(5)
    for k in range(40):
        x, y = rng.uniform(1, 19), rng.uniform(5, 9.5)
        w, h = rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.8)
        obs.append(make_obstacle(10 + k, [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]))
    return Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), tuple(obs), robot_radius=0.1)


@pytest.mark.parametrize('scene', [lattice_field(150, 'mixed'), walled_scene()],
                         ids=['lattice', 'walls'])
def test_sure_blocked_lines_meet_the_boundary(scene):
    clear_caches()
    rm = the_roadmap(scene)
    occ = Occluders(rm.free_tol, rm.eps * 1e9)
    rng = np.random.default_rng(0)
    found = truly = 0
    for u in rng.choice(len(rm.nodes), size=40, replace=False):
        others = np.delete(np.arange(len(rm.nodes)), u)
        sure = occ.blocked(rm.nodes[u], rm.nodes[others])
        lines = shapely.linestrings(np.stack(
            [np.broadcast_to(rm.nodes[u], (len(others), 2)), rm.nodes[others]], axis=1))
        meets = shapely.intersects(rm.edge, lines)
        assert not np.any(sure & ~meets)          # never a visible line called blocked
        found += int(sure.sum())
        truly += int(meets.sum())
    assert found >= 0.5 * truly                   # and it finds most of the blocked ones


def test_sure_test_from_inside_a_concavity_and_across_a_hole():
    clear_caches()
    scene = walled_scene()
    rm = the_roadmap(scene)
    occ = Occluders(rm.free_tol, rm.eps * 1e9)
    for u, targets in (((10.0, 2.0), [[10.0, 1.2], [10.0, 3.0], [7.0, 2.0], [17.0, 2.0]]),
                       ((6.5, 2.0), [[13.5, 2.0], [10.0, 2.0], [6.5, 3.5]])):
        u, targets = np.asarray(u), np.asarray(targets)
        sure = occ.blocked(u, targets)
        lines = shapely.linestrings(np.stack([np.broadcast_to(u, targets.shape), targets],
                                             axis=1))
        meets = shapely.intersects(rm.edge, lines)
        assert meets.tolist() == ([True, False, True, True] if u[0] == 10.0
                                  else [True, True, False])
        # Seen from inside the U its hull covers every direction: it is not used there
        # (the lines through its arms are left to GEOS); from outside it blocks.
        assert not np.any(sure & ~meets)
        if u[0] == 6.5:
            assert sure[0]                        # through both arms of the U


def test_node_edges_visible_answers_like_geos():
    clear_caches()
    rm = the_roadmap(lattice_field(150, 'mixed'))
    rng = np.random.default_rng(1)
    for u in rng.choice(len(rm.nodes), size=20, replace=False):
        idx = rng.choice(len(rm.nodes), size=300, replace=False)
        idx = idx[idx != u]
        lines = shapely.linestrings(np.stack(
            [np.broadcast_to(rm.nodes[u], (len(idx), 2)), rm.nodes[idx]], axis=1))
        np.testing.assert_array_equal(rm.node_edges_visible(u, idx),
                                      ~shapely.intersects(rm.edge, lines))


@pytest.mark.parametrize('shapes', ['mixed', 'boxes'])
def test_search_across_a_field_is_free_and_no_longer_than_the_boundary_graph(shapes):
    # The optimum over every reflex vertex, with visibility by shapely alone, as the oracle.
    clear_caches()
    scene = lattice_field(60, shapes, radius=0.1)
    path = shortest_polyline(scene, CFG)
    assert path is not None
    assert_path_free(scene, path)
    rm = the_roadmap(scene)
    pts = np.vstack([scene.start, scene.goal, rm.nodes])
    n = len(pts)
    i, j = np.triu_indices(n, 1)
    lines = shapely.linestrings(np.stack([pts[i], pts[j]], axis=1))
    ok = shapely.covers(rm.free_tol, lines)
    w = np.hypot(*(pts[i] - pts[j]).T)
    dist = np.full(n, math.inf)
    dist[0] = 0.0
    adj = [[] for _ in range(n)]
    for a, b, d in zip(i[ok], j[ok], w[ok]):
        adj[a].append((b, d))
        adj[b].append((a, d))
    done = np.zeros(n, dtype=bool)
    for _ in range(n):                            # Dijkstra, O(n^2), plain
        k = int(np.argmin(np.where(done, math.inf, dist)))
        if dist[k] == math.inf:
            break
        done[k] = True
        for b, d in adj[k]:
            dist[b] = min(dist[b], dist[k] + d)
    assert float(np.hypot(*np.diff(path, axis=0).T).sum()) <= dist[1] + 1e-9


@pytest.mark.parametrize('seed', range(4))
def test_free_space_grown_by_the_tolerance_matches_the_buffer(seed):
    rng = np.random.default_rng(seed)
    grown = []
    for _ in range(30):
        x, y = rng.uniform(-0.5, 10), rng.uniform(-0.5, 10)
        grown.append(shapely.box(x, y, x + rng.uniform(0.1, 1.5), y + rng.uniform(0.1, 1.5)))
    grown.append(shapely.Point(5, 5).buffer(0.7, quad_segs=3))
    grown.append(shapely.Polygon([(2, 2), (3, 2), (3, 3), (2.5, 2.2)]))   # a notch (reflex)
    box = shapely.box(0, 0, 10, 10)
    eps = 1e-8
    free, free_tol = box_minus_union_tol(box, np.array(grown, dtype=object), eps)
    slow = box.difference(shapely.union_all(grown))
    ref = slow.buffer(eps, join_style='mitre')
    assert free.symmetric_difference(slow).area < 1e-12
    # Groups of overlapping boxes inside the bounds become single holes, as in the overlay.
    holes = [int(shapely.get_num_interior_rings(p)) for p in shapely.get_parts(free)]
    assert sorted(holes) == sorted(int(shapely.get_num_interior_rings(p))
                                   for p in shapely.get_parts(slow))
    assert free_tol.is_valid
    assert free_tol.symmetric_difference(ref).area < 1e-12
    assert shapely.hausdorff_distance(free_tol.boundary, ref.boundary) < 1e-9
    assert free_tol.covers(free)
