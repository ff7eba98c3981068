"""
The project's YAML loader: PyYAML's safe loader with two fixes, and a plain builder.

``1e3`` is a float (YAML 1.1 reads it as a string, which no user means), and a repeated key
is an error (usually a typo). :mod:`cfs_planner.core.yaml_file` reads most files without it
(their lines as JSON) and imports this module, and PyYAML, only for the others: importing
PyYAML costs a new process about 10 ms, three times a cold plan of the seed scene.
No ROS here.
"""
import re
from typing import Any

import yaml

YAMLError = yaml.YAMLError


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


def load(text: str) -> Any:
    """Parse YAML text with :class:`SafeLoader` (raises yaml.YAMLError)."""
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
