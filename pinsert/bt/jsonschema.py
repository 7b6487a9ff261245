"""A JSON Schema of the tree file format, with every registered skill, its parameters and its ports.

Editors check and complete tree files with it as they are typed: VS Code's YAML extension
(Red Hat) reads the schema named on a file's first line::

    # yaml-language-server: $schema=../docs/tree.schema.json

``pinsert schema --out docs/tree.schema.json`` writes it (draft-07, which that extension
supports fully). The schema states what can be known from one file: node kinds and their
keys, each skill's parameters (type, default, choices, bounds, description) and ports (a
``"{key}"`` or, on an input port, a constant of the port's type). What needs the whole tree
(subtree names from includes, the data flow, types across subtrees) is left to
``pinsert validate``.
"""

from __future__ import annotations

from typing import Any

from pinsert.base.registry import Registry, RegistryError
from pinsert.bt.loader.model import FORMAT_VERSION
from pinsert.bt.loader.porttypes import type_name, type_names
from pinsert.bt.registry import SKILLS
from pinsert.bt.skill import EVERY_RESOURCE

__all__ = ["KEY_PATTERN", "SCHEMA_ID", "tree_schema"]

SCHEMA_ID = "https://pinsert.invalid/schemas/tree-1.json"
"""The schema's ``$id`` (a name, not a place it is served from)."""

KEY_PATTERN = r"^\{[^{}]+\}$"
"""A blackboard key reference, ``"{key}"``."""

_KEY = {"type": "string", "pattern": KEY_PATTERN, "description": 'a blackboard key, written "{key}"'}
_JSON_TYPES = {int: "integer", float: "number", str: "string", bool: "boolean", list: "array", dict: "object"}


def value_schema(t: Any) -> dict[str, Any]:
    """The JSON Schema of a value of Python type ``t`` (no constraint for a type JSON cannot state)."""
    if t in _JSON_TYPES:
        return {"type": _JSON_TYPES[t]}
    return {}


def _or_key(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, _KEY]} if schema else {}


def _param_schema(param: Any) -> dict[str, Any]:
    s = value_schema(param.type)
    if param.choices is not None:
        s["enum"] = list(param.choices)
    if param.min is not None:
        s["minimum"] = param.min
    if param.max is not None:
        s["maximum"] = param.max
    out: dict[str, Any] = {**_or_key(s), "description": f"{param.doc} ({type_name(param.type)})".strip()}
    if not param.required and param.default is not None:
        out["default"] = param.default
    return out


def _commands_text(cls: Any) -> str:
    """What a skill commands, for an editor's hover (a parallel's branches must command different things)."""
    commands: frozenset[str] = getattr(cls, "COMMANDS", frozenset())
    summary = cls.summary() if hasattr(cls, "summary") else ""
    if commands is EVERY_RESOURCE:
        owned = "commands: everything (it declares nothing; it runs beside no branch that commands something)"
    else:
        owned = f"commands: {', '.join(sorted(commands)) or 'nothing'}"
    return f"{summary} ({owned})".strip()


def _skill_rule(name: str, cls: Any) -> dict[str, Any]:
    """``if skill == name then`` its parameters and ports."""
    params = getattr(cls, "PARAMETERS", {})
    ins, outs = cls.input_ports(), cls.output_ports()
    ports: dict[str, Any] = {}
    for port, info in ins.items():
        ports[port] = {**_or_key(value_schema(info.data_type)),
                       "description": f"in, {type_name(info.data_type)}: {info.description}"}
        if info.has_default and isinstance(info.default_value, int | float | str | bool):
            ports[port]["default"] = info.default_value
    for port, info in outs.items():
        ports[port] = {**_KEY, "description": f"out, {type_name(info.data_type)}: {info.description}"}
    then: dict[str, Any] = {"properties": {
        "skill": {"description": _commands_text(cls)},
        "params": {"type": "object", "properties": {p: _param_schema(d) for p, d in params.items()},
                   "additionalProperties": False},
        "ports": {"type": "object", "properties": ports, "additionalProperties": False},
    }}
    required = [p for p, d in params.items() if d.required]
    if required:
        then["required"] = ["params"]
        then["properties"]["params"]["required"] = required
    return {"if": {"properties": {"skill": {"const": name}}, "required": ["skill"]}, "then": then}


def _kind(kind: str, value: dict[str, Any], doc: str, **extra: Any) -> dict[str, Any]:
    props = {kind: {**value, "description": doc}, "name": {"type": "string", "description": "shown in logs"}}
    props.update(extra)
    return {"type": "object", "required": [kind], "properties": props, "additionalProperties": False}


def _nodes(skills: dict[str, Any]) -> dict[str, Any]:
    node = {"$ref": "#/definitions/node"}
    children = {"type": "array", "items": node, "minItems": 1}
    memory = {"type": "boolean", "default": True, "description": "false: re-check earlier children every tick"}
    child = {"child": node}
    number_or_key = {"anyOf": [{"type": "number", "exclusiveMinimum": 0}, _KEY]}
    policy = {"anyOf": [{"enum": ["success_on_all", "success_on_one"]},
                        {"type": "object", "required": ["success_on_selected"], "additionalProperties": False,
                         "properties": {"success_on_selected": {"type": "array", "items": {"type": "string"}}}}]}
    kinds = [
        _kind("sequence", children, "children in order; fails at the first failure", memory=memory),
        _kind("fallback", children, "children in order until one succeeds", memory=memory),
        _kind("reactive_sequence", children, "a sequence without memory"),
        _kind("reactive_fallback", children, "a fallback without memory"),
        _kind("parallel", children, "ticks every child every tick; no two branches command the same thing",
              policy=policy, synchronise={"type": "boolean"}),
        _kind("retry", {"anyOf": [{"type": "integer", "minimum": 0}, _KEY]}, "retries after a failure", **child),
        _kind("timeout", number_or_key, "seconds of the tree's clock", **child),
        _kind("repeat", {"anyOf": [{"type": "integer", "minimum": -1}, _KEY]}, "successes to run (-1: for ever)",
              **child),
        _kind("inverter", {"type": "null"}, "success <-> failure", **child),
        _kind("force_success", {"type": "null"}, "failure becomes success", **child),
        _kind("force_failure", {"type": "null"}, "success becomes failure", **child),
        _kind("run_once", {"enum": [None, "on_completion", "on_success"]}, "run the child to completion once",
              **child),
        _kind("for_each", {"type": "object", "required": ["items", "item"], "additionalProperties": False,
                           "properties": {"items": _KEY, "item": _KEY}}, "the child once per item", **child),
        _kind("guard", node, "a condition ticked before every tick of the child", **child),
        _kind("subtree", {"type": "string"}, "a subtree of this file or an included one",
              remap={"type": "object"}, autoremap={"type": "boolean"}),
        {**_kind("skill", {"enum": sorted(skills)}, "a registered skill (pinsert skills)",
                 params={"type": "object"}, ports={"type": "object"}, autoremap={"type": "boolean"}),
         "allOf": [_skill_rule(name, cls) for name, cls in sorted(skills.items())]},
    ]
    for k in kinds:
        k["required"] = [*k["required"], *(["child"] if "child" in k["properties"] else [])]
    return {"anyOf": kinds}


def _declaration(types: list[str], with_direction: bool) -> dict[str, Any]:
    props: dict[str, Any] = {"type": {"enum": types, "default": "any"}, "default": {},
                             "doc": {"type": "string"}}
    if with_direction:
        props["direction"] = {"enum": ["in", "out", "inout"], "default": "in"}
    return {"type": ["object", "null"] if with_direction else "object", "properties": props,
            "additionalProperties": False}


def tree_schema(registry: Registry[Any] = SKILLS) -> dict[str, Any]:
    """The JSON Schema (draft-07) of a tree file, with every skill of ``registry``.

    A skill that fails to import is left out (``pinsert skills`` names the failure).
    """
    skills = {}
    for name in registry.names():
        try:
            skills[name] = registry.get(name)
        except RegistryError:
            continue
    types = type_names(registry)
    subtree = {"type": "object", "required": ["root"], "additionalProperties": False, "properties": {
        "description": {"type": "string"},
        "ports": {"type": "object", "additionalProperties": _declaration(types, True)},
        "root": {"$ref": "#/definitions/node"},
    }}
    return {
        "$schema": "http://json-schema.org/draft-07/schema#",
        "$id": SCHEMA_ID,
        "title": "pinsert behaviour tree",
        "description": "A pinsert tree file (docs/trees.md).",
        "type": "object",
        "required": ["pinsert_tree"],
        "additionalProperties": False,
        "properties": {
            "pinsert_tree": {"const": FORMAT_VERSION, "description": "the format version"},
            "description": {"type": "string"},
            "inputs": {"type": "object", "additionalProperties": _declaration(types, False)},
            "include": {"anyOf": [{"type": "string"}, {"type": "array", "items": {"type": "string"}}]},
            "main": {"type": "string", "description": "the subtree to run"},
            "root": {"$ref": "#/definitions/node"},
            "subtrees": {"type": "object", "additionalProperties": subtree},
        },
        "definitions": {"node": _nodes(skills)},
    }
