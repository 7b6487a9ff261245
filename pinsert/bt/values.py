"""Bounded, strict-JSON renderings of any value, for the tick log (:mod:`pinsert.bt.ticklog`).

The tick log records every blackboard write of every tick, so what it writes of a value must
cost a bounded time and space whatever the value is (a list of a million items, a structure
built from aliases of aliases, an integer of 5000 digits, an object whose ``repr`` is huge),
and must be JSON its own reader takes back (no NaN, no infinity).
"""

from __future__ import annotations

import dataclasses
import enum
import itertools
import math
import reprlib
from collections.abc import Mapping
from typing import Any

_MAX_ITEMS = 16
_MAX_TEXT = 200


_MAX_INT_BITS = 128
_MAX_RENDERED = 256
_MAX_BYTES_SHOWN = 48
_MAX_MESSAGE = 2000
_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxstring, _REPR.maxlong, _REPR.maxother = 2, _MAX_TEXT, 60, _MAX_TEXT
_REPR.maxtuple = _REPR.maxlist = _REPR.maxarray = _REPR.maxdict = _REPR.maxset = _REPR.maxfrozenset = 8
_REPR.maxdeque = 8
NON_FINITE = ("nan", "inf", "-inf")
"""How the writer spells a float that JSON cannot hold (the reader takes them back for ``t``)."""


def summarise(value: Any, depth: int = 0) -> Any:
    """A JSON-able, bounded rendering of a blackboard value (strict JSON: no NaN, no infinity).

    numpy arrays become ``{"array": [shape], "dtype", "min", "max"}`` (small ones are kept
    whole), long sequences and mappings are cut after 16 items and nesting after 3 levels
    (a deeper container is named with its size), at most 256 values are rendered in all,
    dataclasses become mappings, enums their value, NaN and the infinities the strings of
    :data:`NON_FINITE`, integers past 128 bits and bytes a short text, anything else a
    bounded ``repr`` (:mod:`reprlib`) cut to 200 characters. The cost is bounded whatever the
    value: a value built from aliases of aliases is never expanded.
    """
    return _Summary().render(value, depth)


class _Summary:
    """One bounded rendering: at most :data:`_MAX_RENDERED` values."""

    def __init__(self) -> None:
        self.left = _MAX_RENDERED

    def render(self, value: Any, depth: int) -> Any:
        self.left -= 1
        if self.left < 0:
            return "..."
        if value is None or isinstance(value, bool):
            return value
        if isinstance(value, int):
            return value if value.bit_length() <= _MAX_INT_BITS else _big_int(value)
        if isinstance(value, str):
            return value if len(value) <= _MAX_TEXT else value[:_MAX_TEXT] + "..."
        if isinstance(value, float):
            return value if math.isfinite(value) else str(value)
        if isinstance(value, bytes | bytearray | memoryview):
            raw = bytes(value[:_MAX_BYTES_SHOWN])
            more = (value.nbytes if isinstance(value, memoryview) else len(value)) - len(raw)
            return repr(raw) + (f"... {more} more bytes" if more > 0 else "")
        if isinstance(value, enum.Enum):
            return self.render(value.value, depth + 1)
        if getattr(value, "shape", None) is not None and hasattr(value, "dtype"):
            return _array(value, depth)
        if depth >= 3:
            return _brief(value)
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            names = [f.name for f in dataclasses.fields(value)][:_MAX_ITEMS]
            return {"type": type(value).__name__, **{k: self.render(getattr(value, k, None), depth + 1) for k in names}}
        if isinstance(value, Mapping):
            out: dict[str, Any] = {}
            for k, v in itertools.islice(value.items(), _MAX_ITEMS):
                out[k if isinstance(k, str) and len(k) <= _MAX_TEXT else text(k)] = self.render(v, depth + 1)
            if len(value) > _MAX_ITEMS:
                out["..."] = f"{len(value) - _MAX_ITEMS} more"
            return out
        if isinstance(value, list | tuple | set | frozenset):
            rendered = [self.render(v, depth + 1) for v in itertools.islice(value, _MAX_ITEMS)]
            if len(value) > _MAX_ITEMS:
                rendered.append(f"... {len(value) - _MAX_ITEMS} more")
            return rendered
        return text(value)


def _brief(value: Any) -> str:
    """A container below the depth shown: its kind and size only."""
    if isinstance(value, Mapping | list | tuple | set | frozenset):
        return f"<{type(value).__name__} of {len(value)} items>"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return f"<{type(value).__name__}>"
    return text(value)


def _array(value: Any, depth: int) -> Any:
    size = int(getattr(value, "size", 0))
    if size <= _MAX_ITEMS and depth < 3:
        return _Summary().render(value.tolist(), depth + 1)
    out: dict[str, Any] = {"array": [summarise(n) for n in value.shape], "dtype": str(value.dtype)[:_MAX_TEXT]}
    if size:
        try:
            out["min"] = summarise(value.min().item())
            out["max"] = summarise(value.max().item())
        except (TypeError, ValueError, AttributeError):
            pass
    return out


def _big_int(value: int) -> str:
    if value.bit_length() <= 600:  # up to 181 digits; str() of an int is refused past 4300, and costs their square
        return str(value)
    return f"{'-' if value < 0 else ''}<an integer of {value.bit_length()} bits>"


def text(value: Any) -> str:
    """A bounded ``repr``: containers are cut while rendering, never expanded first."""
    try:
        text = _REPR.repr(value)
    except Exception as exc:  # a value whose repr fails must not stop the run
        text = f"<{type(value).__name__}: repr failed: {type(exc).__name__}>"
    return text if len(text) <= _MAX_TEXT else text[:_MAX_TEXT] + "..."


def message(line: str) -> str:
    """A feedback or log message cut to 2000 characters."""
    return line if len(line) <= _MAX_MESSAGE else line[:_MAX_MESSAGE] + f"... ({len(line) - _MAX_MESSAGE} more)"


def finite(value: Any) -> Any:
    """``value`` with every non-finite float spelled as text (strict JSON)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value
