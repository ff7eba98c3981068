"""The padded piece arrays, their cache, the empty scene and the lazily built pieces."""
from cfs_planner.core.cache import clear_caches, wkb_keys
from cfs_planner.core.config import PlannerConfig
from cfs_planner.core.feasible_set import point_halfplanes, segment_halfplanes
from cfs_planner.core.geometry.decomposition import convex_decomposition
from cfs_planner.core.geometry.polygon import signed_area
from cfs_planner.core.obstacles import lazy as model_module
from cfs_planner.core.obstacles.lazy import LazyObstacleModel, PLAN_GROWTHS
from cfs_planner.core.obstacles.model import (build_obstacle_model, empty_model,
                                              pieces_as_polygons, plan_starts)
from cfs_planner.core.planner import plan
from cfs_planner.core.result import Status
from cfs_planner.core.scene import Bounds, make_obstacle, Scene
import numpy as np
from path_oracle import assert_path_free
import pytest
import shapely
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


@pytest.mark.parametrize('count, tiled, lazy',
                         [(4, False, False), (8, False, False), (9, False, True),
                          (3, True, True)])
def test_a_few_obstacles_get_the_whole_model_a_lazy_one_would_make(count, tiled, lazy):
    # A few untiled obstacles (the seed's and boxes, one of them a MultiPolygon) get the
    # model the lazy one makes whole at its first request: the same arrays and scale.
    clear_caches()
    obstacles = list(seed_scene().obstacles)
    obstacles.insert(1, make_obstacle(5, [(1, 5), (2, 5.5), (2, 5), (1, 5.5)],
                                      repair=True))    # a bow-tie: two parts
    k = 6
    while len(obstacles) < count:
        x = 0.5 + 0.6 * k
        obstacles.append(make_obstacle(k, [(x, 3.0), (x + 0.3, 3.0), (x + 0.3, 3.3)]))
        k += 1
    obstacles = obstacles[:count]
    if tiled:       # a round obstacle of more vertices than a tile holds
        circle = shapely.Point(8.5, 3.0).buffer(0.4, quad_segs=32)
        obstacles[-1] = make_obstacle(99, list(circle.exterior.coords))
    assert obstacles[1].polygon.geom_type == 'MultiPolygon'
    scene = Scene(Bounds(0, 0, 10, 6), (0, 0), (10, 0), tuple(obstacles))
    model = build_obstacle_model(scene, PlannerConfig())
    assert isinstance(model, LazyObstacleModel) is lazy
    keys = [(w, 'polygon', 0.0) for w in wkb_keys([ob.polygon for ob in obstacles])]
    clear_caches()
    made = LazyObstacleModel(tuple(obstacles), keys).full()
    whole = model.full() if lazy else model
    for name in ('vertices', 'counts', 'radii', 'owner', 'bbox'):
        np.testing.assert_array_equal(getattr(whole, name), getattr(made, name))
    assert whole.scale == made.scale and whole.num_pieces > count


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


def field(count=120, seed=3):
    """Return a field of separate boxes and L shapes, more than LAZY_UNITS obstacles."""
    rng = np.random.default_rng(seed)
    obs = []
    for k in range(count):
        r, c = divmod(k, 12)
        x, y = 1.0 + 2.0 * c + rng.uniform(0, 0.4), 1.0 + 2.0 * r + rng.uniform(0, 0.4)
        w, h = rng.uniform(0.4, 1.2), rng.uniform(0.4, 1.2)
        if k % 3:
            pts = [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]
        else:   # an L: two pieces
            pts = [(x, y), (x + w, y), (x + w, y + 0.3), (x + 0.3, y + 0.3), (x + 0.3, y + h),
                   (x, y + h)]
        obs.append(make_obstacle(k + 1, pts))
    return Scene(Bounds(0, 0, 26, 2.0 * (count // 12) + 2), (0.5, 0.5), (25.5, 3.5),
                 tuple(obs))


def pieces_by_owner(model, indices):
    return [(int(model.owner[p]), model.piece(p).tobytes()) for p in indices]


def test_lazy_model_near_a_path_gives_the_whole_models_half_planes():
    clear_caches()
    scene = field()
    lazy = build_obstacle_model(scene, PlannerConfig())
    assert isinstance(lazy, LazyObstacleModel) and lazy.num_units == 120
    path = np.array([[0.5, 0.5], [6.0, 2.5], [12.0, 3.0], [25.5, 3.5]])
    for reach in (0.3, 1.5):
        hp_lazy = segment_halfplanes(path, lazy, 0.1, reach)
        part = lazy.near(path, 0.1 + reach)
        assert lazy.num_decomposed < lazy.num_units      # only some obstacles decomposed
        clear_caches()
        whole = build_obstacle_model(scene, PlannerConfig()).full()
        hp_whole = segment_halfplanes(path, whole, 0.1, reach)
        # The same rows in the same order, from the same pieces.
        for name in ('segment', 'normal', 'offset', 'distance', 'penetrating'):
            np.testing.assert_array_equal(getattr(hp_lazy, name), getattr(hp_whole, name))
        assert pieces_by_owner(part, hp_lazy.piece) == pieces_by_owner(whole, hp_whole.piece)
        pts = point_halfplanes(path, lazy, 0.1, reach)
        ref = point_halfplanes(path, whole, 0.1, reach)
        np.testing.assert_array_equal(pts.offset, ref.offset)
        np.testing.assert_array_equal(pts.normal, ref.normal)
        clear_caches()
        lazy = build_obstacle_model(scene, PlannerConfig())


def test_lazy_model_reads_as_the_whole_model():
    clear_caches()
    scene = field()
    lazy = build_obstacle_model(scene, PlannerConfig())
    area = sum(g.area for g in pieces_as_polygons(lazy))     # decomposes everything
    assert lazy.num_decomposed == lazy.num_units
    assert area == pytest.approx(sum(ob.polygon.area for ob in scene.obstacles))
    # Every obstacle's own pieces (small ones are not tiled), each owned by it.
    assert lazy.num_pieces == sum(len(convex_decomposition(ob.polygon))
                                  for ob in scene.obstacles)
    assert set(lazy.owner.tolist()) == set(range(1, 121))
    assert lazy.near(np.zeros((2, 2)), 1.0) is lazy.full()


def _grow(lazy, k):
    x = 0.5 + 6.0 * (k % 4)
    y = 0.5 + 4.0 * (k // 4)
    return lazy.near(np.array([[x, y], [x + 4.0, y + 0.5]]), 0.5)


def test_lazy_model_grows_in_every_plan_by_what_it_needs(monkeypatch):
    monkeypatch.setattr(model_module, 'REST_VERTICES', 0)    # a large map's rest
    clear_caches()
    lazy = build_obstacle_model(field(), PlannerConfig())
    plan_starts(lazy)
    done = 0
    for k in range(3):    # three iterations of the first plan, each meeting new obstacles
        _grow(lazy, k)
        assert done < lazy.num_decomposed < lazy.num_units
        done = lazy.num_decomposed
    _grow(lazy, 0)        # nothing new: no growth
    assert lazy.num_decomposed == done
    plan_starts(lazy)     # a later plan: what is decomposed serves as it is ...
    _grow(lazy, 1)
    assert lazy.num_decomposed == done
    # ... and its need of new pieces adds those only.
    far = np.array([[24.0, 15.0], [24.5, 15.0]])
    part = lazy.near(far, 0.2)
    assert done < lazy.num_decomposed < lazy.num_units
    assert len(lazy.near(far, 0.2).owner) == len(part.owner)   # nothing new the second time


def test_a_grown_model_equals_the_model_assembled_at_once(monkeypatch):
    monkeypatch.setattr(model_module, 'REST_VERTICES', 0)
    clear_caches()
    scene = field()
    lazy = build_obstacle_model(scene, PlannerConfig())
    for k in (5, 0, 9, 2, 7, 1):      # growths out of unit order
        plan_starts(lazy)
        _grow(lazy, k)
    grown = lazy.near(np.array([[0.5, 0.5], [0.6, 0.5]]), 0.1)
    assert lazy.num_decomposed < lazy.num_units
    # The whole model, decomposed and assembled in one go from cold caches.
    clear_caches()
    whole = build_obstacle_model(scene, PlannerConfig()).full()
    # Its rows of the grown model's obstacles (none is tiled), in the same order, and
    # padded as assemble pads them.
    mine = np.isin(whole.owner, grown.owner)
    assert 0 < grown.num_pieces == np.count_nonzero(mine)
    width = grown.vertices.shape[1]
    assert width == grown.counts.max()
    for name in ('counts', 'radii', 'owner', 'bbox'):
        np.testing.assert_array_equal(getattr(grown, name), getattr(whole, name)[mine])
    np.testing.assert_array_equal(grown.vertices, whole.vertices[mine][:, :width])
    assert grown.scale == whole.scale
    # The rest added to it, it is the whole model.
    for name in ('vertices', 'counts', 'owner', 'bbox'):
        np.testing.assert_array_equal(getattr(lazy.full(), name), getattr(whole, name))


@pytest.mark.parametrize('grown_first, large', [(False, False), (True, False), (True, True)])
def test_a_model_of_added_obstacles_built_on_a_recent_one_is_the_model_made_whole(
        monkeypatch, grown_first, large):
    from cfs_planner.core.separation import piece_arrays
    monkeypatch.setattr(model_module, 'REST_VERTICES', 0)
    if large:     # the base's pieces too many to take (their tree): decomposed again
        monkeypatch.setattr(model_module, 'TREE_PIECES', 0)
    clear_caches()
    base_scene = field()
    base = build_obstacle_model(base_scene, PlannerConfig())
    if grown_first:        # the map's model partly decomposed, its arrays in use
        piece_arrays(_grow(base, 3))
    # A box dropped on the map (and its id the map's own plus one), then another.
    boxes = [make_obstacle(200, [(6.0, 2.2), (6.4, 2.2), (6.4, 2.6), (6.0, 2.6)]),
             make_obstacle(201, [(24.0, 14.0), (24.4, 14.0), (24.4, 15.5), (24.0, 15.5)])]
    scenes = [Scene(base_scene.bounds, base_scene.start, base_scene.goal,
                    base_scene.obstacles + tuple(boxes[:k + 1])) for k in range(2)]
    models = [build_obstacle_model(s, PlannerConfig()) for s in scenes]
    assert models[0].num_units == base.num_units + 1 == models[1].num_units - 1
    assert grown_first or base.num_decomposed == 0
    paths = [np.array([[0.5, 0.5], [6.2, 2.0], [12.0, 3.0], [25.5, 3.5]]),
             np.array([[20.0, 14.8], [26.0, 14.8]])]
    got = [[segment_halfplanes(p, m, 0.1, 0.4) for p in paths] for m in models]
    clear_caches()
    for s, mine in zip(scenes, got):
        whole = build_obstacle_model(s, PlannerConfig()).full()
        for k, (path, hp) in enumerate(zip(paths, mine)):
            ref = segment_halfplanes(path, whole, 0.1, 0.4)
            assert k or 200 in whole.owner[ref.piece]        # the first box is in reach
            for name in ('segment', 'normal', 'offset', 'distance', 'penetrating'):
                np.testing.assert_array_equal(getattr(hp, name), getattr(ref, name))
    assert np.isin(201, models[1].near(paths[1], 0.5).owner)


def test_lazy_model_growth_in_one_plan_is_bounded():
    clear_caches()
    lazy = build_obstacle_model(field(), PlannerConfig())
    for k in range(PLAN_GROWTHS):
        _grow(lazy, k)
    assert lazy.num_decomposed < lazy.num_units
    assert _grow(lazy, PLAN_GROWTHS) is lazy.full()


def test_large_obstacles_are_decomposed_by_tiles_that_cover_them():
    clear_caches()
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    wavy = np.c_[10 + (6 + 0.5 * np.sin(9 * t)) * np.cos(t), 10 + (6 + 0.5 * np.sin(9 * t))
                 * np.sin(t)]
    big = make_obstacle(1, wavy.tolist())
    small = [make_obstacle(k + 2, [(1 + k % 9 * 2, 0.5), (1.5 + k % 9 * 2, 0.5),
                                   (1.5 + k % 9 * 2, 1), (1 + k % 9 * 2, 1)])
             for k in range(70)]
    scene = Scene(Bounds(0, 0, 20, 20), (0.2, 0.2), (19.8, 19.8), (big,) + tuple(small))
    lazy = build_obstacle_model(scene, PlannerConfig())
    assert lazy.num_units > 71                              # the wavy disc is tiled
    part = lazy.near(np.array([[15.0, 10.0], [17.0, 10.0]]), 0.5)
    mine = [Polygon(part.piece(p)) for p in np.flatnonzero(part.owner == 1)]
    assert mine and shapely.union_all(mine).area < 0.5 * big.polygon.area
    whole = lazy.full()
    pieces = [Polygon(whole.piece(p)) for p in np.flatnonzero(whole.owner == 1)]
    union = shapely.union_all(pieces)
    assert union.symmetric_difference(big.polygon).area < 1e-9
    assert all(p.difference(big.polygon).area < 1e-12 for p in pieces)


def test_a_plan_across_a_lazily_decomposed_field_is_free():
    clear_caches()
    scene = field()
    result = plan(scene, PlannerConfig())
    assert result.status is Status.OK
    assert_path_free(scene, result.path)
    lazy = build_obstacle_model(scene, PlannerConfig())
    assert lazy.num_decomposed < lazy.num_units


def test_the_planner_counts_its_plans_on_a_lazy_model(monkeypatch):
    clear_caches()
    scene = field()
    first = plan(scene.replace(start=(0.5, 0.5), goal=(7.1, 5.0)))
    lazy = build_obstacle_model(scene, PlannerConfig())
    assert first.ok and 0 < lazy.num_decomposed < lazy.num_units      # near its path
    # A later plan elsewhere: the field's rest is small, so it is decomposed at once.
    later = plan(scene.replace(start=(25.5, 21.5), goal=(17.0, 16.0)))
    assert later.ok and lazy.num_decomposed == lazy.num_units
    # On a larger rest, the later plan takes what it needs only.
    monkeypatch.setattr(model_module, 'REST_VERTICES', 0)
    clear_caches()
    plan(scene.replace(start=(0.5, 0.5), goal=(7.1, 5.0)))
    lazy = build_obstacle_model(scene, PlannerConfig())
    done = lazy.num_decomposed
    later = plan(scene.replace(start=(25.5, 21.5), goal=(17.0, 16.0)))
    assert later.ok and done < lazy.num_decomposed < lazy.num_units
    assert_path_free(scene, later.path)


def test_only_the_first_later_growth_may_take_the_rest_at_once(monkeypatch):
    clear_caches()
    lazy = build_obstacle_model(field(), PlannerConfig())
    plan_starts(lazy)
    _grow(lazy, 0)
    # A threshold below the rest: the first later growth leaves it lazy ...
    monkeypatch.setattr(model_module, 'REST_VERTICES', 0)
    plan_starts(lazy)
    _grow(lazy, 1)
    done = lazy.num_decomposed
    assert done < lazy.num_units
    # ... and no later one takes it whole, however small the rest has become (one plan
    # would pay for all of it).
    monkeypatch.setattr(model_module, 'REST_VERTICES', 10 ** 9)
    plan_starts(lazy)
    _grow(lazy, 2)
    assert done < lazy.num_decomposed < lazy.num_units


def test_the_units_near_a_path_are_the_same_from_boxes_and_from_the_tree(monkeypatch):
    scene = field()
    rng = np.random.default_rng(7)
    paths = [np.cumsum(rng.uniform(-2.0, 3.0, (rng.integers(2, 9), 2)), axis=0) + 1.0
             for _ in range(12)]
    grown = {}
    for pairs in (0, model_module.BOX_PAIRS):     # 0: the tree always
        monkeypatch.setattr(model_module, 'BOX_PAIRS', pairs)
        clear_caches()
        lazy = build_obstacle_model(scene, PlannerConfig())
        plan_starts(lazy)
        grown[pairs] = [lazy.near(p, r).owner.copy() for p, r in zip(paths, (0.0, 0.4) * 6)]
        assert lazy.num_decomposed < lazy.num_units
    for a, b in zip(*grown.values()):
        np.testing.assert_array_equal(a, b)


def test_a_unit_whose_box_alone_is_in_reach_is_not_decomposed():
    clear_caches()
    # Field obstacles plus a wide L whose box holds the path's middle, its arms far away.
    ell = make_obstacle(500, [(4.0, 10.0), (20.0, 10.0), (20.0, 10.4), (4.4, 10.4),
                              (4.4, 21.0), (4.0, 21.0)])
    scene = field()
    scene = scene.replace(obstacles=scene.obstacles + (ell,))
    lazy = build_obstacle_model(scene, PlannerConfig())
    path = np.array([[8.0, 14.0], [12.0, 17.0], [16.0, 18.0]])
    part = lazy.near(path, 0.5)
    assert 500 not in part.owner.tolist()
    hp = segment_halfplanes(path, lazy, 0.1, 0.4)
    # Nearer its arm, it is.
    assert 500 in lazy.near(np.array([[4.8, 14.0], [5.2, 15.0]]), 0.5).owner.tolist()
    whole = lazy.full()
    ref = segment_halfplanes(path, whole, 0.1, 0.4)
    assert pieces_by_owner(part, hp.piece) == pieces_by_owner(whole, ref.piece)
    np.testing.assert_array_equal(hp.offset, ref.offset)


@pytest.mark.parametrize('seed', range(6))
def test_a_few_pieces_are_padded_as_the_general_form_pads_them(seed, monkeypatch):
    """The row-by-row form of assemble (a few pieces) against its index-array form, exactly."""
    from cfs_planner.core.obstacles import model as model_mod
    rng = np.random.default_rng(seed)
    for count in (1, 2, 5, model_mod.FEW_PIECES):
        pieces = [rng.normal(size=(int(rng.integers(1, 9)), 2)) * 10.0 ** rng.integers(-3, 4)
                  for _ in range(count)]
        pieces[0] = pieces[0].tolist()           # a list of pairs is taken as well
        radii = rng.uniform(0, 1, count).tolist()
        owners = rng.integers(0, 9, count).tolist()
        few = model_mod.assemble('polygon', pieces, radii, owners, 3.0)
        monkeypatch.setattr(model_mod, 'FEW_PIECES', 0)
        general = model_mod.assemble('polygon', pieces, radii, owners, 3.0)
        monkeypatch.undo()
        for name in ('vertices', 'counts', 'radii', 'owner', 'bbox'):
            a, b = getattr(few, name), getattr(general, name)
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), name
            assert not a.flags.writeable
        assert few.scale == general.scale == 3.0
