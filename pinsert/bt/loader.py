"""YAML behaviour trees -> py_trees trees, with every check done before anything ticks.

The format is described, with examples, in ``docs/trees.md``. In short::

    pinsert_tree: 1                       # format version, checked
    inputs:                               # values the caller supplies at load time
      hole: {type: int}
      speed: {type: float, default: 2.0}
    include: [common.yaml]                # subtrees from other files
    main: insert                          # or `root: NODE` for a tree without subtrees
    subtrees:
      insert:
        ports: {hole: {type: int, direction: in}}
        root:
          sequence:
            - skill: locate_holes
              ports: {holes: "{holes}"}
            - retry: 2
              child: {skill: descend, params: {speed: "{speed}"}}

Nodes are mappings with exactly one *kind* key (``sequence``, ``fallback``,
``reactive_sequence``, ``reactive_fallback``, ``parallel``; ``retry``, ``timeout``,
``repeat``, ``inverter``, ``force_success``, ``force_failure``, ``run_once``, ``guard``;
``skill``, ``subtree``), plus ``name`` and the keys of that kind.

Wiring follows py_trees' ports (``py_trees/ports.py``) and its BehaviorTree.CPP-style XML
parser: a ``"{key}"`` value is resolved through a remapping table
(:func:`py_trees.parsers.behaviour_tree_xml.resolve_key_remapping`); every subtree instance
gets its own namespace, and only the keys remapped at the instance reach outside it. The
built nodes are plain py_trees composites and decorators and the skills themselves, so a
loaded tree ticks exactly as fast as the same tree written by hand.
"""

from __future__ import annotations

import logging
import re
import time
import typing
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union, get_args, get_origin

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy, Status
from py_trees.parsers.behaviour_tree_xml import add_new_key_to_remapping_table, resolve_key_remapping
from py_trees.ports import PortsMixin
from py_trees.ports_utils import is_instance_of_type, sanitize_name_for_blackboard_use

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location, PinsertError
from pinsert.base.registry import Registry, RegistryError
from pinsert.base.yamlio import LocDict, LocList, did_you_mean, kind
from pinsert.bt.registry import SKILLS

log = logging.getLogger(__name__)

FORMAT_VERSION = 1
"""The tree file format version this code reads (``pinsert_tree: 1``)."""

TYPE_NAMES: dict[str, Any] = {
    "int": int,
    "float": float,
    "str": str,
    "bool": bool,
    "list": list,
    "dict": dict,
    "any": object,
}
"""Type names usable for tree inputs and subtree ports."""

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

_TOP_KEYS = ("pinsert_tree", "description", "inputs", "include", "main", "root", "subtrees")
_INCLUDED_KEYS = ("pinsert_tree", "description", "include", "subtrees")
_KEY = re.compile(r"^\{([^{}]+)\}$")


# --------------------------------------------------------------------------------------------
# Decorators that need more than py_trees gives
# --------------------------------------------------------------------------------------------


class Timeout(py_trees.decorators.Timeout):
    """py_trees' Timeout, measured on the tree's clock (``setup(clock=...)``) instead of wall time.

    Args:
        name: The decorator's name.
        child: The decorated behaviour.
        duration: Seconds (of the tree's clock) the child may run.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration: float = 5.0) -> None:
        super().__init__(name=name, child=child, duration=duration)
        self.clock: Any = None

    def setup(self, **kwargs: Any) -> None:
        """Take the clock from ``clock=`` (or the cell's)."""
        clock = kwargs.get("clock")
        if clock is None and kwargs.get("cell") is not None:
            clock = getattr(kwargs["cell"], "clock", None)
        if clock is not None:
            self.clock = clock

    def _now(self) -> float:
        return float(self.clock.now()) if self.clock is not None else time.monotonic()

    def initialise(self) -> None:
        """Start the timer on the tree's clock."""
        self.finish_time = self._now() + self.duration
        self.feedback_message = ""

    def update(self) -> Status:
        """As py_trees' Timeout.update, on the tree's clock."""
        now = self._now()
        if self.decorated.status == Status.RUNNING and now > self.finish_time:
            self.feedback_message = f"timed out after {self.duration:g} s"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.3f} s left"
        else:
            self.feedback_message = "child finished before the timeout"
        return self.decorated.status


class Guard(py_trees.composites.Sequence):
    """A condition that pre-empts its child as soon as it stops holding.

    py_trees' :class:`~py_trees.decorators.EternalGuard` takes a Python callable, which a
    tree file cannot (and must not) contain; this is py_trees' documented alternative, a
    sequence without memory: the condition is ticked before every tick of the child, and when
    it fails the running child is stopped (its ``terminate(INVALID)`` runs) and the guard fails.

    Args:
        name: The guard's name.
        condition: A behaviour that succeeds while the child may run.
        child: The guarded behaviour.
    """

    def __init__(self, name: str, condition: py_trees.behaviour.Behaviour, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name=name, memory=False, children=[condition, child])


class ForEach(py_trees.decorators.ForEach):
    """py_trees' ForEach, except that an empty list succeeds without ticking the child.

    Args:
        name: The decorator's name.
        child: Run once per item, until it fails.
        source_key: Absolute blackboard key of the list.
        target_key: Absolute blackboard key each item is written to before the child runs.
    """

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """As py_trees' Decorator.tick, but nothing to iterate over is an immediate success."""
        if self.status != Status.RUNNING:
            self.initialise()
            if self._current_item is None:
                self.stop(Status.SUCCESS)
                yield self
                return
        yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self


class _Placeholder(py_trees.behaviour.Behaviour):
    """Stands in for a skill whose parameters are only known once the caller gives inputs."""

    def update(self) -> Status:
        return Status.INVALID


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass
class NodeInfo:
    """What the loader knows about one built node (for the tick log and ``pinsert show``)."""

    kind: str
    """``sequence``, ``retry``, ``skill:wait``, ..."""
    location: Location
    subtree: str = ""
    """The subtree instance's namespace the node belongs to (``/`` for the main tree)."""


@dataclass
class LoadedTree:
    """A tree built from a file and checked.

    Attributes:
        root: The root behaviour.
        path: The file it was read from.
        inputs: The tree inputs, as supplied or defaulted.
        node_count: How many behaviours the tree has.
        nodes: Per behaviour id, its kind and where it was written.
        keys: Each blackboard key the tree wires, with its type.
    """

    root: py_trees.behaviour.Behaviour
    path: Path
    inputs: dict[str, Any]
    node_count: int
    nodes: dict[uuid.UUID, NodeInfo] = field(default_factory=dict)
    keys: dict[str, Any] = field(default_factory=dict)

    def behaviours(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Every behaviour, depth first."""
        return self.root.iterate()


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


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


class _Unknown:
    """A tree input value not given (``validate`` without inputs)."""

    def __init__(self, t: Any) -> None:
        self.type = t

    def __repr__(self) -> str:
        return f"<{type_name(self.type)} given at load time>"


def type_name(t: Any) -> str:
    """A short, readable name for a port or input type."""
    if t is object or t is Any:
        return "any"
    if isinstance(t, type) and get_origin(t) is None:
        return t.__name__
    return str(t).replace("typing.", "")


def _compatible(written: Any, read: Any) -> bool:
    """Whether a value written as ``written`` may be read by a port of type ``read``."""
    if written in (object, Any) or read in (object, Any) or written == read:
        return True
    r_origin, w_origin = get_origin(read), get_origin(written)
    if r_origin in (Union, getattr(__import__("types"), "UnionType", Union)):
        return any(_compatible(written, a) for a in get_args(read))
    if w_origin in (Union, getattr(__import__("types"), "UnionType", Union)):
        return all(_compatible(a, read) for a in get_args(written))
    r_base, w_base = r_origin or read, w_origin or written
    if isinstance(r_base, type) and isinstance(w_base, type) and issubclass(w_base, r_base):
        if r_origin is None or w_origin is None:
            return True
        return get_args(read) == get_args(written)
    return False


def _check_value(value: Any, t: Any) -> tuple[bool, Any]:
    """Check a YAML value against a type; integers become floats for float. Returns (ok, value)."""
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        return True, float(value)
    if isinstance(value, bool) and t in (int, float):
        return False, value
    try:
        return bool(is_instance_of_type(value, t)), value
    except (NotImplementedError, TypeError):
        return isinstance(value, get_origin(t) or object), value


def _key_name(value: Any) -> str | None:
    if isinstance(value, str):
        m = _KEY.match(value)
        if m:
            return m.group(1).strip()
    return None


def _keys_used(node: Any, out: set[str]) -> set[str]:
    if isinstance(node, dict):
        for v in node.values():
            _keys_used(v, out)
    elif isinstance(node, list):
        for v in node:
            _keys_used(v, out)
    else:
        k = _key_name(node)
        if k is not None:
            out.add(k)
    return out


def _empty(loc: Location) -> LocDict:
    d = LocDict()
    d.loc, d.key_locs, d.value_locs = loc, {}, {}
    return d


def _policy_desc() -> str:
    return "success_on_all, success_on_one or {success_on_selected: [child names]}"


@dataclass
class _Scope:
    namespace: str
    table: dict[str, str]
    stack: tuple[str, ...]


@dataclass
class _Access:
    type: Any
    location: Location
    who: str
    order: int
    required: bool = True


# --------------------------------------------------------------------------------------------
# The loader
# --------------------------------------------------------------------------------------------


class _Loader:
    def __init__(self, registry: Registry[Any], inputs: dict[str, Any] | None, validate_only: bool) -> None:
        self.registry = registry
        self.given_inputs = dict(inputs or {})
        self.validate_only = validate_only
        self.errors: list[ConfigError] = []
        self.subtrees: dict[str, SubtreeDef] = {}
        self.files: dict[Path, LocDict] = {}
        self.tree_inputs: dict[str, TreeInput] = {}
        self.constants: dict[str, Any] = {}
        self.writers: dict[str, list[_Access]] = {}
        self.readers: dict[str, list[_Access]] = {}
        self.nodes: dict[uuid.UUID, NodeInfo] = {}
        self.order = 0
        self.namespaces: set[str] = set()
        self.skill_classes: dict[str, Any] = {}

    def error(self, message: str, location: Location) -> None:
        self.errors.append(ConfigError(message, location))

    # ---- files --------------------------------------------------------------------------

    def read_file(self, path: Path, stack: tuple[Path, ...], included_at: Location | None) -> LocDict | None:
        resolved = path.resolve()
        if resolved in stack:
            chain = " -> ".join(p.name for p in (*stack[stack.index(resolved) :], resolved))
            assert included_at is not None
            self.error(f"include cycle: {chain}", included_at)
            return None
        if resolved in self.files:
            return None
        try:
            d = yamlio.load_mapping(path)
        except ConfigError as exc:
            if included_at is not None and "no such file" in exc.message:
                self.error(f"included file not found: {path}", included_at)
            else:
                self.errors.extend(exc.errors)
            return None
        self.files[resolved] = d
        main = included_at is None
        allowed = _TOP_KEYS if main else _INCLUDED_KEYS
        for key in d:
            if key not in allowed:
                hint = did_you_mean(key, allowed)
                extra = "" if main or key not in _TOP_KEYS else " (an included file holds subtrees only)"
                self.error(
                    f"unknown key '{key}' at the top of a tree file{hint}{extra}; expected: {', '.join(allowed)}",
                    d.where(key, value=False),
                )
        if "pinsert_tree" not in d:
            self.error(
                f"missing 'pinsert_tree: {FORMAT_VERSION}' (the tree format version) at the top of the file",
                Location(str(path), 1, 1),
            )
        else:
            version = d["pinsert_tree"]
            if not isinstance(version, int) or isinstance(version, bool) or version != FORMAT_VERSION:
                self.error(
                    f"unsupported tree format version {version!r}; this pinsert reads pinsert_tree: {FORMAT_VERSION}",
                    d.where("pinsert_tree"),
                )
        includes = d.get("include") or []
        if includes == []:
            where = []
        elif isinstance(includes, str):
            includes = [includes]
            where = [d.where("include")]
        elif isinstance(includes, LocList):
            where = [includes.where(i) for i in range(len(includes))]
        else:
            self.error(f"'include' must be a list of file names, got {kind(includes)}", d.where("include"))
            includes, where = [], []
        for inc, loc in zip(includes, where, strict=True):
            if not isinstance(inc, str):
                self.error(f"an include must be a file name, got {kind(inc)}", loc)
                continue
            self.read_file(path.parent / inc, (*stack, resolved), loc)
        subs = d.get("subtrees") or _empty(d.where())
        if not isinstance(subs, LocDict):
            self.error(f"'subtrees' must be a mapping of name -> subtree, got {kind(subs)}", d.where("subtrees"))
            subs = _empty(d.where())
        for name, body in subs.items():
            self.read_subtree(name, body, subs)
        return d

    def read_subtree(self, name: str, body: Any, subs: LocDict) -> None:
        loc = subs.where(name, value=False)
        if name in self.subtrees:
            first = self.subtrees[name].location
            self.error(f"subtree '{name}' is defined twice: here and at {first}", loc)
            return
        if not isinstance(body, LocDict):
            self.error(f"subtree '{name}' must be a mapping with 'root' (and optional 'ports'), got {kind(body)}", loc)
            return
        for key in body:
            if key not in ("root", "ports", "description"):
                self.error(
                    f"unknown key '{key}' in subtree '{name}'{did_you_mean(key, ('root', 'ports'))}; "
                    "expected: root, ports, description",
                    body.where(key, value=False),
                )
        if "root" not in body:
            self.error(f"subtree '{name}' has no 'root' node", body.where())
            return
        ports: dict[str, PortDecl] = {}
        raw_ports = body.get("ports") or _empty(body.where())
        if not isinstance(raw_ports, LocDict):
            self.error(f"'ports' of subtree '{name}' must be a mapping, got {kind(raw_ports)}", body.where("ports"))
            raw_ports = _empty(body.where())
        for pname, spec in raw_ports.items():
            decl = self.read_port_decl(pname, spec, raw_ports)
            if decl is not None:
                ports[pname] = decl
        self.subtrees[name] = SubtreeDef(
            name=name,
            root=body["root"],
            root_location=body.where("root"),
            ports=ports,
            location=loc,
            used_keys=_keys_used(body["root"], set()),
        )

    def read_type(self, spec: LocDict, what: str) -> Any:
        tname = spec.get("type", "any")
        if not isinstance(tname, str) or tname not in TYPE_NAMES:
            shown = tname if isinstance(tname, str) else kind(tname)
            self.error(
                f"unknown type '{shown}' of {what}{did_you_mean(str(tname), TYPE_NAMES)}; "
                f"expected one of: {', '.join(TYPE_NAMES)}",
                spec.where("type"),
            )
            return None
        return TYPE_NAMES[tname]

    def read_port_decl(self, pname: str, spec: Any, table: LocDict) -> PortDecl | None:
        loc = table.where(pname, value=False)
        if spec is None:
            spec = LocDict()
            spec.loc, spec.key_locs, spec.value_locs = loc, {}, {}
        if not isinstance(spec, LocDict):
            self.error(f"port '{pname}' must be a mapping like {{type: int, direction: in}}, got {kind(spec)}", loc)
            return None
        bad = [k for k in spec if k not in ("type", "direction", "default", "doc")]
        for k in bad:
            self.error(
                f"unknown key '{k}' in port '{pname}'{did_you_mean(k, ('type', 'direction', 'default', 'doc'))}; "
                "expected: type, direction, default, doc",
                spec.where(k, value=False),
            )
        t = self.read_type(spec, f"port '{pname}'")
        direction = spec.get("direction", "in")
        if direction not in ("in", "out", "inout"):
            self.error(
                f"'direction' of port '{pname}' must be in, out or inout, got {direction!r}", spec.where("direction")
            )
            direction = "in"
        default = spec.get("default")
        if t is not None and "default" in spec:
            ok, default = _check_value(default, t)
            if not ok:
                self.error(
                    f"default of port '{pname}' must be {type_name(t)}, got {kind(spec['default'])}",
                    spec.where("default"),
                )
        return PortDecl(pname, t if t is not None else object, direction, default, "default" in spec, loc)

    def read_inputs(self, d: LocDict) -> None:
        raw = d.get("inputs") or _empty(d.where())
        if not isinstance(raw, LocDict):
            self.error(
                f"'inputs' must be a mapping of name -> {{type: ..., default: ...}}, got {kind(raw)}", d.where("inputs")
            )
            return
        for name, spec in raw.items():
            loc = raw.where(name, value=False)
            if not isinstance(spec, LocDict):
                self.error(
                    f"tree input '{name}' must be a mapping like {{type: int, default: 3}}, got {kind(spec)}", loc
                )
                continue
            for k in spec:
                if k not in ("type", "default", "doc"):
                    self.error(
                        f"unknown key '{k}' in tree input '{name}'{did_you_mean(k, ('type', 'default', 'doc'))}; "
                        "expected: type, default, doc",
                        spec.where(k, value=False),
                    )
            t = self.read_type(spec, f"tree input '{name}'")
            if t is None:
                continue
            default = spec.get("default")
            if "default" in spec:
                ok, default = _check_value(default, t)
                if not ok:
                    self.error(
                        f"default of tree input '{name}' must be {type_name(t)}, got {kind(spec['default'])}",
                        spec.where("default"),
                    )
            self.tree_inputs[name] = TreeInput(name, t, default, "default" not in spec, str(spec.get("doc", "")), loc)

    def bind_inputs(self, d: LocDict) -> dict[str, Any]:
        where = d.where("inputs", value=False) if "inputs" in d else Location(d.loc.file, 1, 1)
        for name in self.given_inputs:
            if name not in self.tree_inputs:
                declared = ", ".join(self.tree_inputs) or "none"
                self.error(
                    f"unknown tree input '{name}' given{did_you_mean(name, self.tree_inputs)}; "
                    f"this tree declares: {declared}",
                    where,
                )
        values: dict[str, Any] = {}
        for name, decl in self.tree_inputs.items():
            if name in self.given_inputs:
                ok, value = _check_value(self.given_inputs[name], decl.type)
                if not ok:
                    self.error(
                        f"tree input '{name}' must be {type_name(decl.type)}, got {kind(self.given_inputs[name])} "
                        f"{self.given_inputs[name]!r}",
                        decl.location,
                    )
                    continue
            elif not decl.required:
                value = decl.default
            elif self.validate_only:
                value = _Unknown(decl.type)
            else:
                self.error(f"tree input '{name}' ({type_name(decl.type)}) is required and was not given", decl.location)
                continue
            values[name] = value
        return values

    # ---- building -----------------------------------------------------------------------

    def write(self, key: str, t: Any, loc: Location, who: str, order: int) -> None:
        self.writers.setdefault(key, []).append(_Access(t, loc, who, order))

    def read(self, key: str, t: Any, loc: Location, who: str, order: int, required: bool) -> None:
        self.readers.setdefault(key, []).append(_Access(t, loc, who, order, required))

    def resolve(self, ref: str, scope: _Scope, loc: Location) -> str | None:
        """Absolute blackboard key for ``"{ref}"`` in ``scope`` (new keys land in its namespace)."""
        try:
            add_new_key_to_remapping_table(ref, scope.table, scope.namespace)
            return resolve_key_remapping(ref, scope.table)
        except (ValueError, RuntimeError) as exc:
            self.error(f"cannot wire '{ref}': {exc}", loc)
            return None

    def load_time_value(self, value: Any, scope: _Scope, loc: Location, what: str) -> tuple[bool, Any]:
        """Resolve ``"{name}"`` in a parameter to its value known at load time."""
        ref = _key_name(value)
        if ref is None:
            return True, value
        if ref not in scope.table:
            known = [k for k, v in scope.table.items() if v in self.constants]
            self.error(
                f"{what} refers to '{{{ref}}}', which is not a tree input or a port of this subtree given a "
                f"value{did_you_mean(ref, known)}; parameters are fixed at load time (read blackboard values "
                "through ports)",
                loc,
            )
            return False, None
        key = resolve_key_remapping(value, scope.table)
        if key not in self.constants:
            self.error(
                f"{what} refers to '{{{ref}}}' (blackboard key {key}), whose value is only known while the tree "
                "runs; parameters are fixed at load time (read blackboard values through ports)",
                loc,
            )
            return False, None
        return True, self.constants[key]

    def build(
        self, node: Any, loc: Location, scope: _Scope, default_name: str = ""
    ) -> py_trees.behaviour.Behaviour | None:
        if not isinstance(node, LocDict):
            if isinstance(node, str) and node in self.registry:
                self.error(f"a node must be a mapping; write {{skill: {node}}}", loc)
            else:
                self.error(f"a node must be a mapping with one of: {', '.join(KINDS)}; got {kind(node)}", loc)
            return None
        kinds = [k for k in node if k in KINDS]
        if not kinds:
            common = ("name", "child", "params", "ports", "remap", "memory", "policy", "synchronise")
            first = next((key for key in node if key not in common), next(iter(node), ""))
            self.error(
                f"unknown node kind '{first}'{did_you_mean(str(first), KINDS)}; a node has one of: {', '.join(KINDS)}",
                node.where(first, value=False) if first else node.where(),
            )
            return None
        if len(kinds) > 1:
            self.error(
                f"a node has exactly one kind, this one has {' and '.join(kinds)}", node.where(kinds[1], value=False)
            )
            return None
        k = kinds[0]
        name = node.get("name", default_name)
        if not isinstance(name, str):
            self.error(f"'name' must be a string, got {kind(name)}", node.where("name"))
            name = ""
        self.order += 1
        order = self.order
        if k in COMPOSITES:
            b = self.build_composite(k, node, name, scope)
        elif k in DECORATORS:
            b = self.build_decorator(k, node, name, scope)
        elif k == "skill":
            b = self.build_skill(node, name, scope, order)
        else:
            b = self.build_subtree(node, name, scope, order)
        if b is not None and b.id not in self.nodes:
            self.nodes[b.id] = NodeInfo(
                k if k != "skill" else f"skill:{node['skill']}", node.where(k, value=False), scope.namespace
            )
        return b

    def check_node_keys(self, node: LocDict, k: str, allowed: tuple[str, ...]) -> None:
        allowed = (k, "name", *allowed)
        for key in node:
            if key not in allowed:
                self.error(
                    f"unknown key '{key}' in a {k} node{did_you_mean(key, allowed)}; expected: {', '.join(allowed)}",
                    node.where(key, value=False),
                )

    def build_children(self, node: LocDict, k: str, scope: _Scope) -> list[py_trees.behaviour.Behaviour] | None:
        children = node[k]
        if not isinstance(children, LocList):
            self.error(f"'{k}' takes the list of its children, got {kind(children)}", node.where(k))
            return None
        if not children:
            self.error(f"'{k}' has no children", node.where(k))
        built = [self.build(c, children.where(i), scope) for i, c in enumerate(children)]
        if any(b is None for b in built):
            return None
        return typing.cast(list[py_trees.behaviour.Behaviour], built)

    def build_composite(self, k: str, node: LocDict, name: str, scope: _Scope) -> py_trees.behaviour.Behaviour | None:
        if k == "parallel":
            self.check_node_keys(node, k, ("policy", "synchronise"))
        elif k in ("sequence", "fallback"):
            self.check_node_keys(node, k, ("memory",))
        else:
            self.check_node_keys(node, k, ())
        children = self.build_children(node, k, scope)
        title = name or k.replace("_", " ").title().replace(" ", "")
        memory = True
        if "memory" in node:
            memory = node["memory"]
            if not isinstance(memory, bool):
                self.error(f"'memory' must be true or false, got {kind(memory)}", node.where("memory"))
                memory = True
        if k == "parallel":
            policy = self.parallel_policy(node, children)
            if children is None or policy is None:
                return None
            return py_trees.composites.Parallel(name=title, policy=policy, children=children)
        if children is None:
            return None
        if k in ("sequence", "reactive_sequence"):
            return py_trees.composites.Sequence(name=title, memory=memory and k == "sequence", children=children)
        return py_trees.composites.Selector(name=title, memory=memory and k == "fallback", children=children)

    def parallel_policy(
        self, node: LocDict, children: list[py_trees.behaviour.Behaviour] | None
    ) -> ParallelPolicy.Base | None:
        raw = node.get("policy", "success_on_all")
        sync = node.get("synchronise", None)
        if sync is not None and not isinstance(sync, bool):
            self.error(f"'synchronise' must be true or false, got {kind(sync)}", node.where("synchronise"))
            return None
        if raw == "success_on_all":
            return ParallelPolicy.SuccessOnAll(synchronise=True if sync is None else sync)
        if raw == "success_on_one":
            if sync:
                self.error(
                    "'synchronise' applies to success_on_all and success_on_selected only", node.where("synchronise")
                )
            return ParallelPolicy.SuccessOnOne()
        if isinstance(raw, LocDict) and list(raw) == ["success_on_selected"]:
            names = raw["success_on_selected"]
            if not isinstance(names, LocList) or not names or not all(isinstance(n, str) for n in names):
                self.error("success_on_selected takes a list of child names", raw.where("success_on_selected"))
                return None
            if children is None:
                return None
            by_name = {c.name: c for c in children}
            chosen = []
            for i, n in enumerate(names):
                if n not in by_name:
                    self.error(f"no child named '{n}' in this parallel{did_you_mean(n, by_name)}", names.where(i))
                    return None
                chosen.append(by_name[n])
            return ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=True if sync is None else sync)
        shown = raw if isinstance(raw, str) else kind(raw)
        hint = did_you_mean(shown, ("success_on_all", "success_on_one", "success_on_selected"))
        self.error(f"unknown parallel policy '{shown}'{hint}; expected {_policy_desc()}", node.where("policy"))
        return None

    def build_decorator(self, k: str, node: LocDict, name: str, scope: _Scope) -> py_trees.behaviour.Behaviour | None:
        self.check_node_keys(node, k, ("child",))
        title = name or k.replace("_", " ").title().replace(" ", "")
        if "child" not in node:
            self.error(f"'{k}' needs a 'child' node", node.where(k, value=False))
            return None
        arg_loc = node.where(k)
        if k == "guard":
            condition = self.build(node[k], arg_loc, scope)
            child = self.build(node["child"], node.where("child"), scope)
            if condition is None or child is None:
                return None
            return Guard(name=title, condition=condition, child=child)
        if k == "for_each":
            return self.build_for_each(node, title, scope)
        arg = node[k]
        ok, arg = self.load_time_value(arg, scope, arg_loc, f"'{k}'")
        child = self.build(node["child"], node.where("child"), scope)
        if not ok or child is None:
            return None
        unknown = isinstance(arg, _Unknown)
        if k in ("retry", "repeat"):
            if unknown:
                arg = 1
            low = 0 if k == "retry" else -1
            if not isinstance(arg, int) or isinstance(arg, bool) or arg < low or (k == "repeat" and arg == 0):
                what = (
                    "the number of retries after a failure (an integer >= 0)"
                    if k == "retry"
                    else "the number of successes (an integer >= 1, or -1 for ever)"
                )
                self.error(f"'{k}' takes {what}, got {arg!r}", arg_loc)
                return None
            if k == "retry":
                return py_trees.decorators.Retry(name=title, child=child, num_failures=arg + 1)
            if arg == -1:
                return py_trees.decorators.SuccessIsRunning(name=title, child=child)
            return py_trees.decorators.Repeat(name=title, child=child, num_success=arg)
        if k == "timeout":
            if unknown:
                arg = 1.0
            if isinstance(arg, bool) or not isinstance(arg, int | float) or arg <= 0:
                self.error(f"'timeout' takes the time limit in seconds (a number > 0), got {arg!r}", arg_loc)
                return None
            return Timeout(name=title, child=child, duration=float(arg))
        if k == "run_once":
            policies = {
                None: OneShotPolicy.ON_COMPLETION,
                "on_completion": OneShotPolicy.ON_COMPLETION,
                "on_success": OneShotPolicy.ON_SUCCESSFUL_COMPLETION,
            }
            if arg not in policies:
                self.error(f"'run_once' takes nothing, on_completion or on_success, got {arg!r}", arg_loc)
                return None
            return py_trees.decorators.OneShot(name=title, child=child, policy=policies[arg])
        if arg is not None:
            self.error(f"'{k}' takes no argument (write '{k}:' alone), got {arg!r}", arg_loc)
            return None
        cls: Any = {
            "inverter": py_trees.decorators.Inverter,
            "force_success": py_trees.decorators.FailureIsSuccess,
            "force_failure": py_trees.decorators.SuccessIsFailure,
        }[k]
        return typing.cast(py_trees.behaviour.Behaviour, cls(name=title, child=child))

    def build_for_each(self, node: LocDict, title: str, scope: _Scope) -> py_trees.behaviour.Behaviour | None:
        spec = node["for_each"]
        loc = node.where("for_each")
        form = 'for_each: {items: "{list_key}", item: "{item_key}"}'
        if not isinstance(spec, LocDict) or set(spec) != {"items", "item"}:
            self.error(f"'for_each' takes the list to walk and where each item goes: {form}", loc)
            return None
        keys = {}
        for part in ("items", "item"):
            value = spec[part]
            if _key_name(value) is None:
                self.error(
                    f"'{part}' of for_each must be a blackboard key, written \"{{key}}\" ({form})", spec.where(part)
                )
                return None
            keys[part] = self.resolve(value, scope, spec.where(part))
        self.order += 1
        order = self.order
        if keys["items"] is not None:
            self.read(keys["items"], list, spec.where("items"), "the items of for_each", order, True)
        if keys["item"] is not None:
            self.write(keys["item"], object, spec.where("item"), "the item of for_each", order)
        child = self.build(node["child"], node.where("child"), scope)
        if child is None or keys["items"] is None or keys["item"] is None:
            return None
        return ForEach(name=title, child=child, source_key=keys["items"], target_key=keys["item"])

    def build_skill(self, node: LocDict, name: str, scope: _Scope, order: int) -> py_trees.behaviour.Behaviour | None:
        self.check_node_keys(node, "skill", ("params", "ports"))
        skill = node["skill"]
        sloc = node.where("skill")
        if not isinstance(skill, str):
            self.error(f"'skill' takes a skill name, got {kind(skill)}", sloc)
            return None
        cls = self.skill_class(skill, sloc)
        if cls is None:
            return None
        title = name or skill
        who = f"skill '{skill}'" + (f" ('{name}')" if name and name != skill else "")
        # parameters
        raw_params = node.get("params") or _empty(node.where())
        params: dict[str, Any] = {}
        unknown_value = False
        decls = getattr(cls, "PARAMETERS", {})
        if not isinstance(raw_params, LocDict):
            self.error(f"'params' must be a mapping of name: value, got {kind(raw_params)}", node.where("params"))
            raw_params = _empty(node.where())
        n_errors = len(self.errors)
        for pname, value in raw_params.items():
            ploc = raw_params.where(pname)
            if pname not in decls:
                takes = ", ".join(sorted(decls)) or "none"
                self.error(
                    f"unknown parameter '{pname}' of skill '{skill}'{did_you_mean(pname, decls)}; it takes: {takes}",
                    raw_params.where(pname, value=False),
                )
                continue
            ok, value = self.load_time_value(value, scope, ploc, f"parameter '{pname}'")
            if not ok:
                continue
            if isinstance(value, _Unknown):
                unknown_value = True
                if not _compatible(value.type, decls[pname].type):
                    self.error(
                        f"parameter '{pname}' of skill '{skill}' is {type_name(decls[pname].type)}, but is given a "
                        f"tree input of type {type_name(value.type)}",
                        ploc,
                    )
                continue
            try:
                params[pname] = decls[pname].check(pname, value)
            except ConfigError as exc:
                self.error(f"{exc.message} (skill '{skill}')", ploc)
        for pname, decl in decls.items():
            if decl.required and pname not in raw_params:
                self.error(
                    f"missing required parameter '{pname}' of skill '{skill}' ({decl.doc or type_name(decl.type)})",
                    sloc,
                )
        # ports
        remaps, consts = self.skill_ports(node, cls, skill, who, scope, order)
        if len(self.errors) > n_errors:
            return None
        if unknown_value:
            return _Placeholder(name=title)
        try:
            b = cls(name=title, **params)
        except PinsertError as exc:
            self.error(f"skill '{skill}' refused its parameters: {exc}", sloc)
            return None
        except Exception as exc:
            self.error(f"skill '{skill}' ({self.registry.entry(skill).target}) failed to build: {exc!r}", sloc)
            return None
        for port, value in consts.items():
            key = (
                f"{scope.namespace.rstrip('/')}/_const/{sanitize_name_for_blackboard_use(title)}_{b.id.hex[:8]}/{port}"
            )
            remaps[port] = key
            self.constants[key] = value
        try:
            b.setup_ports(port_remappings=remaps, subtree_namespace=scope.namespace)
        except Exception as exc:
            self.error(f"skill '{skill}': cannot wire its ports: {exc}", sloc)
            return None
        return typing.cast(py_trees.behaviour.Behaviour, b)

    def skill_class(self, skill: str, loc: Location) -> Any:
        if skill in self.skill_classes:
            return self.skill_classes[skill]
        try:
            cls = self.registry.get(skill)
        except RegistryError as exc:
            self.error(str(exc), loc)
            self.skill_classes[skill] = None
            return None
        if not (
            isinstance(cls, type) and issubclass(cls, PortsMixin) and issubclass(cls, py_trees.behaviour.Behaviour)
        ):
            self.error(f"skill '{skill}' ({self.registry.entry(skill).target}) is not a pinsert Skill class", loc)
            cls = None
        self.skill_classes[skill] = cls
        return cls

    def skill_ports(
        self, node: LocDict, cls: Any, skill: str, who: str, scope: _Scope, order: int
    ) -> tuple[dict[str, str], dict[str, Any]]:
        raw = node.get("ports") or _empty(node.where())
        if not isinstance(raw, LocDict):
            self.error(
                f"'ports' must be a mapping of port: \"{{key}}\" or constant, got {kind(raw)}", node.where("ports")
            )
            raw = _empty(node.where())
        ins, outs = cls.input_ports(), cls.output_ports()
        remaps: dict[str, str] = {}
        consts: dict[str, Any] = {}
        for port, value in raw.items():
            ploc = raw.where(port)
            if port not in ins and port not in outs:
                listing = ", ".join([f"{p} (in)" for p in ins] + [f"{p} (out)" for p in outs]) or "none"
                self.error(
                    f"skill '{skill}' has no port '{port}'{did_you_mean(port, [*ins, *outs])}; its ports: {listing}",
                    raw.where(port, value=False),
                )
                continue
            ref = _key_name(value)
            info = ins.get(port) or outs[port]
            if ref is None:
                if port in outs:
                    self.error(
                        f"output port '{port}' of skill '{skill}' must be wired to a blackboard key, "
                        'written "{key}"',
                        ploc,
                    )
                    continue
                if isinstance(value, str) and ("{" in value or "}" in value):
                    self.error(f'malformed key reference {value!r}; write "{{key}}"', ploc)
                    continue
                ok, conv = _check_value(value, info.data_type)
                if not ok:
                    self.error(
                        f"port '{port}' of skill '{skill}' takes {type_name(info.data_type)}, "
                        f"got {kind(value)} {value!r}",
                        ploc,
                    )
                    continue
                consts[port] = conv
                continue
            key = self.resolve(value, scope, ploc)
            if key is None:
                continue
            remaps[port] = key
            if port in ins:
                required = bool(info.required) and not info.has_default
                self.read(key, info.data_type, ploc, f"port '{port}' of {who}", order, required)
            else:
                self.write(key, info.data_type, ploc, f"port '{port}' of {who}", order)
        for port, info in ins.items():
            if port not in raw and info.required and not info.has_default:
                self.error(
                    f"required input port '{port}' ({type_name(info.data_type)}) of skill '{skill}' is not wired; "
                    f'add ports: {{{port}: "{{key}}"}} or a constant',
                    node.where("skill"),
                )
        return remaps, consts

    def build_subtree(self, node: LocDict, name: str, scope: _Scope, order: int) -> py_trees.behaviour.Behaviour | None:
        self.check_node_keys(node, "subtree", ("remap",))
        sub = node["subtree"]
        sloc = node.where("subtree")
        if not isinstance(sub, str):
            self.error(f"'subtree' takes a subtree name, got {kind(sub)}", sloc)
            return None
        if sub not in self.subtrees:
            defined = ", ".join(sorted(self.subtrees)) or "none"
            self.error(f"unknown subtree '{sub}'{did_you_mean(sub, self.subtrees)}; defined: {defined}", sloc)
            return None
        if sub in scope.stack:
            self.error(f"subtree '{sub}' uses itself: {' -> '.join((*scope.stack, sub))}", sloc)
            return None
        d = self.subtrees[sub]
        raw = node.get("remap") or _empty(node.where())
        if not isinstance(raw, LocDict):
            self.error(
                f"'remap' must be a mapping of port: \"{{key}}\" or constant, got {kind(raw)}", node.where("remap")
            )
            raw = _empty(node.where())
        inst = name or sub
        ns = py_trees.blackboard.Blackboard.absolute_name(scope.namespace, sanitize_name_for_blackboard_use(inst))
        base, n = ns, 2
        while ns in self.namespaces:
            ns, n = f"{base}_{n}", n + 1
        self.namespaces.add(ns)
        who = f"subtree '{sub}'" + (f" ('{name}')" if name and name != sub else "")
        table = self.subtree_table(d, raw, scope, ns, who, order)
        if table is None:
            return None
        return self.build(d.root, d.root_location, _Scope(ns, table, (*scope.stack, sub)), default_name=inst)

    def subtree_table(
        self, d: SubtreeDef, raw: Any, scope: _Scope, ns: str, who: str, order: int
    ) -> dict[str, str] | None:
        n_errors = len(self.errors)
        table: dict[str, str] = {}
        known = set(d.ports) | d.used_keys
        for port, value in raw.items():
            ploc = raw.where(port)
            if port not in known:
                listing = ", ".join(sorted(known)) or "none"
                self.error(
                    f"subtree '{d.name}' has no port '{port}' to remap{did_you_mean(port, known)}; "
                    f"its ports and keys: {listing}",
                    raw.where(port, value=False),
                )
                continue
            decl = d.ports.get(port)
            ref = _key_name(value)
            if ref is None:
                if decl is not None and decl.direction != "in":
                    self.error(
                        f"port '{port}' of subtree '{d.name}' is an output; wire it to a key, written \"{{key}}\"", ploc
                    )
                    continue
                if isinstance(value, str) and ("{" in value or "}" in value):
                    self.error(f'malformed key reference {value!r}; write "{{key}}"', ploc)
                    continue
                t = decl.type if decl is not None else object
                ok, conv = _check_value(value, t)
                if not ok:
                    self.error(
                        f"port '{port}' of subtree '{d.name}' takes {type_name(t)}, got {kind(value)} {value!r}", ploc
                    )
                    continue
                ckey = py_trees.blackboard.Blackboard.absolute_name(ns, port)
                self.constants[ckey] = conv
                self.write(ckey, t if decl is not None else _type_of(conv), ploc, f"the remap of {who}", order - 1)
                table[port] = ckey
                continue
            key = self.resolve(value, scope, ploc)
            if key is None:
                continue
            table[port] = key
            if decl is not None:
                if decl.direction in ("in", "inout"):
                    # type only: the subtree's own nodes check that something writes it first
                    self.read(key, decl.type, ploc, f"port '{port}' of {who}", order, False)
                if decl.direction in ("out", "inout"):
                    self.write(key, decl.type, ploc, f"port '{port}' of {who}", order)
        for port, decl in d.ports.items():
            if port in table or port in raw:
                continue
            key = py_trees.blackboard.Blackboard.absolute_name(ns, port)
            if decl.has_default:
                self.constants[key] = decl.default
                self.write(
                    key, decl.type, decl.location, f"the default of port '{port}' of subtree '{d.name}'", order - 1
                )
                table[port] = key
            elif decl.direction == "in":
                self.error(
                    f"input port '{port}' ({type_name(decl.type)}) of subtree '{d.name}' is not given; "
                    f'add remap: {{{port}: "{{key}}"}} or a constant',
                    raw.where() if isinstance(raw, LocDict) and raw else d.location,
                )
        if len(self.errors) > n_errors:
            return None
        return table

    # ---- whole-tree checks --------------------------------------------------------------

    def check_data_flow(self) -> None:
        for key, writes in self.writers.items():
            first = writes[0]
            for w in writes[1:]:
                if not (_compatible(w.type, first.type) and _compatible(first.type, w.type)):
                    self.error(
                        f"blackboard key '{key}' is written as {type_name(w.type)} by {w.who}, but as "
                        f"{type_name(first.type)} by {first.who} at {first.location}",
                        w.location,
                    )
        for key, reads in self.readers.items():
            writes = self.writers.get(key, [])
            for r in reads:
                for w in writes:
                    if not _compatible(w.type, r.type):
                        self.error(
                            f"blackboard key '{key}' is read as {type_name(r.type)} by {r.who}, but written as "
                            f"{type_name(w.type)} by {w.who} at {w.location}",
                            r.location,
                        )
                        break
                if not r.required:
                    continue
                if not writes:
                    self.error(
                        f"{r.who} reads '{key}', but nothing in the tree writes it and no tree input supplies it",
                        r.location,
                    )
                elif all(w.order >= r.order for w in writes):
                    first = min(writes, key=lambda w: w.order)
                    self.error(
                        f"{r.who} reads '{key}' before anything writes it (first written by {first.who} at "
                        f"{first.location})",
                        r.location,
                    )


def _type_of(value: Any) -> Any:
    for t in (bool, int, float, str, list, dict):
        if isinstance(value, t):
            return t
    return object


def _load(path: str | Path, inputs: dict[str, Any] | None, registry: Registry[Any], validate_only: bool) -> LoadedTree:
    p = Path(path)
    ld = _Loader(registry, inputs, validate_only)
    d = ld.read_file(p, (), None)
    if d is None:
        raise ConfigError.collect(ld.errors or [ConfigError("cannot read the tree", Location(str(p)))])
    ld.read_inputs(d)
    values = ld.bind_inputs(d)
    table: dict[str, str] = {}
    for name, value in values.items():
        key = f"/{name}"
        table[name] = key
        ld.constants[key] = value
        ld.write(key, ld.tree_inputs[name].type, ld.tree_inputs[name].location, f"tree input '{name}'", 0)
    scope = _Scope("/", table, ())
    root: py_trees.behaviour.Behaviour | None = None
    if "root" in d and "main" in d:
        ld.error(
            "give either 'root' (the tree itself) or 'main' (the subtree to run), not both",
            d.where("main", value=False),
        )
    elif "root" in d:
        root = ld.build(d["root"], d.where("root"), scope)
    elif "main" in d:
        main = d["main"]
        if not isinstance(main, str) or main not in ld.subtrees:
            shown = main if isinstance(main, str) else kind(main)
            defined = ", ".join(sorted(ld.subtrees)) or "none"
            ld.error(
                f"'main' names no subtree: '{shown}'{did_you_mean(str(shown), ld.subtrees)}; defined: {defined}",
                d.where("main"),
            )
        else:
            sd = ld.subtrees[main]
            for port, decl in sd.ports.items():
                if port not in table and decl.has_default:
                    table[port] = f"/{port}"
                    ld.constants[f"/{port}"] = decl.default
                    ld.write(
                        f"/{port}", decl.type, decl.location, f"the default of port '{port}' of subtree '{main}'", 0
                    )
                elif port not in table and decl.direction == "in":
                    ld.error(
                        f"input port '{port}' of the main subtree '{main}' is fed by the tree input of the same name; "
                        f"declare it under 'inputs'",
                        decl.location,
                    )
                elif port in table and port in ld.tree_inputs and not _compatible(ld.tree_inputs[port].type, decl.type):
                    ld.error(
                        f"port '{port}' of the main subtree '{main}' is {type_name(decl.type)}, but tree input "
                        f"'{port}' is {type_name(ld.tree_inputs[port].type)}",
                        decl.location,
                    )
            root = ld.build(sd.root, sd.root_location, _Scope("/", table, (main,)), default_name=main)
    elif not ld.errors:
        ld.error(
            "a tree file needs 'root: NODE' (the tree) or 'main: SUBTREE' (which subtree to run)",
            Location(str(p), 1, 1),
        )
    if not ld.errors:
        ld.check_data_flow()
    if ld.errors or root is None:
        errors = sorted(
            ld.errors, key=lambda e: (e.location.file, e.location.line, e.location.col) if e.location else ("", 0, 0)
        )
        raise ConfigError.collect(errors or [ConfigError("the tree could not be built", Location(str(p)))])
    keys = {k: v[0].type for k, v in ld.writers.items()}
    for k, v in ld.readers.items():
        keys.setdefault(k, v[0].type)
    count = sum(1 for _ in root.iterate())
    if not validate_only:
        for key, value in ld.constants.items():
            if not isinstance(value, _Unknown):
                py_trees.blackboard.Blackboard.set(key, value)
    return LoadedTree(root=root, path=p, inputs=values, node_count=count, nodes=ld.nodes, keys=keys)


def load_tree(path: str | Path, inputs: dict[str, Any] | None = None, registry: Registry[Any] = SKILLS) -> LoadedTree:
    """Read, check and build the tree in ``path``.

    Tree inputs and constants are written to the py_trees blackboard, so the tree is ready to
    tick. Nothing touches a cell: skills get it later, from ``setup(cell=..., clock=...)``.

    Args:
        path: The tree file.
        inputs: Values for the tree's declared inputs.
        registry: Where skill names are looked up.

    Returns:
        The built tree.

    Raises:
        ConfigError: with every problem found (``.errors``), each ``FILE:LINE:COL: message``.
    """
    return _load(path, inputs, registry, validate_only=False)


def validate(
    path: str | Path, inputs: dict[str, Any] | None = None, registry: Registry[Any] = SKILLS
) -> list[ConfigError]:
    """Check a tree file without running it; return every problem found (empty when fine).

    Required tree inputs need not be given: their values are taken as unknown, and
    parameters fed from them are checked for type only.
    """
    try:
        _load(path, inputs, registry, validate_only=True)
    except ConfigError as exc:
        return list(exc.errors)
    return []
