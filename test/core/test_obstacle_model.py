"""The padded piece arrays, their cache and the empty scene."""
from cfs_planner.core.cache import clear_caches
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.geometry.polygon import signed_area
from cfs_planner.core.obstacles.model import build_obstacle_model, empty_model, pieces_as_polygons
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
import numpy as np
import pytest
from shapely.geometry import Polygon

SEED = [
    (1, [(2, 0), (3, 4), (4, 4), (5, 0), (2, 0)]),
    (2, [(6, 4), (7, 5), (6, 6), (8, 6), (8, 4), (6, 4)]),
    (3, [(5, 1), (5, 2), (6, 2), (6, 1), (5, 1)]),
    (4, [(7, 1), (7, 2), (8, 2), (8, 1), (7, 1)]),
]


def seed_scene():
    return Scene(Bounds(0, 0, 10, 6), (0, 0), (10, 0),
                 tuple(make_obstacle(i, p) for i, p in SEED))


def test_polygon_model_shapes_padding_and_owner():
    clear_caches()
    model = build_obstacle_model(seed_scene(), PlannerConfig())
    assert model.kind == 'polygon'
    p = model.num_pieces
    assert p == 5  # obstacle 2 is non-convex: two pieces
    assert model.vertices.shape == (p, 4, 2)
    assert model.counts.shape == (p,) and model.radii.shape == (p,)
    assert np.all(model.radii == 0)
    assert sorted(model.owner.tolist()) == [1, 2, 2, 3, 4]
    for k in range(p):
        c = model.counts[k]
        ring = model.vertices[k, :c]
        assert signed_area(ring) > 0
        assert np.all(model.vertices[k, c:] == ring[-1])  # padded with the last vertex
        assert np.allclose(model.bbox[k], [*ring.min(0), *ring.max(0)])
    area = sum(g.area for g in pieces_as_polygons(model))
    assert area == pytest.approx(sum(ob.polygon.area for ob in seed_scene().obstacles))
    with pytest.raises(ValueError):
        model.vertices[0, 0, 0] = 1.0  # read-only, shared through the cache


def test_cache_reuses_unchanged_obstacles():
    clear_caches()
    scene = seed_scene()
    a = build_obstacle_model(scene, PlannerConfig())
    assert build_obstacle_model(scene, PlannerConfig()) is a
    moved = scene.replace(obstacles=scene.obstacles[:3] + (
        make_obstacle(4, [(7, 1), (7, 2.5), (8, 2.5), (8, 1)]),))
    b = build_obstacle_model(moved, PlannerConfig())
    assert b is not a
    assert b.num_pieces == a.num_pieces
    last = b.piece(int(np.flatnonzero(b.owner == 4)[0]))
    assert last[:, 1].max() == 2.5


def test_empty_scene_has_correct_shapes():
    scene = Scene(Bounds(0, 0, 1, 1), (0, 0), (1, 1))
    model = build_obstacle_model(scene, PlannerConfig())
    assert model.vertices.shape[0] == 0 and model.vertices.shape[2] == 2
    assert model.counts.shape == (0,) and model.radii.shape == (0,)
    assert model.owner.shape == (0,) and model.bbox.shape == (0, 4)
    assert pieces_as_polygons(model) == []
    assert empty_model('circle').kind == 'circle'


def test_non_convex_obstacle_pieces_cover_it():
    ob = make_obstacle(9, [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)])
    scene = Scene(Bounds(-1, -1, 4, 4), (-1, -1), (4, 4), (ob,))
    model = build_obstacle_model(scene, PlannerConfig())
    union = Polygon()
    for g in pieces_as_polygons(model):
        union = union.union(g)
    assert union.symmetric_difference(ob.polygon).area < 1e-9
    assert set(model.owner.tolist()) == {9}
