"""The project's YAML reading: the plain builder gives what PyYAML's constructor gives."""
import glob
import math
import os
import subprocess
import sys

from cfs_planner.core import yaml_file, yaml_loader
from cfs_planner.core.scene import SceneError
import numpy as np
import pytest
import yaml

ROOT = os.path.join(os.path.dirname(__file__), '..', '..')

DOCUMENTS = [
    'a: 1\nb: [1.5, 2e3, -3, 0x10, 1_000, .inf, -.nan, ~, true, off, "x", 2001-12-14]\n',
    'x: &a [1, 2]\ny: *a\n',
    '- 1\n- [2, {3: 4}]\n',
    'a: !!str 12\nb: !!float 3\n',
    'a: 012\nb: 0o17\nc: +12\nd: 1.\ne: 190:20:30\nf: -0\ng: 1e3\nh: 1E-3\ni: 0.5e-2\n',
    'obstacles:\n  - {id: 1, points: [[0, 0], [1, 0.5], [-2.25, 3e-1]]}\n',
    'nested: ' + '[' * 60 + '1' + ']' * 60 + '\n',
    'empty_map: {}\nempty_list: []\nnull_value:\nquoted: "1.5"\n',
]


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _shipped():
    names = []
    for pattern in ('config/scenes/*.yaml', 'maps/*.yaml', 'test/data/*.yaml'):
        names += sorted(glob.glob(os.path.join(ROOT, pattern)))
    return names


@pytest.mark.parametrize('text', DOCUMENTS + [open(p).read() for p in _shipped()])
def test_values_equal_pyyaml_constructor(text):
    expected = yaml.load(text, Loader=yaml_loader.SafeLoader)  # noqa: S506
    assert _same(yaml_file.load_yaml_text(text), expected)


def test_shipped_files_are_found():
    assert len(_shipped()) >= 10


@pytest.mark.parametrize('text, problem', [
    ('a: 1\na: 2\n', "duplicate key 'a'"),
    ('outer:\n  inner: 1\n  inner: 2\n', "duplicate key 'inner'"),
    ('{1: a, 1: b}', 'duplicate key 1'),
    ('x: !foo 1\n', "tag '!foo'"),
    ('a: [1\n', 'flow sequence'),
    ('? [1, 2]\n: 3\n', 'unhashable key'),
])
def test_errors_are_kept(text, problem):
    with pytest.raises(yaml.YAMLError) as err:
        yaml_file.load_yaml_text(text)
    assert problem in str(err.value)


def test_empty_document_is_none():
    assert yaml_file.load_yaml_text('# only a comment\n') is None
    assert yaml_file.load_yaml_text('') is None


SCALARS = ['1', '1.5', '1e3', '-2E-3', '0x10', '012', 'yes', 'Off', 'null', '~', '', 'x',
           '2001-12-14', '.inf', '-.nan', '<<', '=', '190:20:30', '1_000', '+12', 'a' * 40]


@pytest.mark.parametrize('implicit', [(True, False), (False, True), (False, False)])
def test_scalar_tags_are_pyyamls_from_the_first_text_to_the_repeat(implicit):
    # The tags are remembered per text: asked twice, each is what PyYAML's resolver gives.
    loader = yaml_loader.SafeLoader('')
    try:
        for _ in range(2):
            for text in SCALARS:
                expected = yaml.resolver.BaseResolver.resolve(
                    loader, yaml.ScalarNode, text, implicit)
                assert loader.resolve(yaml.ScalarNode, text, implicit) == expected, text
    finally:
        loader.dispose()


def test_collection_tags_are_pyyamls():
    loader = yaml_loader.SafeLoader('')
    try:
        for kind in (yaml.SequenceNode, yaml.MappingNode):
            for implicit in (True, False):
                expected = yaml.resolver.BaseResolver.resolve(loader, kind, None, implicit)
                assert loader.resolve(kind, None, implicit) == expected
    finally:
        loader.dispose()


def test_each_document_resolves_its_scalars_afresh():
    # Tags are remembered per loader: a second document starts with none of the first's.
    first = yaml_loader.SafeLoader('')
    first.resolve(yaml.ScalarNode, '12', (True, False))
    second = yaml_loader.SafeLoader('')
    try:
        assert '12' in first._plain_tags and not second._plain_tags
    finally:
        first.dispose()
        second.dispose()


@pytest.mark.parametrize('newline', [b'\r\n', b'\r'])
def test_a_file_with_other_newlines_reads_as_in_text_mode(tmp_path, newline):
    body = b'# a comment\na: [1, 2]\nb: |\n  two\n  lines\nc: {x: 1.5}\n'
    path = tmp_path / 'other.yaml'
    path.write_bytes(body.replace(b'\n', newline))
    with open(path, encoding='utf-8') as handle:     # text mode: universal newlines
        expected = yaml_file.load_yaml_text(handle.read())
    assert expected == {'a': [1, 2], 'b': 'two\nlines\n', 'c': {'x': 1.5}}
    assert yaml_file.read_yaml(path, 'a mapping') == expected


def test_a_file_not_in_utf8_is_refused_at_its_byte(tmp_path):
    path = tmp_path / 'latin.yaml'
    path.write_bytes(b'a: 1\nb: caf\xe9\n')
    with pytest.raises(SceneError, match=r'latin.yaml: not a text file \(not UTF-8 at byte 11\)'):
        yaml_file.read_yaml(path, 'a mapping')


# Pieces of documents for the line reader: scalars YAML reads as numbers, strings, booleans,
# nulls or not at all, keys (repeated, special), and characters that break the line form.
LINE_SCALARS = ['1', '-0', '0', '17', '-3', '1.5', '-0.0', '0.000000', '1e3', '1E-3', '2e+2',
                '1.5e3', 'true', 'True', 'yes', 'Off', 'ON', 'no', 'y', 'n', 'null', 'Null',
                'map', 'a-b', 'a.b', 'x_1', '_x', 'e3', '/x/y.pgm', '1e400']
ODD_SCALARS = ['.5', '1.', '0x10', '012', '1_000', '+1', '1:30', '2001-12-14', 'NaN',
               'Infinity', '-Infinity', 'inf', '.inf', '-.inf', '.nan', '~', '../m.yaml',
               'a b', 'a:b', 'a#b', '<<', '=', "'q'", '"q"', '!!str 1', '&a 1', '*a', '-',
               '- 1', 'é', 'a' * 1030]
LINE_KEYS = ['a', 'b', 'points', 'id', 'x_y', 'bounds', 'obstacles', 'c', 'd', 'e']
ODD_KEYS = ['yes', 'on', '1', 'a b', '<<', 'null', 'a:']
NOISE = list('[]{},: #\t-"\'&*!?|>%@`\\') + ['\n', '  ', ': ', ' #', '\x07', '\ufeff']


def _pick(rng, usual, odd):
    return str(rng.choice(odd if rng.random() < 0.05 else usual))


def _flow(rng, depth=0):
    roll = rng.random()
    if depth < 3 and roll < 0.25:
        return '[' + ', '.join(_flow(rng, depth + 1) for _ in range(rng.integers(0, 4))) + ']'
    if depth < 3 and roll < 0.4:
        colon = ':' if rng.random() < 0.1 else ': '      # ``a:1`` is one scalar in YAML
        pairs = [f'{_pick(rng, LINE_KEYS, ODD_KEYS)}{colon}{_flow(rng, depth + 1)}'
                 for _ in range(rng.integers(0, 3))]
        return '{' + ', '.join(pairs) + '}'
    return _pick(rng, LINE_SCALARS, ODD_SCALARS)


def _document(rng):
    lines = []
    for _ in range(rng.integers(1, 6)):
        roll = rng.random()
        if roll < 0.1:
            lines.append(rng.choice(['# a comment', '', '   ', '---', '...', '%YAML 1.1']))
        elif roll < 0.3:
            indent = ' ' * int(rng.choice([0, 2, 4]))
            lines.append(f'{_pick(rng, LINE_KEYS, ODD_KEYS)}:')
            lines += [f'{indent}- {_flow(rng)}' for _ in range(rng.integers(0, 3))]
        else:
            comment = ' # why' if rng.random() < 0.2 else ''
            lines.append(f'{_pick(rng, LINE_KEYS, ODD_KEYS)}: {_flow(rng)}{comment}')
    text = '\n'.join(lines) + '\n'
    if rng.random() < 0.2:              # break it somewhere
        at = int(rng.integers(0, len(text) + 1))
        text = text[:at] + str(rng.choice(NOISE)) + text[at:]
    return text


def test_the_line_reader_reads_what_the_loader_reads_or_leaves_it_to_the_loader():
    rng = np.random.default_rng(12)
    taken = refused = 0
    for _ in range(3000):
        text = _document(rng)
        fast = yaml_file._line_document(text)
        try:
            expected = yaml_loader.load(text)
        except yaml.YAMLError:
            assert fast is None, text
            refused += 1
            continue
        if fast is not None:
            assert _same(fast, expected), text
            taken += 1
    assert taken > 300 and refused > 300, (taken, refused)


def test_the_shipped_scene_files_are_read_by_the_line_reader():
    scenes = sorted(glob.glob(os.path.join(ROOT, 'config/scenes/*.yaml')))
    assert scenes
    for path in scenes:
        with open(path) as handle:
            text = handle.read()
        assert _same(yaml_file._line_document(text), yaml_loader.load(text)), path


def test_a_plain_scene_file_is_read_without_importing_pyyaml():
    # PyYAML's import costs a new process about 10 ms: a command line that reads only
    # plain files should not pay it. (A new interpreter: this one has imported it.)
    code = ('import sys; from cfs_planner.core.scene_file import load_scene; '
            f'load_scene({os.path.join(ROOT, "config/scenes/seed.yaml")!r}); '
            "print('yaml' in sys.modules)")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, env={**os.environ, 'PYTHONPATH': ROOT})
    assert out.stdout.strip() == 'False'


def test_a_file_longer_than_one_read_is_read_whole(tmp_path):
    """Several reads of the descriptor (64 KiB each) make the whole text, in order."""
    from cfs_planner.core.yaml_file import read_yaml
    rows = [f'  - {{id: {k}, points: [[{k}, 0], [{k}.5, 1], [{k}, 1]]}}' for k in range(6000)]
    path = tmp_path / 'long.yaml'
    path.write_text('bounds: {min: [0, 0], max: [6000, 2]}\nobstacles:\n' + '\n'.join(rows))
    assert path.stat().st_size > 3 * (1 << 16)
    data = read_yaml(path, 'a mapping')
    assert len(data['obstacles']) == 6000
    assert data['obstacles'][-1] == {'id': 5999, 'points': [[5999, 0], [5999.5, 1], [5999, 1]]}
