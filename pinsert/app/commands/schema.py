"""``pinsert schema``: the JSON Schema of tree files, with every registered skill, for editors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command


def run(args: argparse.Namespace) -> int:
    """Write the schema to ``--out`` or standard output."""
    from pinsert.bt.jsonschema import tree_schema

    text = json.dumps(tree_schema(), indent=1, ensure_ascii=False) + "\n"
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        print(text, end="")
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", metavar="FILE", help="write here (e.g. docs/tree.schema.json) instead of standard output")


COMMAND = Command(
    name="schema",
    help="write the JSON Schema of tree files (for VS Code's YAML extension)",
    description="Write a JSON Schema (draft-07) of the tree format with every registered skill, its parameters and "
    "ports. Name it on a tree file's first line: # yaml-language-server: $schema=PATH",
    arguments=_arguments,
    run=run,
)
