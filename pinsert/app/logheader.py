"""What every tick log's header says about the run: tree, cell, seed, inputs, pinsert's version and commit.

Tree runs (``pinsert run TREE``) and job runs (:func:`pinsert.app.jobs.run_job`) both give
:class:`pinsert.bt.ticklog.TickLog` this mapping, so their headers carry the same fields
(the tick log adds the tree's files and their digests itself).
"""

from __future__ import annotations

import os
import socket
from pathlib import Path
from typing import Any

import pinsert
from pinsert.app.about import git_state


def run_meta(tree: Any, cell: str | Path | None, seed: int, **extra: Any) -> dict[str, Any]:
    """The header fields of a run of ``tree`` (a ``LoadedTree``) on ``cell`` with ``seed``.

    Args:
        tree: The loaded tree (its ``path`` and ``inputs`` are recorded).
        cell: The cell file, or None for a run with no cell.
        seed: The simulated cell's seed.
        **extra: Further fields (a job's name and file).
    """
    return {
        "tree": str(tree.path),
        **extra,
        "cell": str(cell) if cell else "",
        "seed": seed,
        "inputs": tree.inputs,
        "pinsert_version": pinsert.__version__,
        "commit": git_state(),
        "writer": {"pid": os.getpid(), "host": socket.gethostname()},  # pinsert show --follow: is it alive?
    }


def writer_gone(header: dict[str, Any]) -> bool:
    """Whether the process that writes a log (its header's ``writer``) has ended, seen from this machine.

    False when it cannot be told: no ``writer`` in the header, or another host.
    """
    writer = header.get("writer")
    if not isinstance(writer, dict) or writer.get("host") != socket.gethostname():
        return False
    pid = writer.get("pid")
    if isinstance(pid, bool) or not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, another user's
        return False
    return False
