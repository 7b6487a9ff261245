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

``autoremap: true`` on a ``skill`` or ``subtree`` node wires each of its ports not written
under ``ports``/``remap`` to the key of the port's own name (BehaviorTree.CPP's
``_autoremap``; see :mod:`pinsert.bt.loader.subtrees` for subtrees). Subtree ports and tree
inputs may name the types skills pass each other (``type: Reference``), resolved through
:data:`pinsert.bt.loader.porttypes.PORT_TYPES`, so type checks reach across subtrees.

Loading runs in three steps, one module each: read the files (:mod:`.files`), build the nodes
(:mod:`.build`, :mod:`.leaves`, :mod:`.subtrees`), check the data flow of the whole tree
(:mod:`.dataflow`). The behaviours they build beyond plain py_trees ones live in
:mod:`pinsert.bt.nodes`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import py_trees

from pinsert.base.errors import ConfigError, Location
from pinsert.base.registry import Registry
from pinsert.base.yamlio import LocDict, did_you_mean, kind
from pinsert.bt.loader.build import Builder
from pinsert.bt.loader.dataflow import DataFlow
from pinsert.bt.loader.files import FileReader
from pinsert.bt.loader.model import COMPOSITES, DECORATORS, FORMAT_VERSION, KINDS, LEAVES, Scope
from pinsert.bt.loader.porttypes import PORT_TYPES, TYPE_NAMES, Unknown, compatible, type_name
from pinsert.bt.nodes import ForEach, Guard, LoadedTree, NodeInfo, Timeout
from pinsert.bt.registry import SKILLS

__all__ = [
    "COMPOSITES",
    "DECORATORS",
    "FORMAT_VERSION",
    "KINDS",
    "LEAVES",
    "PORT_TYPES",
    "TYPE_NAMES",
    "ForEach",
    "Guard",
    "LoadedTree",
    "NodeInfo",
    "Timeout",
    "load_tree",
    "refuse_cell_skills",
    "type_name",
    "validate",
]


class _Loader(Builder, FileReader, DataFlow):
    """Reads, builds and checks one tree file (each step in its own module)."""

    def bind_tree_inputs(self, d: LocDict) -> tuple[dict[str, Any], dict[str, str]]:
        """The tree inputs' values, and the root remapping table that makes each a key at the top."""
        self.read_inputs(d)
        values = self.bind_inputs(d)
        table: dict[str, str] = {}
        for name, value in values.items():
            key = f"/{name}"
            table[name] = key
            self.constants[key] = value
            self.write(key, self.tree_inputs[name].type, self.tree_inputs[name].location, f"tree input '{name}'", 0)
        return values, table

    def build_top(self, d: LocDict, table: dict[str, str]) -> py_trees.behaviour.Behaviour | None:
        """The tree of the main file: its ``root``, or its ``main`` subtree."""
        if "root" in d and "main" in d:
            self.error(
                "give either 'root' (the tree itself) or 'main' (the subtree to run), not both",
                d.where("main", value=False),
            )
        elif "root" in d:
            return self.build(d["root"], d.where("root"), Scope("/", table, ()))
        elif "main" in d:
            return self.build_main(d, table)
        elif not self.errors:
            self.error(
                "a tree file needs 'root: NODE' (the tree) or 'main: SUBTREE' (which subtree to run)",
                Location(d.loc.file, 1, 1),
            )
        return None

    def build_main(self, d: LocDict, table: dict[str, str]) -> py_trees.behaviour.Behaviour | None:
        """The ``main`` subtree, each of its ports fed by the tree input of its name (or its default)."""
        main = d["main"]
        if not isinstance(main, str) or main not in self.subtrees:
            shown = main if isinstance(main, str) else kind(main)
            defined = ", ".join(sorted(self.subtrees)) or "none"
            self.error(
                f"'main' names no subtree: '{shown}'{did_you_mean(str(shown), self.subtrees)}; defined: {defined}",
                d.where("main"),
            )
            return None
        sd = self.subtrees[main]
        for port, decl in sd.ports.items():
            if port not in table and decl.has_default:
                table[port] = f"/{port}"
                self.constants[f"/{port}"] = decl.default
                self.write(f"/{port}", decl.type, decl.location, f"the default of port '{port}' of subtree '{main}'", 0)
            elif port not in table and decl.direction == "in":
                self.error(
                    f"input port '{port}' of the main subtree '{main}' is fed by the tree input of the same name; "
                    f"declare it under 'inputs'",
                    decl.location,
                )
            elif port in table and port in self.tree_inputs and not compatible(self.tree_inputs[port].type, decl.type):
                self.error(
                    f"port '{port}' of the main subtree '{main}' is {type_name(decl.type)}, but tree input "
                    f"'{port}' is {type_name(self.tree_inputs[port].type)}",
                    decl.location,
                )
        return self.build(sd.root, sd.root_location, Scope("/", table, (main,)), default_name=main)

    def sorted_errors(self) -> list[ConfigError]:
        """Every error once (a subtree used twice repeats its own), in file and line order."""
        unique = list({str(e): e for e in self.errors}.values())
        return sorted(
            unique, key=lambda e: (e.location.file, e.location.line, e.location.col) if e.location else ("", 0, 0)
        )


def checked_build(
    path: str | Path, inputs: dict[str, Any] | None, registry: Registry[Any], validate_only: bool
) -> tuple[_Loader, dict[str, Any], py_trees.behaviour.Behaviour]:
    """Read, build and check the tree in ``path``: the loader (its writers, readers, constants), the inputs, the root.

    Raises:
        ConfigError: with every problem found, in file and line order.
    """
    p = Path(path)
    ld = _Loader(registry, inputs, validate_only)
    d = ld.read_file(p, (), None)
    if d is None:
        raise ConfigError.collect(ld.errors or [ConfigError("cannot read the tree", Location(str(p)))])
    values, table = ld.bind_tree_inputs(d)
    root = ld.build_top(d, table)
    if not ld.errors:
        ld.check_data_flow()
    if ld.errors or root is None:
        raise ConfigError.collect(ld.sorted_errors() or [ConfigError("the tree could not be built", Location(str(p)))])
    return ld, values, root


def _load(path: str | Path, inputs: dict[str, Any] | None, registry: Registry[Any], validate_only: bool) -> LoadedTree:
    p = Path(path)
    ld, values, root = checked_build(p, inputs, registry, validate_only)
    keys = {k: v[0].type for k, v in ld.writers.items()}
    for k, v in ld.readers.items():
        keys.setdefault(k, v[0].type)
    count = sum(1 for _ in root.iterate())
    if not validate_only:
        for key, value in ld.constants.items():
            if not isinstance(value, Unknown):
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


def refuse_cell_skills(tree: LoadedTree) -> None:
    """Refuse a tree that would run with no cell (``--no-cell``) but holds skills that need one.

    A skill class says it needs a cell with a true class attribute ``NEEDS_CELL`` (every
    :class:`pinsert.skills.base.CellSkill` does).

    Raises:
        ConfigError: one located error per such skill, naming it.
    """
    errors = []
    for node in tree.root.iterate():
        if getattr(type(node), "NEEDS_CELL", False):
            info = tree.nodes.get(node.id)
            what = info.kind.removeprefix("skill:") if info is not None else type(node).__name__
            named = f" ({node.name})" if node.name != what else ""
            errors.append(ConfigError(
                f"skill '{what}'{named} needs a cell: run it on one (--cell CELL, default sim), not --no-cell",
                info.location if info is not None else Location(str(tree.path)),
            ))
    if errors:
        unique = {str(e): e for e in errors}.values()
        raise ConfigError.collect(sorted(unique, key=lambda e: (str(e.location.file), e.location.line)
                                         if e.location else ("", 0)))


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
