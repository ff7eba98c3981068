"""The core's caches: bounded, least recently used out first, all forgotten by clear_caches."""
from cfs_planner.core import cache
import shapely


def test_a_bounded_cache_drops_the_least_recently_used_entry():
    c = cache.BoundedCache('test', 2)
    c.put('a', 1)
    c.put('b', 2)
    assert c.get('a') == 1          # 'a' is now the most recently used
    c.put('c', 3)
    assert c.get('b') is None and c.get('a') == 1 and c.get('c') == 3
    assert len(c) == 2


def test_get_or_build_builds_once_per_key():
    c = cache.BoundedCache('test', 4)
    built = []
    for _ in range(3):
        assert c.get_or_build('k', lambda: built.append(1) or 'value') == 'value'
    assert built == [1]


def test_check_once_checks_each_object_until_it_passes_and_not_an_equal_one():
    c = cache.BoundedCache('test', 4)
    checked = []

    def check(obj):
        checked.append(obj)
        if obj[0] == 'bad':
            raise ValueError('bad')

    good, bad = ('good',), ('bad',)
    for _ in range(2):
        try:
            c.check_once(bad, check)
        except ValueError:
            pass
        c.check_once(good, check)
    equal = tuple(x for x in good)          # equal to good, another object
    c.check_once(equal, check)
    assert checked == [bad, good, bad, equal]
    assert [o is equal for o in checked] == [False, False, False, True]


def test_clear_caches_forgets_every_registered_cache():
    mine = cache.bounded_cache('test registry', 4)
    mine.put('k', 'v')
    assert mine in cache.registered()
    cache.clear_caches()
    assert len(mine) == 0
    assert all(len(c) == 0 for c in cache.registered())


def test_wkb_keys_are_the_geometries_wkb_and_remembered_per_object():
    a = shapely.box(0, 0, 1, 1)
    b = shapely.Polygon([(0, 0), (2, 0), (0, 2)])
    same_as_a = shapely.box(0, 0, 1, 1)   # equal geometry, another object
    cache.clear_caches()
    keys = cache.wkb_keys([a, b, same_as_a])
    assert keys == [bytes(w) for w in shapely.to_wkb([a, b, same_as_a])]
    assert keys[0] == keys[2] and keys[0] != keys[1]
    assert len(cache._wkb_memo) == 3
    assert cache.wkb_keys([b, a]) == [keys[1], keys[0]]   # remembered, same bytes
    assert cache.wkb_keys([]) == []
    cache.clear_caches()
    assert len(cache._wkb_memo) == 0
    assert cache.wkb_keys([b]) == [keys[1]]


def test_get_or_build_many_builds_only_the_missing_values_in_one_call():
    c = cache.BoundedCache('test', 8)
    c.put('b', 'B')
    calls = []

    def build(missing):
        calls.append(list(missing))
        return [f'built {i}' for i in missing]

    assert c.get_or_build_many(['a', 'b', 'c'], build) == ['built 0', 'B', 'built 2']
    assert calls == [[0, 2]]
    assert c.get_or_build_many(['a', 'b', 'c'], build) == ['built 0', 'B', 'built 2']
    assert calls == [[0, 2]]          # all cached now: no call


def test_wkb_keys_of_a_list_seen_before_follow_its_objects():
    a, b = shapely.box(0, 0, 1, 1), shapely.box(2, 2, 3, 4)
    cache.clear_caches()
    first = cache.wkb_keys([a, b])
    assert cache.wkb_keys([a, b]) == first                     # the whole list remembered
    assert cache.wkb_keys([b, a]) == first[::-1]               # another order: its own
    c = shapely.box(5, 5, 6, 6)
    assert cache.wkb_keys([a, b, c]) == first + [bytes(shapely.to_wkb(c))]
    keys = cache.wkb_keys([a, b])
    keys.append(b'changed by the caller')
    assert cache.wkb_keys([a, b]) == first                     # a copy was handed out


def test_the_keys_are_shapely_to_wkb_for_every_kind_of_obstacle_geometry():
    """The option-free writer gives the bytes of shapely.to_wkb's defaults, kind by kind."""
    ring = shapely.box(0, 0, 4, 4).difference(shapely.box(1, 1, 2, 2))      # with a hole
    parts = shapely.MultiPolygon([shapely.box(0, 0, 1, 1), shapely.box(2, 2, 3, 4)])
    odd = shapely.Polygon([(0.1, -0.0), (1e6, 3.5), (-2.25, 7e-9)])
    geoms = [ring, parts, odd, shapely.Point(1.5, 2), shapely.LineString([(0, 0), (1, 2)])]
    cache.clear_caches()
    assert cache.wkb_keys(geoms) == [bytes(w) for w in shapely.to_wkb(geoms)]
    assert cache._to_wkb is not shapely.to_wkb          # the direct writer is in use
