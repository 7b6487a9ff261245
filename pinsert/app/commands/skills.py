"""``pinsert skills [--json]``: every registered skill, with its parameters, ports and what it commands."""

from __future__ import annotations

import argparse
import json
from typing import Any

from pinsert.app.commands.base import EXIT_BAD_INPUT, EXIT_OK, Command, err


def _type_name(t: Any) -> str:
    from pinsert.bt.loader import type_name

    return type_name(t)


def _parameters(cls: Any) -> list[dict[str, Any]]:
    from pinsert.bt.skill import REQUIRED

    params = []
    for pname, p in getattr(cls, "PARAMETERS", {}).items():
        entry: dict[str, Any] = {"name": pname, "type": _type_name(p.type), "required": p.default is REQUIRED}
        entry["default"] = None if p.default is REQUIRED else p.default
        if p.doc:
            entry["doc"] = p.doc
        if p.choices is not None:
            entry["choices"] = list(p.choices)
        if p.min is not None:
            entry["min"] = p.min
        if p.max is not None:
            entry["max"] = p.max
        params.append(entry)
    return params


def _ports(table: dict[str, Any], direction: str) -> list[dict[str, Any]]:
    out = []
    for pname, info in table.items():
        e: dict[str, Any] = {"name": pname, "direction": direction, "type": _type_name(info.data_type)}
        e["required"] = bool(info.required) and not info.has_default
        if info.has_default:
            e["default"] = info.default_value
        if info.description:
            e["doc"] = info.description
        out.append(e)
    return out


def _commands(cls: Any) -> list[str] | str:
    """What the skill commands (``Skill.COMMANDS``): resource names, or ``"everything"`` when it declares nothing."""
    from pinsert.bt.skill import EVERY_RESOURCE

    commands: frozenset[str] = getattr(cls, "COMMANDS", frozenset())
    return "everything" if commands is EVERY_RESOURCE else sorted(commands)


def describe_skill(name: str, cls: Any) -> dict[str, Any]:
    """What ``pinsert skills --json`` prints for one skill."""
    return {
        "name": name,
        "summary": cls.summary() if hasattr(cls, "summary") else "",
        "commands": _commands(cls),
        "parameters": _parameters(cls),
        "inputs": _ports(cls.input_ports(), "in"),
        "outputs": _ports(cls.output_ports(), "out"),
    }


def _print_text(described: list[dict[str, Any]]) -> None:
    for d in described:
        print(f"{d['name']} - {d['summary']}")
        commands = d["commands"]
        if commands == "everything":
            print("    commands: everything (it declares no COMMANDS: it runs beside no branch that commands)")
        else:
            print(f"    commands: {', '.join(commands) or 'nothing'}")
        for p in d["parameters"]:
            default = "required" if p["required"] else f"= {p['default']!r}"
            doc = f"  {p['doc']}" if p.get("doc") else ""
            print(f"    param {p['name']}: {p['type']} {default}{doc}")
        for p in d["inputs"] + d["outputs"]:
            req = "" if p["required"] or p["direction"] == "out" else " (optional)"
            doc = f"  {p['doc']}" if p.get("doc") else ""
            print(f"    {p['direction']:<3}   {p['name']}: {p['type']}{req}{doc}")


def run(args: argparse.Namespace) -> int:
    """List every registered skill; exit status 2 when one of them cannot be loaded."""
    from pinsert.base.registry import RegistryError
    from pinsert.bt.registry import SKILLS

    described, failed = [], []
    for name in SKILLS.names():
        try:
            described.append(describe_skill(name, SKILLS.get(name)))
        except RegistryError as exc:
            failed.append(str(exc))
    if args.json:
        print(json.dumps(described, indent=2, default=str))
    else:
        _print_text(described)
    for f in failed:
        err(f"pinsert: {f}")
    return EXIT_BAD_INPUT if failed else EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print a JSON list of objects")


COMMAND = Command(
    name="skills",
    help="list every skill",
    description="List every registered skill.",
    arguments=_arguments,
    run=run,
)
