"""The all-pairs table of a small roadmap: the same optimum as the A*, from its second search."""
import os

from cfs_planner.core.cache import clear_caches
from cfs_planner.core.collision import CollisionChecker
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
from cfs_planner.core.scene_file import load_scene
from cfs_planner.core.search import all_pairs, astar
import numpy as np
from path_oracle import assert_path_free
import pytest
from search_helpers import length, search, search_roadmap
SCENES = os.path.join(os.path.dirname(__file__), '..', '..', 'config', 'scenes')


def free_points(scene, rng, count):
    checker = CollisionChecker(scene)
    b, out = scene.bounds, []
    while len(out) < count:
        p = (rng.uniform(b.min_x, b.max_x), rng.uniform(b.min_y, b.max_y))
        if checker.point_is_free(p):
            out.append(p)
    return out


def pairs_of(scene, rng, count):
    pts = free_points(scene, rng, 2 * count)
    return list(zip(pts[::2], pts[1::2]))


def a_star_only(scene, monkeypatch):
    with monkeypatch.context() as m:
        m.setattr(astar, 'table_for', lambda rm: None)
        return search(scene)


@pytest.mark.parametrize('name', ['seed', 'dense_field', 'maze', 'u_trap', 'thin_walls'])
def test_the_table_finds_the_lengths_the_a_star_finds(name, monkeypatch):
    scene = load_scene(os.path.join(SCENES, name + '.yaml'))
    rng = np.random.default_rng(7)
    clear_caches()
    search(scene)                                  # the roadmap's first search: A*
    assert search_roadmap(scene).table is None
    used = 0
    nodes = len(search_roadmap(scene).nodes)
    due = max(all_pairs.MIN_SEARCHES, nodes // all_pairs.NODES_PER_SEARCH)
    for start, goal in [(scene.start, scene.goal)] + pairs_of(scene, rng, 12):
        s = scene.replace(start=start, goal=goal)
        by_table = search(s)
        used += search_roadmap(s).table is not None
        by_a_star = a_star_only(s, monkeypatch)
        assert (by_table is None) == (by_a_star is None)
        if by_table is None:
            continue
        assert length(by_table) == pytest.approx(length(by_a_star), rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(by_table[0], start)
        np.testing.assert_allclose(by_table[-1], goal)
        assert_path_free(s, by_table)
    assert used == 13 - (due - 1)             # from the search after the due count on


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('radius', [0.0, 0.3])
def test_the_table_agrees_on_random_boxes_and_ends_near_obstacles(seed, radius, monkeypatch):
    # Ends drawn anywhere free: many lie within the search margin of an obstacle (legs
    # checked exactly, exit points), and some pairs have no path.
    rng = np.random.default_rng(seed)
    boxes = []
    for k in range(10):
        x, y = rng.uniform(1, 16), rng.uniform(1, 8)
        w, h = rng.uniform(0.3, 3), rng.uniform(0.3, 3)
        boxes.append(make_obstacle(k + 1, [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]))
    scene = Scene(Bounds(0, 0, 20, 10), (0.5, 0.5), (19.5, 9.5), tuple(boxes), radius)
    clear_caches()
    for start, goal in pairs_of(scene, rng, 10):
        s = scene.replace(start=start, goal=goal)
        by_table = search(s)
        by_a_star = a_star_only(s, monkeypatch)
        assert (by_table is None) == (by_a_star is None)
        if by_table is not None:
            assert length(by_table) == pytest.approx(length(by_a_star), rel=1e-9, abs=1e-9)
            assert_path_free(s, by_table)
    assert search_roadmap(scene).table is not None


def test_large_roadmaps_keep_the_a_star(monkeypatch):
    scene = load_scene(os.path.join(SCENES, 'dense_field.yaml'))
    monkeypatch.setattr(all_pairs, 'MAX_NODES', 3)
    clear_caches()
    calls = []
    real = astar._search
    monkeypatch.setattr(astar, '_search', lambda *a: calls.append(1) or real(*a))
    for _ in range(3):
        search(scene)
    assert search_roadmap(scene).table is None and len(calls) >= 3
