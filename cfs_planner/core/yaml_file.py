"""
Reading the project's YAML files (scene files, map_server map files) with one safe loader.

The loader is PyYAML's safe loader with two fixes (:mod:`cfs_planner.core.yaml_loader`).
A document of plain ``key: value`` lines and ``- item`` lists, the form scene files and map
files take, is read line by line as JSON with the same result (:func:`_line_document`);
anything else goes to the loader, imported only then. Every problem raises
:class:`~cfs_planner.core.scene.SceneError` with one line naming the file.
No ROS here.
"""
import json
import os
import re
from typing import Any, Optional

from cfs_planner.core.scene import SceneError


def one_line(text) -> str:
    """Collapse whitespace and newlines, so that an error message stays on one line."""
    return ' '.join(str(text).split())


# What :func:`_line_document` takes: values of these characters only (no quotes, tags,
# anchors, escapes, tabs), a colon only before a space (YAML reads ``a:1`` in a flow as
# one scalar), and words, the plain scalars that are strings (or YAML 1.1's booleans and
# nulls), never numbers: a word begins with a letter, ``_`` or ``/`` where no digit, ``.``
# or ``_`` comes before it (``1e3`` stays a number, ``0x10`` or ``.5`` stay bad JSON and go
# to the loader). String methods where they do (a pattern costs a new process about 50 us
# to compile, and this module is imported by every one).
_FLOW_CHARACTERS = ('ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789'
                    '_.+-[]{},: /')
_WORD = re.compile(r'[A-Za-z_/][A-Za-z0-9_./-]*')
# YAML 1.1's plain booleans and nulls (PyYAML's resolver), as JSON's literals.
_LITERALS = dict.fromkeys(('yes', 'Yes', 'YES', 'true', 'True', 'TRUE', 'on', 'On', 'ON'),
                          'true')
_LITERALS.update(dict.fromkeys(('no', 'No', 'NO', 'false', 'False', 'FALSE', 'off', 'Off',
                                'OFF'), 'false'))
_LITERALS.update(dict.fromkeys(('null', 'Null', 'NULL'), 'null'))


class _NotPlain(Exception):
    """A line or value :func:`_line_document` leaves to the loader."""


def _word(match) -> str:
    word = match.group()
    at = match.start()
    if at and match.string[at - 1] in '0123456789._':
        return word                # inside a number or a word that is not one
    if len(word) > 1000:           # (YAML's simple keys end within 1024 characters)
        raise _NotPlain
    return _LITERALS.get(word) or '"' + word + '"'


def _mapping(pairs):
    out = dict(pairs)
    if len(out) != len(pairs):
        raise _NotPlain          # a repeated key: the loader's error names it
    return out


def _constant(name):
    raise _NotPlain              # JSON's NaN and Infinity are no YAML numbers


# The decoder's scanner itself: what JSONDecoder.decode does for text without surrounding
# whitespace (the values come stripped of spaces, the only whitespace they may have),
# without its two whitespace matches per value.
_SCAN = json.JSONDecoder(object_pairs_hook=_mapping, parse_constant=_constant).scan_once


def _value(text: str) -> Any:
    """Return one line's flow value or plain word or number, read as JSON."""
    if text.strip(_FLOW_CHARACTERS) or text.count(':') != text.count(': '):
        raise _NotPlain
    text = _WORD.sub(_word, text)
    try:
        value, end = _SCAN(text, 0)
    except (StopIteration, ValueError):
        raise _NotPlain from None
    if end != len(text):
        raise _NotPlain          # more than one value
    return value


def _line_document(text: str) -> Optional[dict]:
    """
    Read a document of ``key: value`` lines and ``- item`` lists the way YAML does, or None.

    A scene file is mostly such lines, each value a flow list or mapping of plain numbers
    and words, one per line: read as JSON (in C) they cost a fraction of PyYAML's nodes,
    marks and resolver calls, which were most of a cold command-line plan's file read.
    Only text whose every value YAML and JSON read alike is taken (the characters, words
    and numbers above, printable ASCII, no multi-line values, no repeated keys); anything
    else returns None and goes to the loader, errors included.
    """
    if not text.isascii() or not text.replace('\n', '').isprintable():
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
            line = line.rstrip(' ')
            if not line:
                continue
            if line[0] != ' ' and line[0] != '-':
                key, colon, value = line.partition(':')
                if not colon or not key.isidentifier() or value[:1] not in ('', ' ') \
                        or key in out or key in _LITERALS or items == []:
                    return None      # (items == []: a key with no value, or a mapping)
                if value:
                    out[key] = _value(value.lstrip(' '))
                    items = None
                else:
                    out[key] = items = []
                    indent = None
                continue
            body = line.lstrip(' ')
            if items is None or not body.startswith('- '):
                return None
            if indent is None:
                indent = len(line) - len(body)
            elif len(line) - len(body) != indent:
                return None
            items.append(_value(body[2:].lstrip(' ')))
    except _NotPlain:
        return None
    if not out or items == []:
        return None
    return out


def load_yaml_text(text: str) -> Any:
    """Parse YAML text with :class:`~cfs_planner.core.yaml_loader.SafeLoader`'s results."""
    data = _line_document(text)
    if data is not None:
        return data
    from cfs_planner.core.yaml_loader import load     # (PyYAML: imported when needed)
    return load(text)


def _read_bytes(path) -> bytes:
    """Return the whole content of the file ``path`` (raises OSError as open does)."""
    fd = os.open(path, os.O_RDONLY | getattr(os, 'O_CLOEXEC', 0))
    try:
        chunks = []
        while True:
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                return b''.join(chunks)
            chunks.append(chunk)
    finally:
        os.close(fd)


def read_yaml(path, expected: str) -> Any:
    """
    Read and parse one YAML file; raise SceneError naming the file.

    ``expected`` completes the message for an empty file ("expected a mapping with ...").
    """
    source = str(path)
    try:
        # Bytes, decoded at once (a text-mode file's layers cost more than reading a small
        # scene file); its newlines translated as text mode does. Through the descriptor:
        # a file object asks the system three more times (two fstat, one lseek) than these
        # reads, about a third of a cold plan's file read.
        text = _read_bytes(path).decode('utf-8')
    except OSError as err:
        raise SceneError(f'{source}: cannot read the file ({err.strerror or err})') from None
    except UnicodeDecodeError as err:
        raise SceneError(f'{source}: not a text file (not UTF-8 at byte {err.start})') from None
    if '\r' in text:
        text = text.replace('\r\n', '\n').replace('\r', '\n')
    data = _line_document(text)
    if data is None:
        from cfs_planner.core import yaml_loader      # (PyYAML: imported when needed)
        try:
            data = yaml_loader.load(text)
        except yaml_loader.YAMLError as err:
            mark = getattr(err, 'problem_mark', None) or getattr(err, 'context_mark', None)
            problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
            where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
            raise SceneError(one_line(f'{source}: not valid YAML{where}: {problem}')) from None
    if data is None:
        raise SceneError(f'{source}: the file is empty (expected {expected})')
    return data
