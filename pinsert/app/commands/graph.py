"""``pinsert graph TREE_OR_LOG``: the tree as a diagram (svg, png, dot or Mermaid), coloured at a tick of a log."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command, UsageError


def _is_log(path: Path) -> bool:
    return path.suffix == ".jsonl" or path.name.endswith(".jsonl.gz")


def run(args: argparse.Namespace) -> int:
    """Draw the tree of a tree file, or of a run's tick log (coloured as it stood after ``--tick``)."""
    from pinsert.bt import graph
    from pinsert.bt.loader import load_tree

    path = Path(args.source)
    status = None
    if _is_log(path):
        from pinsert.bt.ticklog import read

        data = read(path)
        tree_file = data.header.get("tree")
        if not isinstance(tree_file, str) or not tree_file:
            raise UsageError(f"{path}: the log does not name its tree file (a job's log); draw the tree file instead")
        inputs = data.header.get("inputs")
        tree = load_tree(tree_file, inputs=inputs if isinstance(inputs, dict) else None)
        if data.records:
            first, last = data.records[0]["tick"], data.records[-1]["tick"]
            if args.tick is not None and not first <= args.tick <= last:
                raise UsageError(f"--tick {args.tick} is outside the log (ticks {first} to {last})")
            tick = last if args.tick is None else args.tick
            status = graph.statuses_from_log(tree, data.nodes, data.state_at(tick).status)
    else:
        if args.tick is not None:
            raise UsageError("--tick needs a tick log (ticks.jsonl), not a tree file")
        tree = load_tree(path)
    fmt = args.format or (Path(args.out).suffix.lstrip(".") if args.out else "mermaid")
    out = graph.render(tree, fmt, status, collapse=args.collapse)
    if args.out:
        Path(args.out).write_bytes(out)
        print(f"wrote {args.out}")
    elif fmt in ("svg", "png") and sys.stdout.isatty():
        raise UsageError(f"--format {fmt} writes binary data: give --out FILE")
    else:
        sys.stdout.buffer.write(out)
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", metavar="TREE_OR_LOG", help="a tree file, or a run's tick log (ticks.jsonl)")
    p.add_argument("--tick", type=int, metavar="N",
                   help="colour each node by its status after tick N of the log (default: the last tick)")
    p.add_argument("--format", choices=("svg", "png", "dot", "mermaid"),
                   help="default: from --out's suffix, else mermaid (svg and png need graphviz's dot)")
    p.add_argument("--out", metavar="FILE", help="write here instead of standard output")
    p.add_argument("--collapse", action="store_true", help="draw each use of a subtree as one node")


COMMAND = Command(
    name="graph",
    help="draw a tree (svg, png, dot or mermaid), coloured by status at a tick of a log",
    description="Draw a tree file, or the tree of a run's tick log coloured by status at a tick.",
    arguments=_arguments,
    run=run,
)
