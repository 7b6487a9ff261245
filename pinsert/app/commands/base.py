"""What a command of ``pinsert`` is: a name, its help, its arguments and the function that runs it.

Each command is one module of :mod:`pinsert.app.commands` that defines ``COMMAND``; the
command line (:mod:`pinsert.app.cli`) builds one sub-parser per command and calls its ``run``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pinsert.base.errors import PinsertError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_BUG = 0, 1, 2, 3
"""Exit status: success, the tree or job failed, bad input, a bug in pinsert."""


class UsageError(PinsertError):
    """The command line asks for something impossible (exit status 2)."""


@dataclass(frozen=True)
class Command:
    """One command of ``pinsert``.

    Attributes:
        name: What the user types (``pinsert NAME``).
        help: One line for ``pinsert --help``.
        description: The paragraph of ``pinsert NAME --help``.
        arguments: Adds the command's arguments to its sub-parser.
        run: Runs the command with the parsed arguments; returns the exit status.
    """

    name: str
    help: str
    description: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def err(text: str) -> None:
    """Print a message for the user on stderr."""
    print(text, file=sys.stderr)


def fresh_dir(wanted: Path | None, default: Path) -> Path:
    """The directory a run writes to, never one that already holds a run.

    Args:
        wanted: The directory the user asked for (``--out``), or None.
        default: The directory to use when none was asked for.

    Returns:
        ``wanted`` when it is new or empty; without ``wanted``, ``default``, or the first of
        ``default-2``, ``default-3``, ... that does not exist yet (the choice is printed).

    Raises:
        UsageError: ``wanted`` already holds files (an earlier run's results are never overwritten),
            or the directory cannot be created (``/proc/x``, ``/dev/full/x``, no permission).
    """
    if wanted is not None:
        if wanted.exists() and (not wanted.is_dir() or any(wanted.iterdir())):
            raise UsageError(f"--out {wanted} already holds files (an earlier run?): give a new or empty "
                             "directory; pinsert never overwrites a run")
        return _created(wanted, "--out")
    out, n = default, 1
    while out.exists():
        n += 1
        out = default.with_name(f"{default.name}-{n}")
    if n > 1:
        print(f"{default} exists: this run writes to {out}")
    return _created(out, "the run's directory")


def _created(path: Path, what: str) -> Path:
    """``path``, created now (so a directory that cannot be made is refused before anything runs)."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{what} {path}: cannot create this directory ({exc.strerror or exc}); "
                         "give a directory pinsert may write") from None
    return path
