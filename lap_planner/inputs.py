"""Bounded, confined reading of user files (robot configurations, contours, programs).

Every file the planner reads comes through :func:`read_text`: it must be a regular file
(no FIFO, device or directory), of bounded size, and, where ``roots`` are given (the node
fixes them at start-up), resolve to a path inside one of them after following symlinks.
Errors name the field and the path, never the file's contents. YAML goes through
:func:`parse_yaml`: safe types only, duplicate keys refused, aliases and nesting bounded
(a 1 KB alias bomb must not take seconds and gigabytes).
"""
import os
import stat
from pathlib import Path

import yaml
from yaml.composer import Composer
from yaml.constructor import SafeConstructor
from yaml.resolver import Resolver

from .errors import ConfigError

try:
    from yaml.cyaml import CParser
except ImportError:      # PyYAML built without libyaml: the pure-Python parser (~8x slower)
    CParser = None

MAX_CONFIG_BYTES = 1 << 20        # robot configuration / job file: 1 MiB
MAX_CONTOUR_BYTES = 64 << 20      # part programs: 64 MiB
MAX_CSV_CONTOUR_BYTES = 16 << 20  # a CSV contour: 16 MiB (100 000 rows of 7 numbers)
MAX_YAML_CONTOUR_BYTES = 2 << 20  # a YAML contour: 2 MiB, 50 000 values (larger: CSV)
MAX_YAML_DEPTH = 32
MAX_YAML_ALIASES = 100
MAX_YAML_NODES = 50_000           # ~0.5-1 s of composing; a 5 000-point YAML contour


def resolve_inside(path, roots, field):
    """``path`` resolved (symlinks followed); with ``roots``, it must lie inside one of them.

    Relative paths are taken relative to the first root when roots are given."""
    if not isinstance(path, (str, os.PathLike)) or str(path) == '':
        raise ConfigError(field, 'must be a non-empty path')
    if '\x00' in str(path):
        raise ConfigError(field, 'path contains a NUL character')
    p = Path(path).expanduser()
    if roots:
        roots = [Path(r).resolve() for r in roots]
        if not p.is_absolute():
            p = roots[0] / p
    try:
        p = p.resolve()
    except (OSError, RuntimeError) as exc:
        raise ConfigError(field, f'cannot resolve {path}: {exc}') from None
    if roots and not any(p == r or r in p.parents for r in roots):
        raise ConfigError(field, f'{path} lies outside the allowed directories '
                          f'({", ".join(str(r) for r in roots)})')
    return p


def read_text(path, field, max_bytes=MAX_CONFIG_BYTES, roots=None):
    """The text of a regular file of at most ``max_bytes`` bytes, as UTF-8."""
    p = resolve_inside(path, roots, field)
    try:
        # resolved already; O_NONBLOCK: opening a FIFO must not wait for a writer
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK)
    except FileNotFoundError:
        raise ConfigError(field, f'file not found: {path}') from None
    except OSError as exc:
        raise ConfigError(field, f'cannot open {path}: {exc.strerror or exc}') from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ConfigError(field, f'{path} is not a regular file')
        if info.st_size > max_bytes:
            raise ConfigError(field, f'{path} is {info.st_size} bytes, more than the limit '
                              f'of {max_bytes} bytes')
        with os.fdopen(fd, 'rb', closefd=False) as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(field, f'cannot read {path}: {exc.strerror or exc}') from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise ConfigError(field, f'{path} grew beyond the limit of {max_bytes} bytes')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(field, f'{path} is not UTF-8 text (byte {exc.start})') from None


class _Bounds:
    """Composer and constructor hooks that refuse duplicate keys and bound aliases, depth
    and node count (the composer is PyYAML's Python one, so the bounds hold whichever
    parser produces the events)."""

    _aliases = 0
    _nodes = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                raise yaml.YAMLError(f'more than {MAX_YAML_ALIASES} aliases')
        self._nodes += 1
        if self._nodes > MAX_YAML_NODES:
            raise yaml.YAMLError(f'more than {MAX_YAML_NODES} values (large tables: CSV)')
        depth = getattr(self, '_depth', 0) + 1
        if depth > MAX_YAML_DEPTH:
            raise yaml.YAMLError(f'nested deeper than {MAX_YAML_DEPTH} levels')
        self._depth = depth
        try:
            return super().compose_node(parent, index)
        finally:
            self._depth = depth - 1

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue        # '<<': merged keys may be overridden (flatten_mapping)
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
            except TypeError:
                raise yaml.YAMLError(f'line {key_node.start_mark.line + 1}: '
                                     'a mapping key must be a plain value') from None
            if duplicate:
                raise yaml.YAMLError(f'line {key_node.start_mark.line + 1}: duplicate key '
                                     f'{key!r}')
            seen.add(key)
        return super().construct_mapping(node, deep)


class _BoundedLoader(_Bounds, yaml.SafeLoader):
    """Pure-Python SafeLoader with the bounds of :class:`_Bounds`."""


if CParser is not None:
    class _FastBoundedLoader(_Bounds, Composer, CParser, SafeConstructor, Resolver):
        """libyaml's parser (events in C, ~9x faster than the Python scanner: 1.3 MB of
        numbers in 1.0 s instead of 9 s) under the Python composer and safe constructor,
        so the bounds of :class:`_Bounds` apply unchanged."""

        def __init__(self, stream):
            CParser.__init__(self, stream)
            Composer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)
else:       # pragma: no cover
    _FastBoundedLoader = _BoundedLoader


def _check_expanded_size(data):
    """Aliases share objects, so a few of them can stand for billions of values once a
    consumer walks the data (the "billion laughs"): count the values as walked."""
    budget = MAX_YAML_NODES
    stack = [data]
    while stack:
        item = stack.pop()
        budget -= 1
        if budget < 0:
            raise yaml.YAMLError(f'more than {MAX_YAML_NODES} values once aliases are expanded')
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)


def _prescan(text):
    """Count nodes, aliases and depth from libyaml's events alone before anything is composed
    in Python: refusing a document of too many values then costs ~8 us per value in C
    instead of ~50 us in the composer (300 000 values: 0.4 s instead of 2.4 s, measured)."""
    if CParser is None:     # pragma: no cover - the bounded composer checks the same
        return
    parser = CParser(text)
    nodes = aliases = depth = 0
    try:
        while parser.check_event():
            event = parser.get_event()
            if isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent, yaml.SequenceStartEvent,
                                  yaml.MappingStartEvent)):
                nodes += 1
                if nodes > MAX_YAML_NODES:
                    raise yaml.YAMLError(f'more than {MAX_YAML_NODES} values (large tables: '
                                         'CSV)')
            if isinstance(event, yaml.AliasEvent):
                aliases += 1
                if aliases > MAX_YAML_ALIASES:
                    raise yaml.YAMLError(f'more than {MAX_YAML_ALIASES} aliases')
            elif isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise yaml.YAMLError(f'nested deeper than {MAX_YAML_DEPTH} levels')
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                depth -= 1
    finally:
        parser.dispose()


def parse_yaml(text, field, name='input'):
    """Parse YAML text with :class:`_FastBoundedLoader` (after :func:`_prescan`); every
    problem a ConfigError."""
    try:
        _prescan(text)
        loader = _FastBoundedLoader(text)
        try:
            data = loader.get_single_data()
        finally:
            loader.dispose()
        _check_expanded_size(data)
        return data
    except (yaml.YAMLError, RecursionError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else 'syntax error'
        raise ConfigError(field, f'{name} is not valid YAML ({first})') from None


def read_yaml(path, field, max_bytes=MAX_CONFIG_BYTES, roots=None):
    """Read and parse a bounded YAML file (see :func:`read_text`, :func:`parse_yaml`)."""
    return parse_yaml(read_text(path, field, max_bytes, roots), field, str(path))
