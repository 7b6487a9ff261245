"""``pinsert hal check CELL [--move]``: open every device of a cell and check it answers."""

from __future__ import annotations

import argparse

from pinsert.app.commands.base import Command


def run(args: argparse.Namespace) -> int:
    """Delegate to :func:`pinsert.app.halcheck.main`."""
    from pinsert.app import halcheck

    argv = [args.cell, "--seed", str(args.seed)] + (["--move"] if args.move else [])
    return int(halcheck.main(argv) or 0)


def _arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="hal_command", metavar="ACTION")
    sub.required = True
    check = sub.add_parser("check", help="open every device of a cell and check it answers",
                           description="Open every device of CELL and check it answers.")
    check.add_argument("cell", metavar="CELL", help="cell config: a file, or a name on the search path (e.g. sim)")
    check.add_argument("--move", action="store_true", help="also make small, safe moves")
    check.add_argument("--seed", type=int, default=0, metavar="N", help="seed of simulated devices (default 0)")


COMMAND = Command(
    name="hal",
    help="check a cell's devices",
    description="Hardware checks.",
    arguments=_arguments,
    run=run,
)
