"""Scene files: the shipped scenes load, and every kind of bad file names file and field."""
import copy
import math
import pathlib
import re

from cfs_planner.core.scene import make_obstacle, Scene, SceneError
from cfs_planner.core.scene_file import (dump_scene, load_scene, load_scene_file,
                                         scene_file_from_dict, scene_from_dict, scene_to_dict)
import pytest
import shapely
from shapely.geometry import Point
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENES = ROOT / 'config' / 'scenes'
SHIPPED = sorted(SCENES.glob('*.yaml'))
# The seed paper's case-study scene file as it was handed over (a byte copy, in the repo).
SEED_SOURCE = ROOT / 'test' / 'data' / 'seed-scene.yaml'

EXPECTED = {'seed', 'u_trap', 'thin_walls', 'dense_field', 'nonconvex', 'maze', 'touching',
            'disc_robot'}


def seed_dict():
    return yaml.safe_load((SCENES / 'seed.yaml').read_text())


def test_every_expected_scene_is_shipped():
    assert EXPECTED <= {p.stem for p in SHIPPED}


def test_seed_file_matches_the_seed_and_loads_exactly():
    assert (SCENES / 'seed.yaml').read_bytes() == SEED_SOURCE.read_bytes()
    scene = load_scene(SCENES / 'seed.yaml')
    assert scene.name == 'seed'
    assert scene.frame_id == 'map'
    assert scene.start == (0.0, 0.0) and scene.goal == (10.0, 0.0)
    assert scene.bounds.as_list() == [0.0, 0.0, 10.0, 6.0]
    assert scene.robot_radius == 0.0
    assert [ob.id for ob in scene.obstacles] == [1, 2, 3, 4]
    # The seed's o1 is the trapezoid (2,0) (3,4) (4,4) (5,0): area (3 + 1) / 2 * 4 = 8.
    assert scene.obstacles[0].polygon.area == pytest.approx(8.0)
    assert scene.obstacles[1].polygon.area == pytest.approx(3.0)  # 2x2 square minus a notch
    assert not any(ob.repaired for ob in scene.obstacles)


@pytest.mark.parametrize('path', SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scene_loads_and_has_a_path(path):
    text = path.read_text()
    assert text.startswith('#'), f'{path.name} should open with a comment saying what it shows'
    scene = load_scene(path)
    assert scene.name == path.stem and scene.obstacles
    # Independent feasibility: start and goal lie in one component of the free space
    # (bounds shrunk by the radius minus obstacles grown by it, with a hair of margin so
    # touching obstacles really close their seam).
    r = scene.robot_radius
    b = scene.bounds
    inner = shapely.box(b.min_x + r, b.min_y + r, b.max_x - r, b.max_y - r)
    blocked = shapely.union_all([ob.polygon for ob in scene.obstacles]).buffer(r + 1e-3)
    free = inner.difference(blocked)
    parts = list(getattr(free, 'geoms', [free]))
    home = [i for i, part in enumerate(parts) if part.covers(Point(scene.start))]
    away = [i for i, part in enumerate(parts) if part.covers(Point(scene.goal))]
    assert home and home == away


def test_disc_robot_radius_closes_the_narrow_gap():
    scene = load_scene(SCENES / 'disc_robot.yaml')
    assert scene.robot_radius > 0
    # The first wall's gap (between obstacles 1 and 2) is narrower than the robot.
    gap = scene.obstacles[0].polygon.distance(scene.obstacles[1].polygon)
    assert 0 < gap < 2 * scene.robot_radius


def test_touching_scene_really_touches():
    scene = load_scene(SCENES / 'touching.yaml')
    polys = [ob.polygon for ob in scene.obstacles]
    touching_pairs = sum(1 for i, a in enumerate(polys) for b in polys[i + 1:] if a.touches(b))
    assert touching_pairs >= 3
    border = scene.bounds.polygon.exterior
    assert sum(1 for p in polys if p.intersects(border)) >= 3


def test_round_trip_dict_scene_dict(tmp_path):
    for path in SHIPPED:
        scene = load_scene(path)
        data = scene_to_dict(scene)
        again = scene_from_dict(copy.deepcopy(data), 'copy')
        assert again == scene
        assert scene_to_dict(again) == data
        for ob, raw in zip(scene.obstacles, yaml.safe_load(path.read_text())['obstacles']):
            original = make_obstacle(raw.get('id', 0), raw['points']).polygon
            assert ob.polygon.equals(original)
        out = tmp_path / path.name
        dump_scene(scene, out, comment=f'copy of {path.name}\nsecond line')
        assert out.read_text().startswith('# copy of')
        assert load_scene(out) == scene


def test_dump_quotes_strange_frame_ids(tmp_path):
    scene = load_scene(SCENES / 'seed.yaml').replace(frame_id='yes', name='a: b')
    dump_scene(scene, tmp_path / 'odd.yaml')
    again = load_scene(tmp_path / 'odd.yaml')
    assert again.frame_id == 'yes' and again.name == 'a: b'


def test_repaired_obstacle_cannot_be_written():
    bowtie = make_obstacle(7, [[0, 0], [1, 1], [1, 0], [0, 1]], repair=True)
    scene = Scene(load_scene(SCENES / 'seed.yaml').bounds, (0, 0), (10, 0), (bowtie,))
    with pytest.raises(SceneError, match='obstacle 7'):
        scene_to_dict(scene)


def test_optional_fields_and_default_ids():
    data = {'bounds': {'min': [0, 0], 'max': [4, 3]},
            'obstacles': [{'points': [[1, 1], [2, 1], [2, 2]]},
                          {'points': [[3, 0], [4, 0], [4, 1]]}]}
    static_map = scene_file_from_dict(data, 'map.yaml')
    assert static_map.start is None and static_map.goal is None
    assert static_map.robot_radius is None and static_map.frame_id is None
    assert [ob.id for ob in static_map.obstacles] == [1, 2]
    scene = static_map.to_scene(start=(0, 0), goal=(4, 3), robot_radius=0.1)
    assert scene.robot_radius == 0.1 and scene.frame_id == 'map' and scene.name == 'map'
    with pytest.raises(SceneError, match=r'^map\.yaml: start: missing field'):
        static_map.to_scene()
    assert scene_from_dict({**data, 'start': [0, 0], 'goal': [1, 0],
                            'obstacles': None}, 'x').obstacles == ()


def test_exponent_floats_and_repair_option(tmp_path):
    path = tmp_path / 'exp.yaml'
    path.write_text('bounds: {min: [0, 0], max: [1e1, 6E0]}\nstart: [0, 0]\ngoal: [1.0e1, 0]\n'
                    'obstacles:\n  - {points: [[2, 2], [3, 3], [3, 2], [2, 3]]}\n')
    with pytest.raises(SceneError, match=r'obstacles\[0\]\.points \(id 1\): polygon is not sim'):
        load_scene(path)
    scene = load_scene(path, repair=True)
    assert scene.bounds.max_x == 10.0 and scene.goal == (10.0, 0.0)
    assert scene.obstacles[0].repaired
    assert load_scene_file(path, repair=True).start == (0.0, 0.0)


def _set(path, value):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return change


def _drop(path):
    def change(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return change


BAD_DOCUMENTS = {
    'missing bounds': (_drop(['bounds']), 'bounds', 'missing field'),
    'missing bounds.max': (_drop(['bounds', 'max']), 'bounds.max', 'missing field'),
    'missing goal': (_drop(['goal']), 'goal', 'missing field'),
    'missing points': (_drop(['obstacles', 1, 'points']), r'obstacles\[1\]\.points',
                       'missing field'),
    'start is a string': (_set(['start'], 'origin'), 'start', 'expected \\[x, y\\]'),
    'start has three numbers': (_set(['start'], [0, 0, 0]), 'start', 'expected \\[x, y\\]'),
    'bounds.min not a pair': (_set(['bounds', 'min'], [0]), 'bounds.min', 'expected'),
    'bounds is a list': (_set(['bounds'], [0, 0, 10, 6]), 'bounds', 'expected a mapping'),
    'bounds inverted': (_set(['bounds', 'min'], [20, 0]), 'bounds', 'must be below'),
    'radius is a string': (_set(['robot_radius'], 'big'), 'robot_radius', 'expected a number'),
    'negative radius': (_set(['robot_radius'], -0.5), 'robot_radius', 'must be >= 0'),
    'NaN radius': (_set(['robot_radius'], math.nan), 'robot_radius', 'finite'),
    'NaN vertex': (_set(['obstacles', 2, 'points', 1], [math.nan, 2]),
                   r'obstacles\[2\]\.points\[1\]\[0\]', 'finite'),
    'infinite vertex': (_set(['obstacles', 0, 'points', 0, 1], math.inf),
                        r'obstacles\[0\]\.points\[0\]\[1\]', 'finite'),
    'huge vertex': (_set(['obstacles', 3, 'points', 2], [1e300, 1]),
                    r'obstacles\[3\]\.points\[2\]', 'not supported'),
    'boolean vertex': (_set(['obstacles', 3, 'points', 2], [True, 1]),
                       r'obstacles\[3\]\.points\[2\]\[0\]', 'boolean'),
    'points not a list': (_set(['obstacles', 1, 'points'], 5), r'obstacles\[1\]\.points',
                          'expected a list'),
    'two distinct vertices': (_set(['obstacles', 2, 'points'], [[5, 1], [6, 2], [5, 1]]),
                              r'obstacles\[2\]\.points \(id 3\)', '3 distinct'),
    'collinear': (_set(['obstacles', 2, 'points'], [[5, 1], [6, 2], [7, 3]]),
                  r'obstacles\[2\]\.points \(id 3\)', 'zero area'),
    'bow tie': (_set(['obstacles', 2, 'points'], [[5, 1], [6, 2], [5, 2], [6, 1]]),
                r'obstacles\[2\]\.points \(id 3\)', 'not simple'),
    'goal outside': (_set(['goal'], [11, 0]), 'goal', 'outside the bounds'),
    'start outside': (_set(['start'], [0, -0.1]), 'start', 'outside the bounds'),
    'unknown top key': (_set(['robot_raduis'], 0.2), 'robot_raduis',
                        'unknown key \\(did you mean robot_radius'),
    'unknown obstacle key': (_set(['obstacles', 0, 'vertices'], []),
                             r'obstacles\[0\]\.vertices', 'unknown key'),
    'unknown bounds key': (_set(['bounds', 'mid'], [1, 1]), 'bounds.mid', 'unknown key'),
    'id not an integer': (_set(['obstacles', 1, 'id'], 'two'), r'obstacles\[1\]\.id',
                          'expected an integer'),
    'id too large': (_set(['obstacles', 1, 'id'], 2 ** 40), r'obstacles\[1\]\.id',
                     'must fit in 32 bits'),
    'duplicate id': (_set(['obstacles', 3, 'id'], 1), r'obstacles\[3\]\.id',
                     r'already used by obstacles\[0\]'),
    'obstacles a mapping': (_set(['obstacles'], {'a': 1}), 'obstacles', 'expected a list'),
    'obstacle a list': (_set(['obstacles', 0], [[2, 0], [3, 4], [4, 4]]), r'obstacles\[0\]',
                        'expected a mapping'),
    'frame_id a number': (_set(['frame_id'], 3), 'frame_id', 'expected a non-empty string'),
}


@pytest.mark.parametrize('change, field, problem', BAD_DOCUMENTS.values(), ids=BAD_DOCUMENTS)
def test_bad_file_names_file_and_field(tmp_path, change, field, problem):
    data = seed_dict()
    change(data)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert '\n' not in message
    assert message.startswith(f'{path}: ')
    assert re.search(f'^{re.escape(str(path))}: {field}: .*{problem}', message), message


BAD_TEXTS = {
    'not yaml': ('bounds: {min: [0, 0], max: [1, 1]\nstart: [0, 0]\n', 'not valid YAML at line'),
    'tab indentation': ('bounds:\n\tmin: [0, 0]\n', 'not valid YAML'),
    'a list': ('- 1\n- 2\n', 'expected a mapping, got a list'),
    'a scalar': ('hello\n', 'expected a mapping, got a string'),
    'empty': ('# only a comment\n', 'the file is empty'),
    'duplicate key': ('start: [0, 0]\nstart: [1, 1]\n', "duplicate key 'start'"),
}


@pytest.mark.parametrize('text, problem', BAD_TEXTS.values(), ids=BAD_TEXTS)
def test_bad_text_names_the_file(tmp_path, text, problem):
    path = tmp_path / 'broken.yaml'
    path.write_text(text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert message.startswith(f'{path}: ') and problem in message and '\n' not in message


def test_unreadable_files(tmp_path):
    with pytest.raises(SceneError, match='cannot read the file'):
        load_scene(tmp_path / 'missing.yaml')
    with pytest.raises(SceneError, match='cannot read the file'):
        load_scene(tmp_path)
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00\x01')
    with pytest.raises(SceneError, match='not a text file'):
        load_scene(binary)


# ---- scene files on occupancy-grid maps --------------------------------------------------

MAP_SCENES = ROOT / 'config' / 'scenes' / 'maps'


def tiny_map(folder, name='room', rows=None, **keys):
    """Write a small map: an image (top row first), 0.5 m cells, origin (1, 2)."""
    import numpy as np
    from PIL import Image
    folder.mkdir(parents=True, exist_ok=True)
    pixels = rows if rows is not None else [
        [0, 0, 0, 0, 0, 0],
        [0, 254, 254, 254, 205, 0],
        [0, 254, 0, 254, 205, 0],
        [0, 254, 254, 254, 254, 0],
        [0, 0, 0, 0, 0, 0],
    ]
    Image.fromarray(np.array(pixels, dtype=np.uint8)).save(folder / f'{name}.pgm')
    values = {'image': f'{name}.pgm', 'resolution': 0.5, 'origin': [1.0, 2.0, 0.0],
              'negate': 0, 'occupied_thresh': 0.65, 'free_thresh': 0.1}
    values.update(keys)
    (folder / f'{name}.yaml').write_text(yaml.safe_dump(values))
    return folder / f'{name}.yaml'


def test_a_map_scene_takes_the_map_extent_and_its_cells_as_obstacles():
    scene_file = load_scene_file(MAP_SCENES / 'depot.yaml')
    assert pathlib.Path(scene_file.map_file).samefile(ROOT / 'maps' / 'depot.yaml')
    grid = scene_file.map_layer.grid
    assert scene_file.bounds == grid.extent
    assert scene_file.obstacles == () and len(scene_file.map_obstacles) > 100
    scene = scene_file.to_scene()
    assert scene.obstacles == scene_file.map_obstacles and scene.robot_radius == 0.2
    assert scene.name == 'depot'


def test_own_obstacles_add_to_the_map_and_map_ids_follow_them():
    scene_file = load_scene_file(MAP_SCENES / 'depot_boxes.yaml')
    own = [ob.id for ob in scene_file.obstacles]
    assert own == [1, 2]
    ids = [ob.id for ob in scene_file.to_scene().obstacles]
    assert sorted(ids) == list(range(1, len(ids) + 1))
    assert min(ob.id for ob in scene_file.map_obstacles) == 3


def test_the_map_path_is_relative_to_the_scene_folder(tmp_path, monkeypatch):
    tiny_map(tmp_path / 'maps')
    scenes = tmp_path / 'scenes'
    scenes.mkdir()
    (scenes / 's.yaml').write_text('map: ../maps/room.yaml\nstart: [2.0, 3.5]\n'
                                   'goal: [3.0, 3.5]\n')
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scene = load_scene(pathlib.Path('..') / 'scenes' / 's.yaml')
    assert scene.bounds.as_list() == [1.0, 2.0, 4.0, 4.5]
    # The image's pixel (row 2, col 2) is the lone black cell: grid row 2 (y 3 to 3.5).
    inner = shapely.box(2.0, 3.0, 2.5, 3.5)
    assert any(ob.polygon.covers(inner) for ob in scene.obstacles)


def test_unknown_cells_are_obstacles_unless_allowed(tmp_path):
    tiny_map(tmp_path)
    unknown = shapely.box(3.0, 3.0, 3.5, 4.0)   # image column 4, rows 1-2: grey 205
    for allow, blocked in ((False, True), (True, False)):
        (tmp_path / 's.yaml').write_text(f'map: room.yaml\nallow_unknown: {str(allow).lower()}\n'
                                         'start: [2.0, 2.75]\ngoal: [3.0, 2.75]\n')
        scene = load_scene(tmp_path / 's.yaml')
        covered = shapely.union_all([ob.polygon for ob in scene.obstacles]).covers(unknown)
        assert covered == blocked, allow


def test_bounds_given_with_a_map_win(tmp_path):
    tiny_map(tmp_path)
    (tmp_path / 's.yaml').write_text('map: room.yaml\nbounds: {min: [0, 0], max: [9, 9]}\n'
                                     'start: [2.0, 2.75]\ngoal: [8.0, 8.0]\n')
    assert load_scene(tmp_path / 's.yaml').bounds.as_list() == [0.0, 0.0, 9.0, 9.0]


BAD_MAP_SCENES = {
    'map missing': ('map: nowhere.yaml\n', ['map:', 'nowhere.yaml', 'no such file']),
    'map a folder': ('map: sub\n', ['map:', 'is a directory']),
    'map a number': ('map: 3\n', ['map:', 'expected the path']),
    'allow_unknown a string': ('map: room.yaml\nallow_unknown: maybe\n',
                               ['allow_unknown', 'true or false']),
    'allow_unknown without map': ('bounds: {min: [0, 0], max: [1, 1]}\nallow_unknown: true\n',
                                  ['allow_unknown', 'only', 'map']),
    'start outside the map': ('map: room.yaml\nstart: [0.5, 3]\ngoal: [2, 3]\n',
                              ['start', 'outside the bounds']),
    'no map and no bounds': ('start: [0.5, 3]\ngoal: [2, 3]\n', ['bounds', 'missing', 'map']),
    'map with a bad resolution': ('map: bad.yaml\n', ['s.yaml: map:', 'bad.yaml: resolution']),
}


@pytest.mark.parametrize('text,words', BAD_MAP_SCENES.values(), ids=BAD_MAP_SCENES)
def test_bad_map_scenes_name_the_scene_the_map_and_the_problem(tmp_path, text, words):
    tiny_map(tmp_path)
    tiny_map(tmp_path, 'bad', resolution='fine')
    (tmp_path / 'sub').mkdir()
    (tmp_path / 's.yaml').write_text(text)
    with pytest.raises(SceneError) as info:
        load_scene_file(tmp_path / 's.yaml')
    message = str(info.value)
    assert message.startswith(str(tmp_path / 's.yaml')) and '\n' not in message
    for word in words:
        assert word in message, message


def test_a_map_cache_converts_a_map_once_until_the_file_changes(tmp_path):
    import os
    from cfs_planner.core.maps.layer import MapCache
    map_path = tiny_map(tmp_path)
    for name in ('a', 'b'):
        (tmp_path / f'{name}.yaml').write_text('map: room.yaml\n')
    cache = MapCache()
    first = load_scene_file(tmp_path / 'a.yaml', maps=cache)
    second = load_scene_file(tmp_path / 'b.yaml', maps=cache)
    assert first.map_time_s > 0 and second.map_time_s == 0.0
    assert second.map_layer is first.map_layer
    # allow_unknown is another conversion of the same file.
    (tmp_path / 'c.yaml').write_text('map: room.yaml\nallow_unknown: true\n')
    assert load_scene_file(tmp_path / 'c.yaml', maps=cache).map_time_s > 0
    # A newer image is read again.
    image = tmp_path / 'room.pgm'
    stat = image.stat()
    os.utime(image, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10 ** 9))
    third = load_scene_file(tmp_path / 'b.yaml', maps=cache)
    assert third.map_time_s > 0 and third.map_layer is not first.map_layer
    assert map_path.exists()


@pytest.mark.parametrize('path', sorted(MAP_SCENES.glob('*.yaml')),
                         ids=[p.stem for p in sorted(MAP_SCENES.glob('*.yaml'))])
def test_shipped_map_scenes_load_with_start_and_goal_clear_of_the_exact_cells(path):
    import numpy as np
    assert path.read_text().startswith('#'), f'{path.name} should open with a comment'
    scene_file = load_scene_file(path)
    scene = scene_file.to_scene()
    grid = scene_file.map_layer.grid
    rows, cols = np.nonzero((grid.data >= 65) | (grid.data == -1))
    ox, oy = grid.origin
    res = grid.resolution
    for x, y in (scene.start, scene.goal):
        # Distance from the point to each blocked cell's square, cell by cell.
        dx = np.maximum(np.maximum(ox + cols * res - x, x - (ox + (cols + 1) * res)), 0)
        dy = np.maximum(np.maximum(oy + rows * res - y, y - (oy + (rows + 1) * res)), 0)
        assert np.hypot(dx, dy).min() > scene.robot_radius, (x, y)


@pytest.mark.parametrize('changes, field', [
    ((_set(['obstacles', 1, 'points'], [[5, 1], [6, 2], [5, 2], [6, 1]]),
      _set(['obstacles', 2, 'id'], 'two')), r'obstacles\[1\]\.points \(id 2\)'),
    ((_set(['obstacles', 2, 'id'], 1), _set(['obstacles', 3, 'points'], [[5, 1], [6, 2]])),
     r'obstacles\[2\]\.id'),
    ((_set(['obstacles', 1, 'points', 0], 'x'), _set(['obstacles', 0, 'points'],
                                                     [[5, 1], [6, 2], [7, 3]])),
     r'obstacles\[0\]\.points \(id 1\)'),
])
def test_the_first_bad_obstacle_in_the_file_is_named(tmp_path, changes, field):
    # The polygons are tested all at once, but the message names the first entry in error.
    data = seed_dict()
    for change in changes:
        change(data)
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(SceneError, match=f'^{re.escape(str(path))}: {field}: '):
        load_scene(path)
