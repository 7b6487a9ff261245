"""The ``pinsert`` command: the parser, logging, and errors turned into exit statuses.

Each command is one module of :mod:`pinsert.app.commands` (a new command goes there).
Exit status: 0 success, 1 the tree (or job) failed, 2 bad input (a wrong file, option or
device; the message says where), 3 pinsert itself failed (a bug: please report it). A user's
mistake never shows a Python traceback; set ``PINSERT_DEBUG=1`` to see one for a bug.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence

from pinsert.app.about import version_text
from pinsert.app.commands import COMMANDS
from pinsert.app.commands.base import EXIT_BAD_INPUT, EXIT_BUG, EXIT_FAILED, EXIT_OK, UsageError, err
from pinsert.base.errors import ConfigError, PinsertError

__all__ = ["EXIT_BAD_INPUT", "EXIT_BUG", "EXIT_FAILED", "EXIT_OK", "UsageError", "build_parser", "main"]

log = logging.getLogger(__name__)


class _Version(argparse.Action):
    """``--version``: the version (and the commit) is looked up only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, help: str | None = None) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: object,
                 option_string: str | None = None) -> None:
        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser: one sub-parser per command of :data:`pinsert.app.commands.COMMANDS`."""
    p = argparse.ArgumentParser(
        prog="pinsert",
        description="Run behaviour trees on an uncalibrated, vision- and force-guided pin-insertion cell.",
        epilog="exit status: 0 success, 1 the tree or job failed, 2 bad input, 3 a bug in pinsert",
    )
    p.add_argument("--version", action=_Version, help="print the version (and the git commit, in a checkout) and exit")
    p.add_argument("-v", "--verbose", action="count", default=0, help="log more (-v info, -vv debug)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for command in COMMANDS:
        cp = sub.add_parser(command.name, help=command.help, description=command.description)
        command.arguments(cp)
        cp.set_defaults(func=command.run)
    return p


_HANDLER: logging.Handler | None = None


def _configure_logging(verbose: int) -> None:
    global _HANDLER
    root = logging.getLogger()
    if _HANDLER is not None:
        root.removeHandler(_HANDLER)
    handler = _HANDLER = logging.StreamHandler(sys.stderr)
    handler.setLevel(logging.WARNING if verbose == 0 else logging.INFO if verbose == 1 else logging.DEBUG)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    if verbose:
        logging.getLogger("pinsert").setLevel(handler.level)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinsert`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help, --version (0) or a usage error (2)
        return int(exc.code or 0)
    _configure_logging(args.verbose)
    try:
        return int(args.func(args))
    except ConfigError as exc:
        for e in exc.errors:
            err(str(e))
        return EXIT_BAD_INPUT
    except PinsertError as exc:
        err(f"pinsert: {exc}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        err("pinsert: interrupted")
        return EXIT_FAILED
    except BrokenPipeError:  # `pinsert skills | head`: the reader has seen enough; say nothing more
        _quiet_stdout()
        return EXIT_OK
    except Exception as exc:
        if os.environ.get("PINSERT_DEBUG"):
            raise
        err(f"pinsert: internal error: {type(exc).__name__}: {exc}")
        err("this is a bug in pinsert; run again with PINSERT_DEBUG=1 to see where")
        return EXIT_BUG


def _quiet_stdout() -> None:
    """Point standard output at /dev/null, so that flushing it at exit raises no second BrokenPipeError."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (a test's captured stdout)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
