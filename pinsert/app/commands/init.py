"""``pinsert init DIR``: write a starter cell project (:mod:`pinsert.app.init`)."""

from __future__ import annotations

import argparse
import shlex

from pinsert.app.commands.base import EXIT_OK, Command


def run(args: argparse.Namespace) -> int:
    """Write the project; list its files and say what to run next."""
    from pinsert.app.init import init_project

    written = init_project(args.dir)
    for path in written:
        print(f"wrote {path}")
    print(f"next: cd {shlex.quote(args.dir)} && pinsert run && pytest")
    return EXIT_OK


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", metavar="DIR", help="a new or empty folder")


COMMAND = Command(
    name="init",
    help="write a starter cell project",
    description="Write a starter cell project into DIR: a job, a tree that includes pinsert's library, a "
    "connector, a simulated cell and a test of a skill against the mocked HAL. Then: cd DIR && pinsert run "
    "&& pytest.",
    arguments=_arguments,
    run=run,
)
