"""Every blackboard key of a tree, with its type, the nodes that write it and those that read it.

``pinsert validate --keys TREE`` prints this table. It comes from the same reads and writes
the loader's data-flow check looks at (:mod:`pinsert.bt.loader.dataflow`), so it lists exactly
what the loader knows: each skill port and ``for_each`` wired to the key, the tree inputs and
the defaults of the main subtree's ports. Constants given to ports are not keys a tree file
names, and are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pinsert.base.errors import Location
from pinsert.base.registry import Registry
from pinsert.bt.loader import checked_build
from pinsert.bt.loader.model import Access
from pinsert.bt.loader.porttypes import type_name
from pinsert.bt.registry import SKILLS

__all__ = ["KeyInfo", "key_table", "render_keys"]


@dataclass(frozen=True)
class KeyInfo:
    """One blackboard key: its type, and who writes and reads it (``who``, where), in tree order."""

    key: str
    type: str
    writers: tuple[tuple[str, Location], ...]
    readers: tuple[tuple[str, Location], ...]


def _who(accesses: list[Access]) -> tuple[tuple[str, Location], ...]:
    seen: dict[tuple[str, str], tuple[str, Location]] = {}
    for a in sorted(accesses, key=lambda a: a.order):
        who = a.who + (" (declared)" if a.declared else "") + ("" if a.required else " (optional)")
        seen.setdefault((who, str(a.location)), (who, a.location))
    return tuple(seen.values())


def key_table(
    path: str | Path, inputs: dict[str, Any] | None = None, registry: Registry[Any] = SKILLS
) -> list[KeyInfo]:
    """The keys of the tree in ``path`` (checked as ``pinsert validate`` checks it), sorted by name.

    Raises:
        ConfigError: the tree has errors (all of them).
    """
    ld, _, _ = checked_build(path, inputs, registry, validate_only=True)
    out = []
    for key in sorted(set(ld.writers) | set(ld.readers)):
        if "/_const/" in key:
            continue
        writes, reads = ld.writers.get(key, []), ld.readers.get(key, [])
        ranked = [a for a in writes if not a.declared] + [a for a in writes if a.declared] + reads
        typed = next((a for a in ranked if a.type is not object), ranked[0])  # the most telling type
        out.append(KeyInfo(key, type_name(typed.type), _who(writes), _who(reads)))
    return out


def render_keys(keys: list[KeyInfo]) -> str:
    """The table as text: a key and its type, then one line per writer and reader."""
    lines = []
    for k in keys:
        lines.append(f"{k.key}  ({k.type})")
        lines += [f"    written by {who} at {loc}" for who, loc in k.writers] or ["    written by nothing"]
        lines += [f"    read by    {who} at {loc}" for who, loc in k.readers] or ["    read by nothing"]
    return "\n".join(lines) + ("\n" if lines else "")
