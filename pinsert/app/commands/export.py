"""``pinsert export --format btcpp TREE``: a tree file as BehaviorTree.CPP v4 XML (Groot2 opens it)."""

from __future__ import annotations

import argparse
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command


def run(args: argparse.Namespace) -> int:
    """Write the tree's XML to ``--out`` or standard output."""
    from pinsert.bt.btcpp import export_xml

    xml = export_xml(Path(args.tree))
    if args.out:
        Path(args.out).write_text(xml, encoding="utf-8")
        print(f"wrote {args.out}")
    else:
        print(xml, end="")
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("tree", metavar="TREE", help="a tree file")
    p.add_argument("--format", choices=("btcpp",), default="btcpp",
                   help="btcpp: BehaviorTree.CPP v4 XML with its TreeNodesModel, as Groot2 reads it (default)")
    p.add_argument("--out", metavar="FILE", help="write here instead of standard output")


COMMAND = Command(
    name="export",
    help="write a tree as BehaviorTree.CPP v4 XML (for Groot2)",
    description="Write a tree file, its subtrees flattened into one document, as BehaviorTree.CPP v4 XML with a "
    "TreeNodesModel declaring every skill it uses with its parameters and ports.",
    arguments=_arguments,
    run=run,
)
