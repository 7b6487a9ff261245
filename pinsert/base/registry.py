"""Name -> implementation tables, filled lazily from built-ins and entry points.

Modelled on python-can's interface table: a registry maps a name to ``"module:attr"`` and
imports the module only when the name is asked for. Packages add entries through an entry
point group (``pinsert.skills``, ``pinsert.hal``). "Unknown name" and "import failed" are
different errors, and a name registered twice is an error naming both sources.
"""

from __future__ import annotations

import importlib
import logging
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Generic, TypeVar

from pinsert.base.errors import PinsertError
from pinsert.base.yamlio import did_you_mean

log = logging.getLogger(__name__)
T = TypeVar("T")


class RegistryError(PinsertError, LookupError):
    """A name is unknown, registered twice, or its implementation failed to import."""


@dataclass(frozen=True)
class Entry:
    """Where a registered name comes from."""

    name: str
    target: str
    """``"module:attr"`` to import, or a description of an object registered directly."""
    source: str
    """Who registered it: ``"built-in"``, ``"entry point of <dist>"``, or a module name."""


class Registry(Generic[T]):
    """A lazily-imported table of named implementations.

    Args:
        kind: What the entries are ("skill", "HAL backend"), for messages.
        group: The entry point group that adds entries, or None.
    """

    def __init__(self, kind: str, group: str | None = None) -> None:
        self.kind = kind
        self.group = group
        self._entries: dict[str, Entry] = {}
        self._objects: dict[str, T] = {}
        self._loaded_entry_points = group is None

    def add(self, name: str, target: str | T, source: str = "built-in") -> None:
        """Register ``name`` -> ``target`` (``"module:attr"`` or the object itself).

        Raises:
            RegistryError: when ``name`` is already registered (both sources are named).
        """
        if name in self._entries:
            first = self._entries[name]
            raise RegistryError(
                f"{self.kind} '{name}' is registered twice: by {first.source} ({first.target}) "
                f"and by {source} ({target if isinstance(target, str) else _describe(target)})"
            )
        if isinstance(target, str):
            self._entries[name] = Entry(name, target, source)
        else:
            self._entries[name] = Entry(name, _describe(target), source)
            self._objects[name] = target

    def remove(self, name: str) -> None:
        """Forget ``name`` (tests use this to undo a registration)."""
        self._entries.pop(name, None)
        self._objects.pop(name, None)

    def _load_entry_points(self) -> None:
        if self._loaded_entry_points:
            return
        self._loaded_entry_points = True
        assert self.group is not None
        for ep in metadata.entry_points(group=self.group):
            dist = ep.dist.name if ep.dist is not None else "an unknown distribution"
            self.add(ep.name, ep.value, f"entry point of {dist}")

    def names(self) -> list[str]:
        """Every registered name, sorted."""
        self._load_entry_points()
        return sorted(self._entries)

    def entry(self, name: str) -> Entry:
        """The entry for ``name``; RegistryError (with did-you-mean) when unknown."""
        self._load_entry_points()
        try:
            return self._entries[name]
        except KeyError:
            raise RegistryError(
                f"unknown {self.kind} '{name}'{did_you_mean(name, self._entries)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        self._load_entry_points()
        return name in self._entries

    def get(self, name: str) -> T:
        """Import (once) and return the implementation of ``name``."""
        entry = self.entry(name)
        if name in self._objects:
            return self._objects[name]
        module_name, _, attr = entry.target.partition(":")
        try:
            module = importlib.import_module(module_name)
            obj: T = getattr(module, attr) if attr else module  # type: ignore[assignment]
        except Exception as exc:
            raise RegistryError(
                f"{self.kind} '{name}' ({entry.target}, from {entry.source}) failed to import: {exc}"
            ) from exc
        self._objects[name] = obj
        return obj

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())


def _describe(obj: Any) -> str:
    module = getattr(obj, "__module__", "?")
    qualname = getattr(obj, "__qualname__", type(obj).__name__)
    return f"{module}:{qualname}"
