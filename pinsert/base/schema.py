"""Declared configuration formats: one declaration gives the checks, the defaults and the docs.

A file format is a :class:`Schema` over a :class:`Section` of declared fields. Reading a
:class:`~pinsert.base.yamlio.LocDict` through it checks every key and value and fills in every
default; every mistake is a :class:`~pinsert.base.errors.ConfigError` at ``FILE:LINE:COL``
(an unknown key with a did-you-mean, a wrong type, a value out of its declared bounds, a
missing key). :mod:`pinsert.base.schema_docs` writes the same declarations as the format's reference page,
so the docs cannot drift from the code::

    AXIS = Section({
        "max_speed": Number(200.0, gt=0, unit="mm/s", doc="top speed"),
        "limits": Vector(2, (-200.0, 200.0), ordered=True, unit="mm", doc="soft limits"),
    }, doc="one axis")
    values = AXIS.read(locdict, locdict.where(), "robot.x")
    values.max_speed, values.where("max_speed")

Every number is finite unless its declaration says ``finite=False``: ``.nan`` and ``.inf`` are
refused like any other bad value, as are numbers written as text. Values read from text (a
device URL's options, a ``--set`` on the command line) go through :meth:`Number.parse_text`
and meet the same checks.

The fields: :class:`Number`, :class:`Integer`, :class:`Boolean`, :class:`String` (with
``choices``, an enumeration), :class:`Vector` (``n`` numbers; ``ordered`` for ``[low, high]``),
:class:`Section` (a nested mapping of declared keys), :class:`MapOf` (a mapping of names
to one kind of entry), :class:`ListOf`, :class:`Tagged` (entries whose ``kind`` picks their
section) and :class:`Raw` (a value another module checks, passed through).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location

__all__ = [
    "OPTIONAL", "REQUIRED", "Boolean", "Field", "Integer", "ListOf", "MapOf", "Number", "Raw",
    "Schema", "Section", "String", "Tagged", "Values", "Vector",
]


@dataclass(frozen=True)
class _Marker:
    name: str

    def __repr__(self) -> str:
        return self.name


REQUIRED: Any = _Marker("REQUIRED")
"""The key must be given."""
OPTIONAL: Any = _Marker("OPTIONAL")
"""The key may be left out; it then reads as ``None``."""


def fmt(x: Any) -> str:
    """A value as the docs and messages show it (``10``, ``0.05``, ``[10, 40]``, ``'gold'``)."""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return f"{x:g}"
    if isinstance(x, str):
        return f"'{x}'"
    if isinstance(x, list | tuple):
        return "[" + ", ".join(fmt(v) for v in x) + "]"
    return str(x)


class Values(dict[str, Any]):
    """A section's values by key (also as attributes, unless named like a dict method), and where each was written."""

    source: yamlio.LocDict

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def where(self, key: str | None = None) -> Location:
        """Where ``key``'s value (or the section) was written; the section's place when defaulted."""
        return self.source.where(key)


@dataclass(frozen=True)
class Row:
    """One line of a format's reference table."""

    path: str
    type: str
    default: str
    unit: str
    limits: str
    doc: str


class Field:
    """One declared value.

    Args:
        default: The value when the key is absent; :data:`REQUIRED` or :data:`OPTIONAL`.
        doc: One sentence for the reference docs.
        unit: ``mm``, ``s``, ``N``, ``deg``, ...
    """

    type_name = "value"

    def __init__(self, default: Any = REQUIRED, *, doc: str = "", unit: str = "") -> None:
        self.default = default
        self.doc = doc
        self.unit = unit

    @property
    def required(self) -> bool:
        """Whether the key must be given."""
        return self.default is REQUIRED

    def read(self, value: Any, where: Location, label: str) -> Any:
        """Check and convert a value written at ``where`` (``label`` names it in messages)."""
        raise NotImplementedError

    def absent(self, where: Location, label: str) -> Any:
        """The value when the key is left out of the mapping at ``where``."""
        if self.default is REQUIRED:
            raise ConfigError(f"missing '{label}'", where)
        return None if self.default is OPTIONAL else self.default

    def limits(self) -> str:
        """The allowed values, for the docs."""
        return ""

    def default_text(self) -> str:
        """The default, for the docs."""
        if self.default is REQUIRED:
            return "required"
        if self.default is OPTIONAL:
            return "-"
        return fmt(self.default)

    def rows(self, path: str) -> list[Row]:
        """The reference table's lines for this field at ``path``."""
        return [Row(path, self.type_name, self.default_text(), self.unit, self.limits(), self.doc)]


class Number(Field):
    """A real number (integers are taken too), finite unless ``finite=False``.

    Args:
        min: Smallest allowed value. gt: The value must be greater.
        max: Largest allowed value. lt: The value must be smaller.
        finite: Whether NaN and infinities are refused (default: refused).
    """

    type_name = "number"

    def __init__(
        self,
        default: Any = REQUIRED,
        *,
        doc: str = "",
        unit: str = "",
        min: float | None = None,
        max: float | None = None,
        gt: float | None = None,
        lt: float | None = None,
        finite: bool = True,
    ) -> None:
        if isinstance(default, int) and not isinstance(default, bool) and type(self) is Number:
            default = float(default)
        super().__init__(default, doc=doc, unit=unit)
        self.min, self.max, self.gt, self.lt, self.finite = min, max, gt, lt, finite

    def read(self, value: Any, where: Location, label: str) -> Any:
        """A number written in YAML (not a string, not a boolean)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            got = f"a string '{yamlio.shown(value, 200)}'" if isinstance(value, str) else yamlio.kind(value)
            raise ConfigError(f"'{label}' must be a number, got {got}", where)
        return self.check(float(value), where, label)

    def parse_text(self, text: str, where: Location, label: str) -> float:
        """A number written as text (a URL option, a command-line value), with the same checks."""
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(f"'{label}' must be a number, got '{text}'", where) from None
        return self.check(value, where, label)

    def check(self, value: float, where: Location, label: str) -> float:
        """Refuse a non-finite value (unless declared) and one outside the bounds."""
        if self.finite and not math.isfinite(value):
            raise ConfigError(f"'{label}' must be a finite number, got {_shown(value)}", where)
        ok = (
            (self.min is None or value >= self.min)
            and (self.gt is None or value > self.gt)
            and (self.max is None or value <= self.max)
            and (self.lt is None or value < self.lt)
        )
        if not ok:
            raise ConfigError(f"'{label}' must be {self.limits()}, got {fmt(value)}", where)
        return value

    def limits(self) -> str:
        """``> 0``, ``in [0, 1]``, ``in (0, 0.01]``, ... (and whether it must be finite)."""
        lo = f"[{fmt(self.min)}" if self.min is not None else f"({fmt(self.gt)}" if self.gt is not None else ""
        hi = f"{fmt(self.max)}]" if self.max is not None else f"{fmt(self.lt)})" if self.lt is not None else ""
        if lo and hi:
            return f"in {lo}, {hi}"
        if lo:
            return (">= " if lo[0] == "[" else "> ") + lo[1:]
        if hi:
            return ("<= " if hi[-1] == "]" else "< ") + hi[:-1]
        return "finite" if self.finite else "any number"


class Integer(Number):
    """A whole number (not a boolean, not ``2.0``), optionally one of ``choices``."""

    type_name = "integer"

    def __init__(self, default: Any = REQUIRED, *, choices: Sequence[int] | None = None, **kw: Any) -> None:
        super().__init__(default, **kw)
        self.choices = tuple(choices) if choices is not None else None

    def read(self, value: Any, where: Location, label: str) -> Any:
        """An integer written in YAML."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{label}' must be an integer, got {yamlio.kind(value)}", where)
        if self.choices is not None and value not in self.choices:
            raise ConfigError(f"'{label}' must be {_alternatives(self.choices)}, got {_shown(value)}", where)
        self.check(float(value), where, label)
        return value

    def limits(self) -> str:
        """The choices, or the bounds."""
        if self.choices is not None:
            return _alternatives(self.choices)
        return "" if (text := super().limits()) == "finite" else text


class Boolean(Field):
    """``true`` or ``false``."""

    type_name = "boolean"

    def read(self, value: Any, where: Location, label: str) -> Any:
        """A YAML boolean."""
        if not isinstance(value, bool):
            raise ConfigError(f"'{label}' must be a boolean, got {yamlio.kind(value)}", where)
        return value


def _alternatives(choices: Sequence[Any]) -> str:
    words = [fmt(c) for c in choices]
    if len(words) == 2:
        return f"{words[0]} or {words[1]}"
    return "one of " + ", ".join(str(c) for c in choices)


class String(Field):
    """A string; with ``choices``, one of them (an enumeration)."""

    type_name = "string"

    def __init__(self, default: Any = REQUIRED, *, choices: Sequence[str] | None = None, **kw: Any) -> None:
        super().__init__(default, **kw)
        self.choices = tuple(choices) if choices is not None else None

    def read(self, value: Any, where: Location, label: str) -> Any:
        """A YAML string (one of the choices, if declared)."""
        if not isinstance(value, str):
            raise ConfigError(f"'{label}' must be a string, got {yamlio.kind(value)}", where)
        if self.choices is not None and value not in self.choices:
            raise ConfigError(
                f"'{label}' must be {_alternatives(self.choices)}, got '{_shown(value)}'"
                f"{yamlio.did_you_mean(value, self.choices) if len(self.choices) > 2 else ''}",
                where,
            )
        return value

    def limits(self) -> str:
        """The choices."""
        return _alternatives(self.choices) if self.choices else ""


class Vector(Field):
    """A list of ``n`` numbers, each checked by ``item``; ``ordered``: ``[low, high]``, low <= high."""

    def __init__(
        self, n: int, default: Any = REQUIRED, *, item: Number | None = None, ordered: bool = False, **kw: Any
    ) -> None:
        if isinstance(default, list | tuple):
            default = tuple(float(x) for x in default)
        super().__init__(default, **kw)
        self.n = n
        self.item = item or Number()
        self.ordered = ordered
        self.type_name = "[low, high]" if ordered else f"list of {n} {self.item.type_name}s"

    def read(self, value: Any, where: Location, label: str) -> Any:
        """A YAML list of ``n`` numbers."""
        if (
            not isinstance(value, list)
            or len(value) != self.n
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
        ):
            raise ConfigError(f"'{label}' must be a list of {self.n} numbers, got {_shown(value)}", where)
        out = []
        for i, v in enumerate(value):
            at = value.where(i) if isinstance(value, yamlio.LocList) else where
            out.append(self.item.read(v, at, f"{label}[{i}]"))
        if self.ordered and out[0] > out[-1]:
            raise ConfigError(
                f"'{label}' must be [low, high] with low <= high, got [{fmt(out[0])}, {fmt(out[-1])}]", where
            )
        return tuple(out)

    def limits(self) -> str:
        """The items' bounds."""
        return "" if (text := self.item.limits()) == "finite" else f"each {text}"


class Raw(Field):
    """A value checked elsewhere (by the module that uses it), passed through as read.

    Args:
        kinds: The YAML kinds it may be (e.g. ``(yamlio.LocDict,)``); any when empty.
        type_name: How the docs name it.
    """

    def __init__(self, default: Any = REQUIRED, *, kinds: tuple[type, ...] = (), type_name: str = "any",
                 **kw: Any) -> None:
        super().__init__(default, **kw)
        self.kinds = kinds
        self.type_name = type_name

    def read(self, value: Any, where: Location, label: str) -> Any:
        """The value unchanged (numbers in it must be finite), if of an allowed kind."""
        if self.kinds and not isinstance(value, self.kinds):
            raise ConfigError(f"'{label}' must be {self.type_name}, got {yamlio.kind(value)}", where)
        _finite_inside(value, where, label)
        return value


def _finite_inside(value: Any, where: Location, label: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"'{label}' must be a finite number, got {_shown(value)}", where)
    if isinstance(value, yamlio.LocDict):
        for k, v in value.items():
            _finite_inside(v, value.where(k), f"{label}.{k}" if label else k)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            at = value.where(i) if isinstance(value, yamlio.LocList) else where
            _finite_inside(v, at, f"{label}[{i}]")


class Section(Field):
    """A mapping of declared keys; a key not declared is refused (with a did-you-mean).

    Args:
        fields: Key -> declaration, in the order the docs list them.
        title: How messages name the section (``unknown key 'x' in TITLE``); its dotted path
            when not given.
        check: Cross-field checks on the values read (raise ConfigError at ``values.where(key)``).
        extra: The declaration of keys not in ``fields`` (free-form sections); refused when None.
        default: :data:`REQUIRED` for a section that must be written; else it reads as all defaults.
    """

    type_name = "mapping"

    def __init__(
        self,
        fields: Mapping[str, Field],
        *,
        doc: str = "",
        title: str | None = None,
        check: Callable[[Values], None] | None = None,
        extra: Field | None = None,
        default: Any = None,
    ) -> None:
        super().__init__(default, doc=doc)
        self.fields = dict(fields)
        self.title = title
        self.check = check
        self.extra = extra

    def read(self, value: Any, where: Location, label: str) -> Values:
        """Every declared key's value (defaults filled in), checked."""
        if not isinstance(value, yamlio.LocDict):
            raise ConfigError(f"'{label}' must be a mapping, got {yamlio.kind(value)}", where)
        title = self.title or label
        out = Values()
        out.source = value
        for key in value:
            if key not in self.fields and self.extra is None:
                in_what = f" in {title}" if title else ""
                raise ConfigError(
                    f"unknown key '{key}'{in_what}{yamlio.did_you_mean(key, self.fields)}; expected one of: "
                    + ", ".join(sorted(self.fields)),
                    value.where(key, value=False),
                )
        for key, f in self.fields.items():
            sub = f"{label}.{key}" if label else key
            out[key] = f.read(value[key], value.where(key), sub) if key in value else f.absent(value.where(), sub)
        if self.extra is not None:
            for key in value:
                if key not in self.fields:
                    out[key] = self.extra.read(value[key], value.where(key), f"{label}.{key}" if label else key)
        if self.check is not None:
            self.check(out)
        return out

    def absent(self, where: Location, label: str) -> Any:
        """All defaults (a required key inside is still reported, at ``where``)."""
        if self.default is REQUIRED:
            raise ConfigError(f"missing '{label}'", where)
        return self.read(yamlio.to_locdict({}, where), where, label)

    def default_text(self) -> str:
        """Required or not."""
        return "required" if self.default is REQUIRED else ""

    def rows(self, path: str) -> list[Row]:
        """This section's line, then every key's."""
        own = [Row(path, "mapping", self.default_text(), "", "", self.doc)] if path else []
        for key, f in self.fields.items():
            own += f.rows(f"{path}.{key}" if path else key)
        if self.extra is not None:
            own += self.extra.rows(f"{path}.*" if path else "*")
        return own


class MapOf(Field):
    """A mapping of names (of the user's choosing) to entries of one declaration.

    Args:
        value: Each entry's declaration.
        default: Plain data read through ``value`` when the key is absent (so defaults are
            checked like the rest), or :data:`REQUIRED`.
        key_name: How the docs name a key (``NAME``).
    """

    type_name = "mapping of names"

    def __init__(self, value: Field, default: Any = None, *, key_name: str = "NAME", **kw: Any) -> None:
        super().__init__({} if default is None else default, **kw)
        self.value = value
        self.key_name = key_name

    def read(self, value: Any, where: Location, label: str) -> dict[str, Any]:
        """Every entry, read through the declaration."""
        if not isinstance(value, yamlio.LocDict):
            raise ConfigError(f"'{label}' must be a mapping, got {yamlio.kind(value)}", where)
        return {k: self.value.read(v, value.where(k), f"{label}.{k}") for k, v in value.items()}

    def absent(self, where: Location, label: str) -> Any:
        """The declared default entries, read."""
        if self.default is REQUIRED:
            raise ConfigError(f"missing '{label}'", where)
        return self.read(yamlio.to_locdict(self.default, where), where, label)

    def default_text(self) -> str:
        """The default entries' names."""
        if self.default is REQUIRED:
            return "required"
        return ", ".join(self.default) if self.default else "{}"

    def rows(self, path: str) -> list[Row]:
        """This mapping's line, then its entries'."""
        return [Row(path, self.type_name, self.default_text(), "", "", self.doc),
                *self.value.rows(f"{path}.{self.key_name}")]


class ListOf(Field):
    """A list of entries of one declaration (``min_items`` at least)."""

    type_name = "list"

    def __init__(self, item: Field, default: Any = (), *, min_items: int = 0, **kw: Any) -> None:
        super().__init__(default, **kw)
        self.item = item
        self.min_items = min_items

    def read(self, value: Any, where: Location, label: str) -> list[Any]:
        """Every item, read through the declaration."""
        if not isinstance(value, list):
            raise ConfigError(f"'{label}' must be a list, got {yamlio.kind(value)}", where)
        if len(value) < self.min_items:
            raise ConfigError(f"'{label}' needs at least {self.min_items} item(s)", where)
        return [
            self.item.read(v, value.where(i) if isinstance(value, yamlio.LocList) else where, f"{label}[{i}]")
            for i, v in enumerate(value)
        ]

    def absent(self, where: Location, label: str) -> Any:
        """The default list."""
        if self.default is REQUIRED:
            raise ConfigError(f"missing '{label}'", where)
        return list(self.default)

    def rows(self, path: str) -> list[Row]:
        """This list's line, then its items'."""
        default = "required" if self.default is REQUIRED else fmt(list(self.default))
        return [Row(path, self.type_name, default, "", "", self.doc), *self.item.rows(f"{path}[]")]


class Tagged(Field):
    """A mapping whose ``tag`` key (``kind``) picks the section that reads the rest.

    Args:
        variants: Tag value -> its section (the tag key is added to each).
        what: How messages name the tag (``unknown fault kind 'x'``).
        title: How messages name an entry, ``{kind}`` replaced (``a {kind} fault``).
    """

    type_name = "mapping"

    def __init__(self, variants: Mapping[str, Section], *, tag: str = "kind", what: str = "kind",
                 title: str | None = None, **kw: Any) -> None:
        super().__init__(**kw)
        self.tag = tag
        self.what = what
        self.variants = {
            name: Section({tag: String(name, doc=f"``{name}``"), **sec.fields}, doc=sec.doc,
                          title=title.format(kind=name) if title else sec.title, check=sec.check)
            for name, sec in variants.items()
        }

    def read(self, value: Any, where: Location, label: str) -> Values:
        """The entry, read by its variant's section."""
        if not isinstance(value, yamlio.LocDict):
            raise ConfigError(f"'{label}' must be a mapping with a '{self.tag}', got {yamlio.kind(value)}", where)
        kind = String().read(value[self.tag], value.where(self.tag), f"{label}.{self.tag}") if (
            self.tag in value) else String().absent(value.where(), self.what)
        if kind not in self.variants:
            raise ConfigError(
                f"unknown {self.what} '{kind}'{yamlio.did_you_mean(kind, self.variants)}; expected one of: "
                + ", ".join(self.variants),
                value.where(self.tag),
            )
        return self.variants[kind].read(value, where, label)

    def rows(self, path: str) -> list[Row]:
        """One group of lines per variant."""
        out: list[Row] = []
        for name, sec in self.variants.items():
            out.append(Row(f"{path} ({self.tag}: {name})", "mapping", "", "", "", sec.doc))
            out += [r for r in sec.rows(path)[1:] if not r.path.endswith(f".{self.tag}")]
        return out


class Schema:
    """A file format: its top-level section, its name, and how it is described.

    Args:
        name: The format's name (``cell``, ``connector``, ...), the docs' heading.
        section: The top level.
        doc: A paragraph for the docs (where the files live, how they are found).
        example: A short example file for the docs.
    """

    def __init__(self, name: str, section: Section, *, doc: str = "", example: str = "") -> None:
        self.name = name
        self.section = section
        self.doc = doc
        self.example = example

    def read(self, d: yamlio.LocDict, label: str = "") -> Values:
        """Check a mapping already read (e.g. one section of a larger file) and fill its defaults."""
        return self.section.read(d, d.where(), label)

    def load(self, path: str | Path) -> Values:
        """Read a file of this format (see :func:`pinsert.base.yamlio.load_mapping`)."""
        return self.read(yamlio.load_mapping(path))


def _shown(value: Any) -> str:
    """A value for a message, cut short (a message never echoes an expanded alias bomb whole)."""
    return yamlio.shown(value if isinstance(value, str) else repr(value), 200)
