"""map_server map files: the pixel rule, the y flip, image formats, and every bad file."""
import pathlib

from cfs_planner.core.maps.map_file import load_map
from cfs_planner.core.scene import SceneError
import numpy as np
from PIL import Image
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
MAPS = ROOT / 'maps'

MAP_YAML = """\
image: {image}
mode: {mode}
resolution: {resolution}
origin: [{ox}, {oy}, 0.0]
negate: {negate}
occupied_thresh: {occupied}
free_thresh: {free}
"""


def write_map(folder, pixels, name='m', suffix='.pgm', mode='trinary', negate=0,
              occupied=0.65, free=0.25, resolution=0.5, origin=(1.0, -2.0), image_mode=None):
    """Write an image and its YAML; ``pixels`` is in image order (top row first)."""
    array = np.asarray(pixels, dtype=np.uint8)
    image = Image.fromarray(array, image_mode) if image_mode else Image.fromarray(array)
    image.save(folder / f'{name}{suffix}')
    path = folder / f'{name}.yaml'
    path.write_text(MAP_YAML.format(image=f'{name}{suffix}', mode=mode, resolution=resolution,
                                    ox=origin[0], oy=origin[1], negate=negate,
                                    occupied=occupied, free=free))
    return path


def test_trinary_values_and_the_y_flip(tmp_path):
    # Top image row: black (occupied), white (free); bottom row: grey 205 (unknown: p = 0.196
    # between free 0.1 and occupied 0.65), and 254 (free).
    path = write_map(tmp_path, [[0, 255], [205, 254]], free=0.1)
    grid = load_map(path)
    # Row 0 of the grid is the LOWEST y: the image's bottom row.
    assert grid.data.tolist() == [[-1, 0], [100, 0]]
    assert grid.data.dtype == np.int8
    assert grid.resolution == 0.5 and grid.origin == (1.0, -2.0)
    assert grid.extent.as_list() == [1.0, -2.0, 2.0, -1.0]
    assert grid.cell_of((1.2, -1.1)) == (1, 0)    # the image's top-left pixel: occupied
    assert grid.data[grid.cell_of((1.2, -1.1))] == 100
    assert grid.source == str(path)


def test_thresholds_are_strict_on_both_sides(tmp_path):
    # p = (255 - v) / 255. v = 89: p = 0.651 > 0.65 occupied; v = 90: p = 0.647 unknown;
    # v = 192: p = 0.247 < 0.25 free; v = 191: p = 0.251 unknown.
    path = write_map(tmp_path, [[89, 90, 191, 192]])
    assert load_map(path).data.tolist() == [[100, -1, -1, 0]]


def test_negate_swaps_black_and_white(tmp_path):
    path = write_map(tmp_path, [[0, 255, 128]], negate=1)
    # With negate p = v / 255: black is free, white occupied, 128 (p = 0.502) unknown.
    assert load_map(path).data.tolist() == [[0, 100, -1]]


def test_scale_mode_maps_the_band_between_the_thresholds_linearly(tmp_path):
    # free 0.2, occupied 0.8: p = 0.5 lies halfway, so 50; p = 0.9 occupied; p = 0.1 free.
    values = [round(255 * (1 - p)) for p in (0.5, 0.9, 0.1, 0.35)]
    path = write_map(tmp_path, [values], mode='scale', free=0.2, occupied=0.8)
    data = load_map(path).data.tolist()[0]
    p = [1 - v / 255 for v in values]
    assert data[1:3] == [100, 0]
    assert data[0] == round((p[0] - 0.2) / 0.6 * 100) and 45 <= data[0] <= 55
    assert data[3] == round((p[3] - 0.2) / 0.6 * 100)


def test_raw_mode_takes_the_pixel_values(tmp_path):
    path = write_map(tmp_path, [[0, 37, 100, 101, 255]], mode='raw')
    assert load_map(path).data.tolist() == [[0, 37, 100, -1, -1]]


def test_pgm_with_a_comment_line_in_its_header(tmp_path):
    (tmp_path / 'c.pgm').write_bytes(b'P5\n# CREATOR: a map saver\n3 2\n255\n'
                                     + bytes([0, 255, 205, 254, 0, 0]))
    (tmp_path / 'c.yaml').write_text(MAP_YAML.format(image='c.pgm', mode='trinary',
                                                     resolution=0.1, ox=0, oy=0, negate=0,
                                                     occupied=0.65, free=0.196))
    grid = load_map(tmp_path / 'c.yaml')
    assert grid.data.tolist() == [[0, 100, 100], [100, 0, -1]]


def test_png_grey_and_colour_are_read_alike(tmp_path):
    grey = [[0, 255, 205]]
    colour = [[[0, 0, 0], [255, 255, 255], [205, 205, 205]]]
    a = load_map(write_map(tmp_path, grey, name='g', suffix='.png', free=0.1))
    b = load_map(write_map(tmp_path, colour, name='c', suffix='.png', free=0.1))
    assert a.data.tolist() == b.data.tolist() == [[100, 0, -1]]


def test_colour_channels_are_averaged(tmp_path):
    # (255 + 0 + 0) / 3 = 85: p = 0.667 > 0.65 occupied; (255 + 255 + 0) / 3 = 170:
    # p = 0.333 unknown; pure green counts as much as pure red.
    pixels = [[[255, 0, 0], [255, 255, 0], [0, 255, 0]]]
    grid = load_map(write_map(tmp_path, pixels, suffix='.png'))
    assert grid.data.tolist() == [[100, -1, 100]]


def test_trinary_averages_alpha_in_and_scale_makes_transparent_unknown(tmp_path):
    # White, half transparent: trinary (as map_server) averages the alpha in:
    # (255 * 3 + 127) / 4 = 223: p = 0.125 < 0.25 free. In scale mode it is unknown.
    pixels = [[[255, 255, 255, 127], [0, 0, 0, 255]]]
    trinary = load_map(write_map(tmp_path, pixels, name='t', suffix='.png'))
    scale = load_map(write_map(tmp_path, pixels, name='s', suffix='.png', mode='scale'))
    assert trinary.data.tolist() == [[0, 100]]
    assert scale.data.tolist() == [[-1, 100]]


def test_the_image_path_is_relative_to_the_yaml_folder(tmp_path, monkeypatch):
    folder = tmp_path / 'deep' / 'er'
    folder.mkdir(parents=True)
    path = write_map(folder, [[0]])
    monkeypatch.chdir(tmp_path)
    assert load_map(pathlib.Path('deep/er') / path.name).data.tolist() == [[100]]


def test_missing_optional_keys_take_map_server_defaults(tmp_path):
    Image.fromarray(np.array([[0, 255]], dtype=np.uint8)).save(tmp_path / 'd.pgm')
    (tmp_path / 'd.yaml').write_text('image: d.pgm\nresolution: 5e-2\norigin: [0, 0, 0]\n'
                                     'occupied_thresh: 0.65\nfree_thresh: 0.2\n')
    grid = load_map(tmp_path / 'd.yaml')   # no negate, no mode: 0 and trinary
    assert grid.data.tolist() == [[100, 0]] and grid.resolution == 0.05


@pytest.mark.parametrize('name,shape,resolution,extent', [
    ('depot', (307, 604), 0.05, [0.0, 0.0, 30.2, 15.35]),
    ('warehouse', (1674, 1006), 0.03, [-15.1, -25.0, 15.08, 25.22]),
    ('tb3_sandbox', (384, 384), 0.05, [-10.0, -10.0, 9.2, 9.2]),
    ('100by100_20', (2000, 2000), 0.05, [0.0, 0.0, 100.0, 100.0]),
])
def test_shipped_maps_load(name, shape, resolution, extent):
    grid = load_map(MAPS / f'{name}.yaml')
    assert grid.data.shape == shape and grid.resolution == resolution
    assert grid.extent.as_list() == pytest.approx(extent)
    assert set(np.unique(grid.data)) <= {-1, 0, 100}
    assert (grid.data == 100).any() and (grid.data == 0).any()


def test_shipped_warehouse_has_unknown_racks_and_100by100_is_negated():
    warehouse = load_map(MAPS / 'warehouse.yaml')
    assert (warehouse.data == -1).sum() > 100000
    field = load_map(MAPS / '100by100_20.yaml')
    # negate: 1 and mostly black pixels: the field is mostly free.
    assert 0.6 < (field.data == 0).mean() < 0.95


def good_yaml(**changes):
    keys = {'image': 'm.pgm', 'resolution': '0.05', 'origin': '[0.0, 0.0, 0.0]',
            'negate': '0', 'occupied_thresh': '0.65', 'free_thresh': '0.25'}
    keys.update(changes)
    return ''.join(f'{k}: {v}\n' for k, v in keys.items() if v is not None)


BAD_YAML = [
    ('resolution missing', good_yaml(resolution=None), ['resolution', 'missing']),
    ('resolution zero', good_yaml(resolution='0'), ['resolution', '> 0']),
    ('resolution negative', good_yaml(resolution='-0.05'), ['resolution', '> 0']),
    ('resolution text', good_yaml(resolution='fine'), ['resolution', 'expected a number']),
    ('resolution nan', good_yaml(resolution='.nan'), ['resolution', 'finite']),
    ('thresholds equal', good_yaml(free_thresh='0.65'), ['occupied_thresh', 'free_thresh']),
    ('thresholds swapped', good_yaml(occupied_thresh='0.2'),
     ['occupied_thresh', 'above', 'free_thresh']),
    ('threshold above 1', good_yaml(occupied_thresh='1.5'), ['occupied_thresh']),
    ('threshold missing', good_yaml(free_thresh=None), ['free_thresh', 'missing']),
    ('origin two numbers', good_yaml(origin='[0.0, 0.0]'), ['origin', 'three numbers']),
    ('origin four numbers', good_yaml(origin='[0, 0, 0, 0]'), ['origin', 'three numbers']),
    ('origin text', good_yaml(origin='here'), ['origin', 'three numbers']),
    ('origin missing', good_yaml(origin=None), ['origin', 'three numbers']),
    ('origin yaw', good_yaml(origin='[0.0, 0.0, 0.5]'), ['origin', 'yaw', 'not supported']),
    ('image missing key', good_yaml(image=None), ['image', 'missing']),
    ('image not a name', good_yaml(image='[1, 2]'), ['image', 'expected a file name']),
    ('negate 2', good_yaml(negate='2'), ['negate', '0 or 1']),
    ('mode unknown', good_yaml(mode='fancy'), ['mode', 'trinary', 'scale', 'raw']),
    ('not yaml', 'image: [m.pgm\nresolution: 0.05\n', ['not valid YAML']),
    ('not a mapping', '- image\n- m.pgm\n', ['expected a map_server map']),
    ('empty', '', ['empty']),
    ('duplicate key', good_yaml() + 'resolution: 0.1\n', ['duplicate key']),
]


@pytest.mark.parametrize('case,text,words', BAD_YAML, ids=[c[0] for c in BAD_YAML])
def test_bad_map_yaml_names_the_file_and_the_problem(tmp_path, case, text, words):
    Image.fromarray(np.zeros((2, 2), dtype=np.uint8)).save(tmp_path / 'm.pgm')
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(SceneError) as info:
        load_map(path)
    message = str(info.value)
    assert '\n' not in message and message.startswith(str(path))
    for word in words:
        assert word in message, message


def test_map_yaml_that_does_not_exist(tmp_path):
    with pytest.raises(SceneError, match='cannot read the file'):
        load_map(tmp_path / 'nowhere.yaml')


def test_image_missing(tmp_path):
    (tmp_path / 'm.yaml').write_text(good_yaml(image='gone.pgm'))
    with pytest.raises(SceneError, match=r'm\.yaml: image .*gone\.pgm: no such file'):
        load_map(tmp_path / 'm.yaml')


def test_image_that_is_not_an_image(tmp_path):
    (tmp_path / 'm.pgm').write_text('this is text, not a picture\n')
    (tmp_path / 'm.yaml').write_text(good_yaml())
    with pytest.raises(SceneError, match=r'm\.pgm: not an image'):
        load_map(tmp_path / 'm.yaml')


def test_image_that_is_a_folder(tmp_path):
    (tmp_path / 'm.pgm').mkdir()
    (tmp_path / 'm.yaml').write_text(good_yaml())
    with pytest.raises(SceneError, match=r'm\.pgm: '):
        load_map(tmp_path / 'm.yaml')


@pytest.mark.parametrize('suffix', ['.pgm', '.png'])
def test_truncated_image(tmp_path, suffix):
    rng = np.random.default_rng(3)
    Image.fromarray(rng.integers(0, 256, (64, 64), dtype=np.uint8)).save(tmp_path / f'f{suffix}')
    whole = (tmp_path / f'f{suffix}').read_bytes()
    (tmp_path / f'm{suffix}').write_bytes(whole[:len(whole) // 2])
    (tmp_path / 'm.yaml').write_text(good_yaml(image=f'm{suffix}'))
    with pytest.raises(SceneError) as info:
        load_map(tmp_path / 'm.yaml')
    message = str(info.value)
    assert f'm{suffix}' in message and 'cannot read the image' in message, message
    assert '\n' not in message
