"""Building subtree nodes: a namespace per use, and the remapping table that wires the subtree's ports.

Semantics are BehaviorTree.CPP's, through py_trees' parser helpers: each use of a subtree
gets its own blackboard namespace, and only the keys remapped at the use reach outside it.
``autoremap: true`` is BehaviorTree.CPP's ``_autoremap``, limited to the subtree's declared
ports: every declared port not listed under ``remap`` and without a default is wired to the
caller's key of the same name (a port with a default keeps it unless remapped explicitly).
"""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.ports_utils import sanitize_name_for_blackboard_use

from pinsert.base.errors import Location
from pinsert.base.yamlio import LocDict, did_you_mean, kind
from pinsert.bt.loader.leaves import _PORTS_FORM, LeafBuilder
from pinsert.bt.loader.model import Origin, Scope, SubtreeDef, key_name
from pinsert.bt.loader.porttypes import type_name, type_of


class SubtreeBuilder(LeafBuilder):
    """Builds ``subtree`` nodes (and, through :class:`LeafBuilder`, skills)."""

    def build_subtree(self, node: LocDict, name: str, scope: Scope, order: int) -> py_trees.behaviour.Behaviour | None:
        """A ``subtree`` node: the subtree's root, built in a namespace of its own."""
        self.check_node_keys(node, "subtree", ("remap", "autoremap"))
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
        raw = self.mapping(node, "remap", _PORTS_FORM)
        entries = [(port, value, raw.where(port), raw.where(port, value=False)) for port, value in raw.items()]
        if self.autoremap(node):
            aloc = node.where("autoremap")
            auto = [p for p, decl in d.ports.items() if p not in raw and not decl.has_default]
            entries += [(p, f"{{{p}}}", aloc, aloc) for p in auto]
        inst = name or sub
        ns = py_trees.blackboard.Blackboard.absolute_name(scope.namespace, sanitize_name_for_blackboard_use(inst))
        base, n = ns, 2
        while ns in self.namespaces:
            ns, n = f"{base}_{n}", n + 1
        self.namespaces.add(ns)
        who = f"subtree '{sub}'" + (f" ('{name}')" if name and name != sub else "")
        inner = Scope(ns, {}, (*scope.stack, sub))
        if not self.subtree_table(d, entries, raw, scope, inner, who, order):
            return None
        return self.build(d.root, d.root_location, inner, default_name=inst)

    def subtree_table(
        self,
        d: SubtreeDef,
        entries: list[tuple[str, Any, Location, Location]],
        raw: LocDict,
        scope: Scope,
        inner: Scope,
        who: str,
        order: int,
    ) -> bool:
        """Fill ``inner``'s remapping table from the remaps (port, value, where) of one use; False after errors."""
        n_errors = len(self.errors)
        known = set(d.ports) | d.used_keys
        for port, value, ploc, port_loc in entries:
            if port not in known:
                listing = ", ".join(sorted(known)) or "none"
                self.error(
                    f"subtree '{d.name}' has no port '{port}' to remap{did_you_mean(port, known)}; "
                    f"its ports and keys: {listing}",
                    port_loc,
                )
                continue
            if key_name(value) is None:
                self.remap_constant(d, port, value, ploc, inner, who, order)
            else:
                self.remap_key(d, port, value, ploc, scope, inner, who + ("" if port in raw else " (autoremap)"), order)
        for port, decl in d.ports.items():
            if port in inner.table or port in raw:
                continue
            key = py_trees.blackboard.Blackboard.absolute_name(inner.namespace, port)
            if decl.has_default:
                self.constants[key] = decl.default
                self.write(
                    key, decl.type, decl.location, f"the default of port '{port}' of subtree '{d.name}'", order - 1
                )
                inner.table[port] = key
            elif decl.direction == "in":
                self.error(
                    f"input port '{port}' ({type_name(decl.type)}) of subtree '{d.name}' is not given; "
                    f'add remap: {{{port}: "{{key}}"}} or a constant',
                    raw.where() if raw else d.location,
                )
        return len(self.errors) == n_errors

    def remap_constant(
        self, d: SubtreeDef, port: str, value: Any, ploc: Location, inner: Scope, who: str, order: int
    ) -> None:
        """A constant given to a port of a subtree use: written to the port's key in its namespace."""
        decl = d.ports.get(port)
        if decl is not None and decl.direction != "in":
            self.error(f"port '{port}' of subtree '{d.name}' is an output; wire it to a key, written \"{{key}}\"", ploc)
            return
        t = decl.type if decl is not None else object
        ok, conv = self.port_constant(port, value, t, False, f"subtree '{d.name}'", ploc)
        if not ok:
            return
        ckey = py_trees.blackboard.Blackboard.absolute_name(inner.namespace, port)
        self.constants[ckey] = conv
        self.write(ckey, t if decl is not None else type_of(conv), ploc, f"the remap of {who}", order - 1)
        inner.table[port] = ckey
        inner.origins[port] = Origin(ploc, f"the constant given to port '{port}' of {who}")

    def remap_key(
        self, d: SubtreeDef, port: str, value: str, ploc: Location, scope: Scope, inner: Scope, who: str, order: int
    ) -> None:
        """A port of a subtree use wired to a key of the caller; the port's declared type is checked against it."""
        key = self.resolve(value, scope, ploc)
        if key is None:
            return
        inner.table[port] = key
        outer = scope.origins.get(str(key_name(value)))
        inner.origins[port] = outer or Origin(ploc, f"port '{port}' of {who}")
        decl = d.ports.get(port)
        if decl is None:
            return
        if decl.direction in ("in", "inout"):
            # type only: the subtree's own nodes check that something writes it first
            self.read(key, decl.type, ploc, f"port '{port}' of {who}", order, False, outer)
        if decl.direction in ("out", "inout"):
            self.write(key, decl.type, ploc, f"port '{port}' of {who}", order, outer, declared=True)
