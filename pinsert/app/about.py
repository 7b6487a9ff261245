"""What pinsert this is: its version and, when it runs from a git checkout, the commit."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pinsert
from pinsert.base import resources


def git_state(where: Path | None = None) -> str:
    """The checkout's short commit, with ``+dirty`` when it has local changes ("" outside a checkout).

    Args:
        where: A folder inside the checkout (default: the one pinsert runs from, if any).
    """
    folder = where or resources.checkout()
    if folder is None:
        return ""
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=folder, capture_output=True, text=True,
                              timeout=10, check=False).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder,
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return head + ("+dirty" if head and dirty else "")


def version_text() -> str:
    """``pinsert 0.1.0``, plus ``(git abc1234)`` when pinsert runs from a checkout."""
    commit = git_state()
    return f"pinsert {pinsert.__version__}" + (f" (git {commit})" if commit else "")
