"""``pinsert import FILE.xml``: BehaviorTree.CPP v4 XML (a tree edited in Groot2) as a pinsert tree file."""

from __future__ import annotations

import argparse
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command, UsageError


def run(args: argparse.Namespace) -> int:
    """Write the YAML to ``--out`` (then check it) or standard output."""
    from pinsert.base import yamlio
    from pinsert.bt.btcpp import import_xml
    from pinsert.bt.loader import validate

    text = import_xml(yamlio.read_text(args.file), source=args.file)
    if not args.out:
        print(text, end="")
        return EXIT_OK
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists; give --force to overwrite it")
    out.write_text(text, encoding="utf-8")
    errors = validate(out)
    if errors:
        from pinsert.base.errors import ConfigError

        raise ConfigError.collect(errors)
    print(f"wrote {out}: ok")
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE.xml", help="BehaviorTree.CPP v4 XML")
    p.add_argument("--out", metavar="TREE", help="write the tree file here (and check it) instead of standard output")
    p.add_argument("--force", action="store_true", help="overwrite --out")


COMMAND = Command(
    name="import",
    help="turn BehaviorTree.CPP v4 XML (from Groot2) into a pinsert tree file",
    description="Turn BehaviorTree.CPP v4 XML into a pinsert tree file: the main tree becomes root, the others "
    "subtrees, attribute text typed by the skills' parameters and ports.",
    arguments=_arguments,
    run=run,
)
