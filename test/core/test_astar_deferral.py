"""The A*'s deferred edges: the same paths as testing every edge at expansion, fewer tests."""
from cfs_planner.benchmark.dense_fields import lattice_field
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.search import astar
import numpy as np
import pytest
from search_helpers import search, search_roadmap


def wall_field():
    """Return a lattice field cut by a long wall: the route detours, the bound is raised."""
    field = lattice_field(300, 'mixed', radius=0.05)
    b = field.bounds
    mid = 0.5 * (b.min_x + b.max_x)
    wall = make_obstacle(10000, [(mid - 0.1, b.min_y + 3.0), (mid + 0.1, b.min_y + 3.0),
                                 (mid + 0.1, b.max_y), (mid - 0.1, b.max_y)])
    kept = tuple(ob for ob in field.obstacles
                 if not ob.polygon.intersects(wall.polygon.buffer(0.3)))
    return Scene(Bounds(b.min_x, b.min_y, b.max_x, b.max_y), field.start, field.goal,
                 kept + (wall,), robot_radius=0.05)


def run(scene):
    """Search ``scene`` on a fresh roadmap; return the path and the number of edges tested."""
    clear_caches()
    path = search(scene)
    return path, len(search_roadmap(scene).known_edges()[0])


SCENES = {'mixed': lambda: lattice_field(600, 'mixed'),
          'boxes': lambda: lattice_field(600, 'boxes'),
          'wall': wall_field}


@pytest.mark.parametrize('name', sorted(SCENES))
@pytest.mark.parametrize('step, lines, narrow', [
    (astar.DEFER_STEP, astar.DEFER_LINES, astar.NARROW_NODES),
    (1e-6, 1, 10 ** 9),
    (astar.DEFER_STEP, astar.DEFER_LINES, 100),
    (1e-6, 1, 100)], ids=['default', 'many-raises', 'narrowed', 'narrowed-many-raises'])
def test_deferred_edges_give_the_path_of_testing_every_edge_at_once(name, step, lines, narrow,
                                                                    monkeypatch):
    scene = SCENES[name]()
    with monkeypatch.context() as m:
        m.setattr(astar, 'DEFER_LINES', 10 ** 9)      # nothing deferred: the plain A*
        m.setattr(astar, 'NARROW_NODES', 10 ** 9)
        plain, plain_tests = run(scene)
    m = monkeypatch
    m.setattr(astar, 'DEFER_STEP', step)
    m.setattr(astar, 'DEFER_LINES', lines)
    m.setattr(astar, 'NARROW_NODES', narrow)
    path, tests = run(scene)
    assert plain is not None and path is not None
    np.testing.assert_array_equal(path, plain)
    assert tests < plain_tests                        # and it did defer some


def test_a_narrowed_view_holds_the_nodes_within_the_bound():
    clear_caches()
    scene = lattice_field(300, 'boxes')
    rm = search_roadmap(scene)
    start, goal = np.asarray(scene.start), np.asarray(scene.goal)
    reach = np.hypot(*(rm.nodes - start).T) + np.hypot(*(rm.nodes - goal).T)
    index = np.argsort(reach, kind='stable')[:len(reach) // 2]
    view = astar.View(rm, index, reach[index])
    bound = float(reach[index[len(index) // 3]])
    view.narrow(bound)
    assert set(view.index.tolist()) == set(np.flatnonzero(reach <= bound).tolist())
    np.testing.assert_array_equal(view.member, np.isin(np.arange(len(reach)), view.index))
    # The tangent test within the narrowed part and beyond it make the whole view's.
    for u in index[:5].tolist():
        whole = rm.tangent_candidates(u, astar.View(rm, index))
        own = view.local[u] if view.local[u] < view.extent else None
        near = view.index[view.directions.compatible(rm.directions.node(u), own)]
        far = view.beyond(u, view.extent, rm)
        assert sorted(whole.tolist()) == sorted(near.tolist() + far.tolist())
    view.widen()
    np.testing.assert_array_equal(view.index, index)
