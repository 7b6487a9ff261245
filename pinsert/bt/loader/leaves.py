"""Building skill nodes: their parameters (fixed at load time) and their ports (wired to blackboard keys)."""

from __future__ import annotations

import typing
from typing import Any

import py_trees
from py_trees.parsers.behaviour_tree_xml import resolve_key_remapping
from py_trees.ports import PortsMixin
from py_trees.ports_utils import sanitize_name_for_blackboard_use

from pinsert.base.errors import ConfigError, Location, PinsertError
from pinsert.base.registry import RegistryError
from pinsert.base.yamlio import LocDict, did_you_mean, kind
from pinsert.bt.loader.model import Context, Scope, empty_map, key_name
from pinsert.bt.loader.porttypes import Unknown, check_value, compatible, type_name
from pinsert.bt.nodes import Placeholder

_PORTS_FORM = 'a mapping of port: "{key}" or constant'


class LeafBuilder(Context):
    """Builds ``skill`` nodes; :class:`~pinsert.bt.loader.build.Builder` adds every other kind."""

    def build(
        self, node: Any, loc: Location, scope: Scope, default_name: str = ""
    ) -> py_trees.behaviour.Behaviour | None:
        """Build any node (implemented by the full builder)."""
        raise NotImplementedError

    def mapping(self, node: LocDict, key: str, form: str) -> LocDict:
        """The mapping under ``key`` of ``node`` (empty when not written, or after an error)."""
        raw = node.get(key) or empty_map(node.where())
        if not isinstance(raw, LocDict):
            self.error(f"'{key}' must be {form}, got {kind(raw)}", node.where(key))
            return empty_map(node.where())
        return raw

    def autoremap(self, node: LocDict) -> bool:
        """Whether the node asks for ``autoremap: true`` (every port not written wired to the key of its name)."""
        flag = node.get("autoremap", False)
        if not isinstance(flag, bool):
            self.error(f"'autoremap' must be true or false, got {kind(flag)}", node.where("autoremap"))
            return False
        return flag

    def load_time_value(self, value: Any, scope: Scope, loc: Location, what: str) -> tuple[bool, Any]:
        """Resolve ``"{name}"`` in a parameter to its value known at load time."""
        ref = key_name(value)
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
        try:
            key = resolve_key_remapping("{" + ref + "}", scope.table)  # ref as key_name read it (stripped)
        except (ValueError, RuntimeError) as exc:
            self.error(f"{what} refers to '{{{ref}}}', which cannot be resolved: {exc}", loc)
            return False, None
        if key not in self.constants:
            self.error(
                f"{what} refers to '{{{ref}}}' (blackboard key {key}), whose value is only known while the tree "
                "runs; parameters are fixed at load time (read blackboard values through ports)",
                loc,
            )
            return False, None
        return True, self.constants[key]

    def check_node_keys(self, node: LocDict, k: str, allowed: tuple[str, ...]) -> None:
        """An error for each key of ``node`` that a ``k`` node does not take."""
        allowed = (k, "name", *allowed)
        for key in node:
            if key not in allowed:
                self.error(
                    f"unknown key '{key}' in a {k} node{did_you_mean(key, allowed)}; expected: {', '.join(allowed)}",
                    node.where(key, value=False),
                )

    def build_skill(self, node: LocDict, name: str, scope: Scope, order: int) -> py_trees.behaviour.Behaviour | None:
        """A ``skill`` node: the skill built with its parameters, its ports wired."""
        self.check_node_keys(node, "skill", ("params", "ports", "autoremap"))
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
        n_errors = len(self.errors)
        params = self.skill_params(node, cls, skill, scope)
        remaps, consts = self.skill_ports(node, cls, skill, who, scope, order)
        if len(self.errors) > n_errors or params is None:
            return None
        if any(isinstance(v, Unknown) for v in params.values()):
            return Placeholder(name=title)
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

    def skill_params(self, node: LocDict, cls: Any, skill: str, scope: Scope) -> dict[str, Any] | None:
        """The checked parameters of a skill node (an :class:`Unknown` for a value only known later)."""
        raw_params = self.mapping(node, "params", "a mapping of name: value")
        params: dict[str, Any] = {}
        decls = getattr(cls, "PARAMETERS", {})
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
            if isinstance(value, Unknown):
                params[pname] = value
                if not compatible(value.type, decls[pname].type):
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
                    node.where("skill"),
                )
        return params if len(self.errors) == n_errors else None

    def skill_class(self, skill: str, loc: Location) -> Any:
        """The class registered as ``skill`` (None after an error, reported once per name)."""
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
        self, node: LocDict, cls: Any, skill: str, who: str, scope: Scope, order: int
    ) -> tuple[dict[str, str], dict[str, Any]]:
        """Wire the ports of a skill node: port -> absolute key, and port -> constant."""
        raw = self.mapping(node, "ports", _PORTS_FORM)
        ins, outs = cls.input_ports(), cls.output_ports()
        entries = [(port, value, raw.where(port), raw.where(port, value=False)) for port, value in raw.items()]
        if self.autoremap(node):
            aloc = node.where("autoremap")
            entries += [(p, f"{{{p}}}", aloc, aloc) for p in [*ins, *outs] if p not in raw]
        remaps: dict[str, str] = {}
        consts: dict[str, Any] = {}
        for port, value, ploc, port_loc in entries:
            if port not in ins and port not in outs:
                listing = ", ".join([f"{p} (in)" for p in ins] + [f"{p} (out)" for p in outs]) or "none"
                self.error(
                    f"skill '{skill}' has no port '{port}'{did_you_mean(port, [*ins, *outs])}; its ports: {listing}",
                    port_loc,
                )
                continue
            info = ins.get(port) or outs[port]
            ref = key_name(value)
            if ref is None:
                ok, conv = self.port_constant(port, value, info.data_type, port in outs, f"skill '{skill}'", ploc)
                if ok:
                    consts[port] = conv
                continue
            key = self.resolve(value, scope, ploc)
            if key is None:
                continue
            remaps[port] = key
            origin = scope.origins.get(ref)
            what = f"port '{port}' of {who}" + ("" if port in raw else " (autoremap)")
            if port in ins:
                required = bool(info.required) and not info.has_default
                self.read(key, info.data_type, ploc, what, order, required, origin)
            else:
                self.write(key, info.data_type, ploc, what, order, origin)
        for port, info in ins.items():
            if port not in raw and info.required and not info.has_default and port not in remaps:
                self.error(
                    f"required input port '{port}' ({type_name(info.data_type)}) of skill '{skill}' is not wired; "
                    f'add ports: {{{port}: "{{key}}"}} or a constant',
                    node.where("skill"),
                )
        return remaps, consts

    def port_constant(self, port: str, value: Any, t: Any, output: bool, owner: str, loc: Location) -> tuple[bool, Any]:
        """Check a constant given to a port of ``owner`` (a skill or a subtree); returns (ok, value)."""
        if output:
            self.error(f"output port '{port}' of {owner} must be wired to a blackboard key, written \"{{key}}\"", loc)
            return False, None
        if isinstance(value, str) and ("{" in value or "}" in value):
            self.error(f'malformed key reference {value!r}; write "{{key}}"', loc)
            return False, None
        ok, conv = check_value(value, t)
        if not ok:
            self.error(f"port '{port}' of {owner} takes {type_name(t)}, got {kind(value)} {value!r}", loc)
        return ok, conv
