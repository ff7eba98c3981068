"""Cutting a small obstacle out of a large free space locally gives the boolean difference."""
from cfs_planner.core.geometry import region
import numpy as np
import pytest
import shapely


@pytest.fixture(autouse=True)
def local_always(monkeypatch):
    # The small free spaces here would otherwise go to shapely.difference directly.
    monkeypatch.setattr(region, 'LOCAL_MIN_VERTICES', 0)


def free_space():
    """Return a 20 x 10 room: two holes, a U-shaped one, a wall block on the outer ring."""
    room = shapely.box(0, 0, 20, 10)
    holes = [shapely.box(2, 2, 4, 4), shapely.box(5, 2, 7, 4),
             shapely.Polygon([(10, 2), (14, 2), (14, 6), (13, 6), (13, 3), (11, 3), (11, 6),
                              (10, 6)]),
             shapely.box(16, 0, 18, 4)]          # touches the outer ring: part of it
    return shapely.difference(room, shapely.union_all(holes))


CUTS = {
    'inside, touching nothing': shapely.box(8, 7, 9, 8),
    'across one hole': shapely.box(3.5, 3.5, 4.5, 4.5),
    'bridging two holes': shapely.box(3.5, 2.5, 5.5, 3.5),
    'over a whole hole': shapely.box(1.5, 1.5, 4.5, 4.5),
    'closing the U into a pocket': shapely.box(10.5, 5.5, 13.5, 6.5),
    'across the outer ring': shapely.box(8, 9.5, 9, 10.5),
    'on the wall block': shapely.box(15.5, 3.5, 16.5, 4.5),
    'splitting a corridor': shapely.box(18.5, 1, 19, 2).union(shapely.box(17.5, 1, 20.5, 2)),
    'outside the room': shapely.box(30, 30, 31, 31),
}


def same_region(a, b):
    return shapely.symmetric_difference(a, b).area <= 1e-9 * max(b.area, 1.0)


@pytest.mark.parametrize('name', sorted(CUTS))
def test_a_local_cut_equals_the_boolean_difference(name):
    free, cut = free_space(), CUTS[name]
    local = region.minus_local(free, cut)
    exact = shapely.difference(free, cut)
    assert shapely.is_valid(local)
    assert same_region(local, exact)
    assert len(shapely.get_parts(local)) == len(shapely.get_parts(exact))
    assert (shapely.get_num_interior_rings(shapely.get_parts(local)).sum()
            == shapely.get_num_interior_rings(shapely.get_parts(exact)).sum())


def test_the_corridor_cut_splits_the_free_space_into_two_parts():
    # The case where a wrong answer (one part) would let the search claim a way through.
    local = region.minus_local(free_space(), CUTS['splitting a corridor'])
    assert len(shapely.get_parts(local)) == 2


@pytest.mark.parametrize('seed', range(25))
def test_random_cuts_of_a_field_equal_the_boolean_difference(seed):
    rng = np.random.default_rng(seed)
    boxes = []
    for _ in range(30):
        x, y = rng.uniform(0, 19), rng.uniform(0, 9)
        boxes.append(shapely.box(x, y, x + rng.uniform(0.2, 1.5), y + rng.uniform(0.2, 1.5)))
    free = shapely.difference(shapely.box(0, 0, 20, 10), shapely.union_all(boxes))
    for _ in range(4):
        c = rng.uniform(0, 20), rng.uniform(0, 10)
        cut = shapely.Point(c).buffer(rng.uniform(0.2, 1.2), quad_segs=4)
        free_next = region.minus_local(free, cut)
        exact = shapely.difference(free, cut)
        assert shapely.is_valid(free_next)
        assert same_region(free_next, exact)
        assert len(shapely.get_parts(free_next)) == len(shapely.get_parts(exact))
        free = free_next                   # cuts on cuts, as replans after several boxes


def test_tiled_parts_keep_small_polygons_and_cover_large_ones_in_order():
    star = shapely.Point(10, 5).buffer(3, quad_segs=64)            # 257 vertices: tiled
    polys = [shapely.box(0, 0, 1, 1), star, shapely.box(2, 2, 3, 3), star.buffer(0.5)]
    parts, owner = region.tiled_parts(polys)
    assert len(parts) == len(owner) and np.all(np.diff(owner) >= 0)
    assert list(np.unique(owner)) == [0, 1, 2, 3]
    assert parts[owner == 0][0] is polys[0] and parts[owner == 2][0] is polys[2]
    for k in (1, 3):
        mine = parts[owner == k]
        assert len(mine) > 1
        assert same_region(shapely.union_all(mine), polys[k])
