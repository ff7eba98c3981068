"""The A*'s deferred edges: the same paths as testing every edge at expansion, fewer tests."""
from cfs_planner.benchmark.dense_fields import lattice_field
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.search import astar, tangency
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


def test_a_search_by_reach_finds_the_full_searchs_path_with_fewer_tangent_tests(monkeypatch):
    scene = wall_field()
    tested = []
    compatible = tangency.NodeDirections.compatible

    def counted(self, node, own):
        tested.append(len(self))
        return compatible(self, node, own)

    monkeypatch.setattr(tangency.NodeDirections, 'compatible', counted)
    runs = {}
    for name, narrow, full in (('full', 10 ** 9, 0.0), ('by reach', 100, astar.ELLIPSE_FULL)):
        with monkeypatch.context() as m:
            m.setattr(astar, 'NARROW_NODES', narrow)   # 100: by reach from the first round
            m.setattr(astar, 'ELLIPSE_FULL', full)     # 0: the whole graph at once
            del tested[:]
            path, _ = run(scene)
            runs[name] = path, sum(tested)
    (full, full_tests), (by_reach, tests) = runs['full'], runs['by reach']
    assert full is not None and by_reach is not None
    length = [float(np.sum(np.hypot(*np.diff(p, axis=0).T))) for p in (full, by_reach)]
    assert length[1] == pytest.approx(length[0], rel=1e-9, abs=1e-9)
    straight = float(np.hypot(*np.subtract(scene.goal, scene.start)))
    assert length[0] > 1.05 * straight                 # the wall forces a detour
    assert len(search_roadmap(scene).nodes) > 100
    assert tests < full_tests


def test_a_view_by_reach_tests_tangents_in_slices_that_make_the_whole_test():
    clear_caches()
    scene = lattice_field(300, 'boxes')
    rm = search_roadmap(scene)
    start, goal = np.asarray(scene.start), np.asarray(scene.goal)
    reach = np.hypot(*(rm.nodes - start).T) + np.hypot(*(rm.nodes - goal).T)
    index = np.argsort(reach, kind='stable')[:len(reach) // 2]
    view = astar.View(rm, index, reach[index])
    bounds = [float(reach[index[len(index) // 3]]), float(reach[index[0]]) - 1.0,
              float(reach[index[-1]])]
    for bound, cut in zip(bounds, view.extents(bounds)):
        assert set(index[:cut].tolist()) == set(index[reach[index] <= bound].tolist())
    assert view.extents(bounds[1:]).tolist() == [0, len(index)]
    # Slices of the order, in two or three parts, give the whole view's tangent test.
    plain = astar.View(rm, index)
    third = len(index) // 3
    for u in index[:5].tolist() + [int(np.argmax(reach))]:   # the last one not in the view
        whole = sorted(rm.tangent_candidates(u, plain).tolist())
        parts = [view.between(u, a, b, rm) for a, b in ((0, third), (third, len(index)))]
        assert sorted(np.concatenate(parts).tolist()) == whole
        parts = [view.between(u, a, b, rm)
                 for a, b in ((0, 1), (1, third), (third, 2 * third), (2 * third, len(index)))]
        assert sorted(np.concatenate(parts).tolist()) == whole
        assert u not in whole
