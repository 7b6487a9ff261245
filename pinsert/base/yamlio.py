"""YAML reading with source locations, and small typed accessors that fail with them.

Every configuration file of pinsert (trees, cells, connectors, jobs) is read here, with a
safe loader: nothing in a file can import or run code. Mappings and sequences come back as
:class:`LocDict` and :class:`LocList`, which remember where each key and item stood, so any
later check can report ``FILE:LINE:COL: message``.

A hostile file is refused with a located :class:`ConfigError`, never a crash or a hang: only
regular files are read (a device, a FIFO or a folder is refused before a byte is read), at
most :data:`MAX_FILE_BYTES`; nesting deeper than :data:`MAX_DEPTH` is refused while the file
is composed (PyYAML composes recursively), and so are anchors and aliases that would make
the document hold more than :data:`MAX_NODES` nodes once expanded (an "alias bomb": the
nodes are counted while composing, each alias adding the size of what it repeats).
"""

from __future__ import annotations

import difflib
import os
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

import yaml

from pinsert.base.errors import ConfigError, Location

T = TypeVar("T")

MAX_FILE_BYTES = 1 << 20
"""The largest configuration file read (1 MiB; pinsert's own are under 20 kB)."""

MAX_DEPTH = 100
"""The deepest nesting of mappings and sequences in a file (pinsert's own files nest under 20)."""

MAX_NODES = 100_000
"""The most nodes (scalars, mappings, sequences) a document may hold with every alias expanded."""

_MAX_SHOWN = 60


class LocDict(dict[str, Any]):
    """A mapping read from YAML that knows where it and each of its entries stand."""

    loc: Location
    key_locs: dict[str, Location]
    value_locs: dict[str, Location]

    def where(self, key: str | None = None, *, value: bool = True) -> Location:
        """Location of ``key``'s value (or the key itself), else of the mapping."""
        if key is None:
            return self.loc
        table = self.value_locs if value else self.key_locs
        return table.get(key, self.loc)


class LocList(list[Any]):
    """A sequence read from YAML that knows where it and each item stand."""

    loc: Location
    item_locs: list[Location]

    def where(self, index: int | None = None) -> Location:
        """Location of item ``index``, else of the sequence."""
        if index is None or index >= len(self.item_locs):
            return self.loc
        return self.item_locs[index]


def to_locdict(value: Any, where: Location) -> Any:
    """Turn plain dicts and lists (overrides from code or the command line) into LocDict/LocList at ``where``.

    A LocDict or LocList is returned unchanged (it keeps its own locations).
    """
    if isinstance(value, LocDict | LocList):
        return value
    if isinstance(value, dict):
        d = LocDict()
        d.loc = where
        d.key_locs = {}
        d.value_locs = {}
        for k, v in value.items():
            d[str(k)] = to_locdict(v, where)
        return d
    if isinstance(value, list | tuple):
        lst = LocList(to_locdict(v, where) for v in value)
        lst.loc = where
        lst.item_locs = [where] * len(lst)
        return lst
    return value


def _loc(path: str, node: yaml.Node) -> Location:
    mark = node.start_mark
    return Location(path, mark.line + 1, mark.column + 1)


def shown(text: str, limit: int = _MAX_SHOWN) -> str:
    """``text`` for a message, cut to ``limit`` characters (a message never echoes a whole file)."""
    return text if len(text) <= limit else text[:limit] + "..."


class _Loader(yaml.SafeLoader):
    """SafeLoader that builds LocDict/LocList; duplicate keys are errors; depth and size are bounded."""

    source = "<string>"

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0
        self._expanded = 0
        self._sizes: dict[int, int] = {}

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        """Compose one node, refusing nesting past :data:`MAX_DEPTH` and expansion past :data:`MAX_NODES`."""
        if self.check_event(yaml.AliasEvent):
            mark = self.peek_event().start_mark
            node = super().compose_node(parent, index)
            size = self._sizes.get(id(node))
            if size is None:
                raise ConfigError(
                    "an alias inside its own anchor (a structure that holds itself) is not allowed",
                    Location(self.source, mark.line + 1, mark.column + 1),
                )
            self._count(size, mark)
            return node
        mark = self.peek_event().start_mark
        self._depth += 1
        if self._depth > MAX_DEPTH:
            raise ConfigError(
                f"nested more than {MAX_DEPTH} levels deep (mappings and lists inside each other)",
                Location(self.source, mark.line + 1, mark.column + 1),
            )
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._sizes[id(k)] + self._sizes[id(v)] for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._sizes[id(c)] for c in node.value)
        else:
            size = 1
        self._sizes[id(node)] = size
        self._count(1, mark)
        return node

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        """Construct one value; a scalar Python cannot hold (an int of 5000 digits, 2001-13-45) is located."""
        try:
            return super().construct_object(node, deep)
        except ConfigError:
            raise
        except (ValueError, OverflowError) as exc:
            raise ConfigError(f"cannot read this value: {shown(str(exc), 120)}", _loc(self.source, node)) from None

    def _count(self, size: int, mark: Any) -> None:
        self._expanded += size
        if self._expanded > MAX_NODES:
            raise ConfigError(
                f"the document holds more than {MAX_NODES} values once its aliases are expanded "
                "(anchors and aliases that repeat each other: an alias bomb?)",
                Location(self.source, mark.line + 1, mark.column + 1),
            )


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> LocDict:
    loader.flatten_mapping(node)
    out = LocDict()
    out.loc = _loc(loader.source, node)
    out.key_locs = {}
    out.value_locs = {}
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        if not isinstance(key, str | int | float | bool):
            raise ConfigError("mapping keys must be plain scalars", _loc(loader.source, key_node))
        skey = str(key)
        if skey in out:
            first = out.key_locs[skey]
            raise ConfigError(
                f"duplicate key '{shown(skey)}' (first at line {first.line})", _loc(loader.source, key_node)
            )
        out[skey] = loader.construct_object(value_node, deep=True)
        out.key_locs[skey] = _loc(loader.source, key_node)
        out.value_locs[skey] = _loc(loader.source, value_node)
    return out


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> LocList:
    out = LocList(loader.construct_object(child, deep=True) for child in node.value)
    out.loc = _loc(loader.source, node)
    out.item_locs = [_loc(loader.source, child) for child in node.value]
    return out


_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def loads(text: str, source: str = "<string>") -> Any:
    """Parse YAML text; raise :class:`ConfigError` with the location on any syntax error."""
    try:
        loader = _Loader(text)  # the reader refuses non-printable characters here already
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        col = exc.position - (text.rfind("\n", 0, exc.position) + 1) + 1
        what = f"malformed YAML: character {_char(exc.character)} is not allowed in a YAML file"
        raise ConfigError(what, Location(source, line, col)) from None
    loader.source = source
    try:
        return loader.get_single_data()
    except ConfigError:
        raise
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        loc = Location(source, mark.line + 1, mark.column + 1) if mark else Location(source)
        problem = exc.problem or "malformed YAML"
        context = f" ({exc.context})" if exc.context else ""
        raise ConfigError(f"malformed YAML: {problem}{context}", loc) from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"malformed YAML: {shown(str(exc), 200)}", Location(source)) from None
    except RecursionError:  # a backstop: compose_node refuses deep nesting first
        raise ConfigError(f"nested too deeply (more than {MAX_DEPTH} levels)", Location(source)) from None
    finally:
        loader.dispose()


def _char(c: Any) -> str:
    code = c if isinstance(c, int) else ord(c) if isinstance(c, str) and len(c) == 1 else None
    return f"U+{code:04X}" if code is not None else repr(c)


def read_text(path: str | Path, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of a configuration file: a regular file of at most ``max_bytes``, in UTF-8.

    The file is opened without blocking (a FIFO never hangs the open) and checked to be a
    regular file before anything is read, so ``/dev/zero`` or a folder is refused at once.

    Raises:
        ConfigError: no such file, not a regular file, too large, unreadable, or not UTF-8.
    """
    p = Path(path)
    where = Location(str(p))
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ConfigError(f"no such file: {p}", where) from None
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}", where) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            what = "a folder" if stat.S_ISDIR(mode) else "a device, FIFO or socket"
            raise ConfigError(f"not a regular file ({what}): only files are read", where)
        with os.fdopen(fd, "rb", closefd=False) as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}", where) from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise ConfigError(f"larger than {max_bytes} bytes: not a configuration file?", where)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError(f"not UTF-8 text (byte {exc.start + 1})", Location(str(p), line)) from None


def load(path: str | Path) -> Any:
    """Read and parse a YAML file (see :func:`read_text` and :func:`loads`)."""
    return loads(read_text(path), str(path))


def load_mapping(path: str | Path) -> LocDict:
    """Read a YAML file whose top level must be a mapping."""
    data = load(path)
    if not isinstance(data, LocDict):
        where = data.loc if isinstance(data, LocList) else Location(str(path), 1, 1)
        raise ConfigError(f"expected a mapping at the top of the file, got {_kind(data)}", where)
    return data


def _kind(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__


def kind(value: Any) -> str:
    """Describe a YAML value's kind for messages ("a string", "a list", ...)."""
    return _kind(value)


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest choice, or ``""``."""
    close = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


_NUMBER = (int, float)


def get(
    d: LocDict,
    key: str,
    expected: type[T] | tuple[type, ...],
    default: Any = ...,
    *,
    what: str = "",
) -> T:
    """Read ``d[key]`` checking its type; a missing or mistyped value is a ConfigError.

    ``float`` accepts integers too; ``bool`` is never taken for a number.
    """
    label = what or key
    if key not in d:
        if default is ...:
            raise ConfigError(f"missing '{label}'", d.where())
        return default
    value = d[key]
    types = expected if isinstance(expected, tuple) else (expected,)
    if float in types and isinstance(value, int) and not isinstance(value, bool):
        return float(value)  # type: ignore[return-value]
    ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in types)
    if not ok:
        names = " or ".join(_type_name(t) for t in types)
        raise ConfigError(f"'{label}' must be {names}, got {_kind(value)}", d.where(key))
    return value


def _type_name(t: type) -> str:
    return {
        float: "a number",
        int: "an integer",
        str: "a string",
        bool: "a boolean",
        list: "a list",
        dict: "a mapping",
        LocDict: "a mapping",
        LocList: "a list",
    }.get(t, t.__name__)


def get_vector(d: LocDict, key: str, n: int, default: Any = ...) -> tuple[float, ...]:
    """Read a list of ``n`` numbers."""
    if key not in d and default is not ...:
        return tuple(default)
    value = get(d, key, list, default)
    if len(value) != n or not all(isinstance(v, _NUMBER) and not isinstance(v, bool) for v in value):
        raise ConfigError(f"'{key}' must be a list of {n} numbers, got {shown(repr(value), 200)}", d.where(key))
    return tuple(float(v) for v in value)


def check_keys(d: LocDict, allowed: Iterable[str], what: str = "") -> None:
    """Raise ConfigError for the first key of ``d`` not in ``allowed`` (with did-you-mean)."""
    allowed = list(allowed)
    for key in d:
        if key not in allowed:
            where = f" in {what}" if what else ""
            raise ConfigError(
                f"unknown key '{key}'{where}{did_you_mean(key, allowed)}; expected one of: "
                + ", ".join(sorted(allowed)),
                d.where(key, value=False),
            )
