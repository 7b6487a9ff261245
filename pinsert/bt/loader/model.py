"""What the loader reads a tree file into, and the state every step of loading shares.

:class:`Context` holds that state: the errors found so far, the subtrees and inputs read,
the constants to write, and every read and write of a blackboard key that the data-flow
check (:mod:`pinsert.bt.loader.dataflow`) looks at once the whole tree is built.
"""

from __future__ import annotations

import re
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from py_trees.parsers.behaviour_tree_xml import add_new_key_to_remapping_table, resolve_key_remapping

from pinsert.base.errors import ConfigError, Location
from pinsert.base.registry import Registry
from pinsert.base.yamlio import LocDict
from pinsert.bt.nodes import NodeInfo

FORMAT_VERSION = 1
"""The tree file format version this code reads (``pinsert_tree: 1``)."""

COMPOSITES = ("sequence", "fallback", "reactive_sequence", "reactive_fallback", "parallel")
DECORATORS = (
    "retry",
    "timeout",
    "repeat",
    "inverter",
    "force_success",
    "force_failure",
    "run_once",
    "guard",
    "for_each",
)
LEAVES = ("skill", "subtree")
KINDS = COMPOSITES + DECORATORS + LEAVES

TOP_KEYS = ("pinsert_tree", "description", "inputs", "include", "main", "root", "subtrees")
INCLUDED_KEYS = ("pinsert_tree", "description", "include", "subtrees")
KEY_RE = re.compile(r"^\{([^{}]+)\}$")
MAX_MESSAGE = 1000
"""The longest message the loader reports (a message never echoes a huge value whole)."""
NODE_KEYS = ("name", "child", "params", "ports", "remap", "memory", "policy", "synchronise", "autoremap")
"""The keys a node may have besides its kind."""


@dataclass(frozen=True)
class TreeInput:
    """A declared tree input."""

    name: str
    type: Any
    default: Any
    required: bool
    doc: str
    location: Location


@dataclass(frozen=True)
class PortDecl:
    """A declared port of a subtree."""

    name: str
    type: Any
    direction: str
    default: Any
    has_default: bool
    location: Location


@dataclass
class SubtreeDef:
    """A subtree as written in a file."""

    name: str
    root: Any
    root_location: Location
    ports: dict[str, PortDecl]
    location: Location
    used_keys: set[str]


def key_name(value: Any) -> str | None:
    """The key of a ``"{key}"`` reference, or None when ``value`` is not one."""
    if isinstance(value, str):
        m = KEY_RE.match(value)
        if m:
            return m.group(1).strip()
    return None


def keys_used(node: Any, out: set[str]) -> set[str]:
    """Add to ``out`` every key that a ``"{key}"`` anywhere under ``node`` names; return ``out``."""
    if isinstance(node, dict):
        for v in node.values():
            keys_used(v, out)
    elif isinstance(node, list):
        for v in node:
            keys_used(v, out)
    else:
        k = key_name(node)
        if k is not None:
            out.add(k)
    return out


def empty_map(loc: Location) -> LocDict:
    """An empty mapping that points at ``loc`` (stands in for an optional mapping not written)."""
    d = LocDict()
    d.loc, d.key_locs, d.value_locs = loc, {}, {}
    return d


@dataclass(frozen=True)
class Origin:
    """Where the caller of a subtree spelled the key that one of the subtree's ports is wired to."""

    location: Location
    who: str
    """``port 'hole' of subtree 'insert'``."""


@dataclass
class Scope:
    """The namespace being built, with its remapping table (py_trees' parser: key name -> absolute key)."""

    namespace: str
    table: dict[str, str]
    stack: tuple[str, ...]
    """The subtrees being built, outermost first (to refuse a subtree that uses itself)."""
    origins: dict[str, Origin] = field(default_factory=dict)
    """For each key name of ``table`` that came in through the caller's remap: where the key was spelled."""


@dataclass
class Access:
    """One read or write of a blackboard key, for the data-flow check."""

    type: Any
    location: Location
    who: str
    order: int
    required: bool = True
    origin: Origin | None = None
    """Set when the key was spelled by a caller further out (errors point there)."""
    declared: bool = False
    """A write a subtree's out port declares: it types the key, but the subtree's own nodes write it."""


class Context:
    """The state shared by the steps of loading one tree file.

    Args:
        registry: Where skill names are looked up.
        inputs: The tree inputs the caller gives.
        validate_only: Check without building for real (required inputs may be missing).
    """

    def __init__(self, registry: Registry[Any], inputs: dict[str, Any] | None, validate_only: bool) -> None:
        self.registry = registry
        self.given_inputs = dict(inputs or {})
        self.validate_only = validate_only
        self.errors: list[ConfigError] = []
        self.subtrees: dict[str, SubtreeDef] = {}
        self.files: dict[Path, LocDict] = {}
        self.tree_inputs: dict[str, TreeInput] = {}
        self.constants: dict[str, Any] = {}
        self.writers: dict[str, list[Access]] = {}
        self.readers: dict[str, list[Access]] = {}
        self.nodes: dict[uuid.UUID, NodeInfo] = {}
        self.order = 0
        self.namespaces: set[str] = set()
        self.skill_classes: dict[str, Any] = {}

    def error(self, message: str, location: Location) -> None:
        """Record a problem (cut to :data:`MAX_MESSAGE` characters); loading goes on, to find the others."""
        if len(message) > MAX_MESSAGE:  # a value echoed whole: a name of 20000 characters, an alias bomb
            message = f"{message[:MAX_MESSAGE]}... ({len(message) - MAX_MESSAGE} more characters)"
        self.errors.append(ConfigError(message, location))

    def write(
        self,
        key: str,
        t: Any,
        loc: Location,
        who: str,
        order: int,
        origin: Origin | None = None,
        declared: bool = False,
    ) -> None:
        """Record that ``who`` writes ``key`` as type ``t`` (``declared``: only a subtree port's declaration)."""
        self.writers.setdefault(key, []).append(Access(t, loc, who, order, True, origin, declared))

    def read(
        self, key: str, t: Any, loc: Location, who: str, order: int, required: bool, origin: Origin | None = None
    ) -> None:
        """Record that ``who`` reads ``key`` as type ``t`` (``required``: it needs a value)."""
        self.readers.setdefault(key, []).append(Access(t, loc, who, order, required, origin))

    def resolve(self, ref: str, scope: Scope, loc: Location) -> str | None:
        """Absolute blackboard key for ``"{ref}"`` in ``scope`` (new keys land in its namespace)."""
        try:
            add_new_key_to_remapping_table(ref, scope.table, scope.namespace)
            return resolve_key_remapping(ref, scope.table)
        except (ValueError, RuntimeError) as exc:
            self.error(f"cannot wire '{ref}': {exc}", loc)
            return None
