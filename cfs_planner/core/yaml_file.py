"""
Reading the project's YAML files (scene files, map_server map files) with one safe loader.

The loader is PyYAML's safe loader (libyaml's parser where PyYAML has it) with two fixes:
``1e3`` is a float (YAML 1.1 reads it as a string, which no user means), and a repeated key
is an error (usually a typo). A document of plain ``key: value`` lines and ``- item`` lists,
the form scene files take, is read line by line as JSON with the same result
(:func:`_line_document`); anything else goes to the loader. Every
problem raises :class:`~cfs_planner.core.scene.SceneError` with one line naming the file.
No ROS here.
"""
import json
import re
from typing import Any, Optional

from cfs_planner.core.scene import SceneError
import yaml


def one_line(text) -> str:
    """Collapse whitespace and newlines, so that an error message stays on one line."""
    return ' '.join(str(text).split())


# libyaml's parser when PyYAML has it (its wheels do): a scene file of a few hundred points
# parses in a tenth of the pure-Python parser's time (which was half a cold plan's cost).
_BASE = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class SafeLoader(_BASE):
    """Safe YAML with two fixes: ``1e3`` is a float, and a repeated key is an error."""

    def __init__(self, stream):
        self._plain_tags = {}   # a plain scalar's text -> its tag (see resolve)
        super().__init__(stream)

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    hash(key)
                except TypeError:
                    continue  # the base class reports unhashable keys
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f'duplicate key {key!r}', key_node.start_mark)
                seen[key] = True
        return super().construct_mapping(node, deep=deep)

    def resolve(self, kind, value, implicit):
        """Return the tag of a node; a plain scalar's, a function of its text, once per text."""
        # PyYAML runs a list of regular expressions per scalar (a scene file is mostly
        # numbers, the same few again and again); with no path resolvers a plain scalar's
        # tag depends on its text alone, any other node's on its kind alone. Remembered
        # per document (a new loader, a new memo), so every read costs what a new
        # process's does.
        if self.yaml_path_resolvers:
            return super().resolve(kind, value, implicit)
        if kind is yaml.ScalarNode:
            if not implicit[0]:
                return self.DEFAULT_SCALAR_TAG
            tag = self._plain_tags.get(value)
            if tag is None:
                tag = self._plain_tags[value] = super().resolve(kind, value, implicit)
            return tag
        if kind is yaml.SequenceNode:
            return self.DEFAULT_SEQUENCE_TAG
        if kind is yaml.MappingNode:
            return self.DEFAULT_MAPPING_TAG
        return super().resolve(kind, value, implicit)


# YAML 1.1 (PyYAML) reads 1e3 or 1E-3 as strings; accept them as the numbers users mean.
SafeLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?'
               r'|[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)'
               r'|\.[0-9_]+(?:[eE][-+]?[0-9]+)?'
               r'|[-+]?\.(?:inf|Inf|INF)'
               r'|\.(?:nan|NaN|NAN))$'),
    list('-+0123456789.'))


_MAP, _SEQ, _STR = ('tag:yaml.org,2002:map', 'tag:yaml.org,2002:seq',
                    'tag:yaml.org,2002:str')
_INT, _FLOAT = 'tag:yaml.org,2002:int', 'tag:yaml.org,2002:float'
_PLAIN_INT = re.compile(r'^[-+]?[1-9][0-9]*$|^0$')
_PLAIN_FLOAT = re.compile(r'^[-+]?[0-9]+(?:\.[0-9]*)?(?:[eE][-+]?[0-9]+)?$')


class _Unusual(Exception):
    """A node the plain builder leaves to PyYAML's constructor (tags, merge keys, aliases)."""


def _plain(node, loader, depth=0):
    """
    Build the Python value of a document of maps, lists, strings and plain numbers.

    Scene files are lists of coordinate pairs: PyYAML's constructor, in pure Python, costs
    as much as libyaml's whole parse there. Anything else (another tag, a merge key, a very
    deep document) raises :class:`_Unusual`, and the document goes to the constructor.
    """
    tag = node.tag
    if tag == _STR:
        return node.value
    if tag == _FLOAT and _PLAIN_FLOAT.match(node.value):
        return float(node.value)
    if tag == _INT and _PLAIN_INT.match(node.value):
        return int(node.value)
    if depth > 50:
        raise _Unusual
    if tag == _SEQ:
        out = []
        for item in node.value:
            # Plain numbers here, without a call each (most of a scene file).
            kind = item.tag
            if kind == _INT and _PLAIN_INT.match(item.value):
                out.append(int(item.value))
            elif kind == _FLOAT and _PLAIN_FLOAT.match(item.value):
                out.append(float(item.value))
            else:
                out.append(_plain(item, loader, depth + 1))
        return out
    if tag == _MAP:
        out = {}
        for key_node, value_node in node.value:
            if key_node.tag != _STR or key_node.value == '<<':
                raise _Unusual
            key = key_node.value
            if key in out:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
            out[key] = _plain(value_node, loader, depth + 1)
        return out
    if isinstance(node, yaml.ScalarNode) and tag in loader.yaml_constructors and tag not in (
            _INT, _FLOAT):
        return loader.construct_object(node)   # null, bool: no state, no aliases
    raise _Unusual


# The line form of a scene or map file that :func:`_line_document` reads as JSON.
_KEY_LINE = re.compile(r'([A-Za-z_][A-Za-z0-9_]*):(?: +(.*))?$')
_ITEM_LINE = re.compile(r'( *)- +(.*)')
# The characters such a line's value may have (no quotes, tags, anchors, escapes, tabs),
# a colon only before a space (YAML reads ``a:1`` in a flow as one scalar), and its words:
# the plain scalars that are strings (or YAML 1.1's booleans and nulls), never numbers: a
# word begins with a letter, ``_`` or ``/`` where no digit, ``.`` or ``_`` comes before it
# (``1e3`` stays a number, ``0x10`` or ``.5`` stay bad JSON and go to the loader).
_FLOW_TEXT = re.compile(r'[A-Za-z0-9_.+\-\[\]{},: /]*')
_BAD_COLON = re.compile(r':(?! )')
_WORD = re.compile(r'[A-Za-z_/][A-Za-z0-9_./-]*')
# YAML 1.1's plain booleans and nulls (PyYAML's resolver), as JSON's literals.
_LITERALS = dict.fromkeys(('yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'),
                          'true')
_LITERALS.update(dict.fromkeys(('no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off',
                                'OFF'), 'false'))
_LITERALS.update(dict.fromkeys(('null', 'Null', 'NULL'), 'null'))
_UNPRINTABLE = re.compile(r'[\x00-\x09\x0b-\x1f\x7f]')


def _word(match) -> str:
    word = match.group()
    at = match.start()
    if at and match.string[at - 1] in '0123456789._':
        return word                # inside a number or a word that is not one
    if len(word) > 1000:           # (YAML's simple keys end within 1024 characters)
        raise _Unusual
    return _LITERALS.get(word) or '"' + word + '"'


def _mapping(pairs):
    out = dict(pairs)
    if len(out) != len(pairs):
        raise _Unusual           # a repeated key: PyYAML's error names it
    return out


def _constant(name):
    raise _Unusual               # JSON's NaN and Infinity are no YAML numbers


_JSON = json.JSONDecoder(object_pairs_hook=_mapping, parse_constant=_constant)


def _value(text: str) -> Any:
    """Return one line's flow value or plain word or number, read as JSON."""
    if not _FLOW_TEXT.fullmatch(text) or _BAD_COLON.search(text):
        raise _Unusual
    try:
        return _JSON.decode(_WORD.sub(_word, text))
    except ValueError:
        raise _Unusual from None


def _line_document(text: str) -> Optional[dict]:
    """
    Read a document of ``key: value`` lines and ``- item`` lists the way YAML does, or None.

    A scene file is mostly such lines, each value a flow list or mapping of plain numbers
    and words, one per line: read as JSON (in C) they cost a fraction of PyYAML's nodes,
    marks and resolver calls, which were most of a cold command-line plan's file read.
    Only text whose every value YAML and JSON read alike is taken (the characters, words
    and numbers above, ASCII, no tabs, no quotes, no multi-line values, no repeated
    keys); anything else returns None and goes to the loader, errors included.
    """
    if not text.isascii() or _UNPRINTABLE.search(text):
        return None
    out = {}
    items = None         # the list the current key's ``- item`` lines go to
    indent = None
    try:
        for line in text.split('\n'):
            at = line.find('#')
            if at >= 0:
                if at and line[at - 1] != ' ':
                    return None
                line = line[:at]
            if not line.strip():
                continue
            match = _KEY_LINE.match(line)
            if match is not None:
                if items == []:
                    return None          # a key with no value (null) or a nested mapping
                key, value = match.groups()
                value = value and value.rstrip(' ')
                if key in out or key in _LITERALS:
                    return None
                if value:
                    out[key] = _value(value)
                    items = None
                else:
                    out[key] = items = []
                    indent = None
                continue
            match = _ITEM_LINE.match(line)
            if match is None or items is None:
                return None
            if indent is None:
                indent = match.group(1)
            elif match.group(1) != indent:
                return None
            items.append(_value(match.group(2).rstrip(' ')))
    except _Unusual:
        return None
    if not out or items == []:
        return None
    return out


def load_yaml_text(text: str) -> Any:
    """Parse YAML text with :class:`SafeLoader` (raises yaml.YAMLError)."""
    data = _line_document(text)
    if data is not None:
        return data
    return _load(text)


def _load(text: str) -> Any:
    """Parse YAML text with :class:`SafeLoader` itself (the general form)."""
    loader = SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            return _plain(node, loader)
        except _Unusual:
            return loader.construct_document(node)
    finally:
        loader.dispose()


def read_yaml(path, expected: str) -> Any:
    """
    Read and parse one YAML file; raise SceneError naming the file.

    ``expected`` completes the message for an empty file ("expected a mapping with ...").
    """
    source = str(path)
    try:
        # Bytes, decoded at once (a text-mode file's layers cost more than reading a small
        # scene file); its newlines translated as text mode does.
        with open(path, 'rb', buffering=0) as handle:
            text = handle.readall().decode('utf-8')
    except OSError as err:
        raise SceneError(f'{source}: cannot read the file ({err.strerror or err})') from None
    except UnicodeDecodeError as err:
        raise SceneError(f'{source}: not a text file (not UTF-8 at byte {err.start})') from None
    if '\r' in text:
        text = text.replace('\r\n', '\n').replace('\r', '\n')
    try:
        data = load_yaml_text(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None) or getattr(err, 'context_mark', None)
        problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
        where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        raise SceneError(one_line(f'{source}: not valid YAML{where}: {problem}')) from None
    if data is None:
        raise SceneError(f'{source}: the file is empty (expected {expected})')
    return data
