"""``pinsert show LOG [--tick N]``: summarise a run's tick log, or show the tree at one tick."""

from __future__ import annotations

import argparse

from pinsert.app.commands.base import EXIT_OK, Command, UsageError


def run(args: argparse.Namespace) -> int:
    """Summarise a tick log, or print the tree at one tick."""
    from pinsert.bt.show import render_tree, summary
    from pinsert.bt.ticklog import read

    data = read(args.log)
    if args.tick is None:
        print(summary(data))
        return EXIT_OK
    if not data.records:
        raise UsageError(f"{args.log} holds no ticks")
    first, last = data.records[0]["tick"], data.records[-1]["tick"]
    if not first <= args.tick <= last:
        raise UsageError(f"--tick {args.tick} is outside the log (ticks {first} to {last})")
    print(render_tree(data, args.tick))
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", help="a tick log (ticks.jsonl)")
    p.add_argument("--tick", type=int, metavar="N", help="print the tree as it stood after tick N")


COMMAND = Command(
    name="show",
    help="summarise a tick log, or show the tree at one tick",
    description="Summarise a tick log, or print the tree and blackboard at one tick.",
    arguments=_arguments,
    run=run,
)
