"""``pinsert init DIR``: write a starter cell project that runs and passes its tests as written.

The project holds a job, a tree that includes pinsert's library of subtrees, a connector
layout, a simulated cell and a test of a skill against the mocked HAL (the files of
``pinsert/app/starter-project/``, plus copies of the installed ``circular7`` connector and ``sim``
cell). Run from the project folder, pinsert finds the project's files first
(:mod:`pinsert.base.resources`), so ``pinsert init DIR && cd DIR && pinsert run && pytest``
works straight away.
"""

from __future__ import annotations

import logging
from pathlib import Path

from pinsert.base import resources
from pinsert.base.errors import PinsertError

log = logging.getLogger(__name__)

STARTER = Path(__file__).resolve().parent / "starter-project"
"""The starter project's own files (``gitignore`` is written as ``.gitignore``)."""

RENAMED = {"gitignore": ".gitignore"}


class ProjectExists(PinsertError):
    """``pinsert init`` never writes into a folder that already holds files."""


def _connector_text() -> str:
    text = resources.installed("connector", "circular7").read_text()
    body = text.split("\nspec:", 1)[1]
    body = body.replace("name: circular7\n", "name: my_connector\n", 1)
    body = body.replace("description: 7-way circular connector\n", "description: this cell's connector\n", 1)
    return ("# This cell's connector: a copy of pinsert's 7-way circular layout (16 mm face, 1 centre + 6\n"
            "# holes on r = 5 mm). Edit the holes to your connector's datasheet (mm, the face's own frame).\n"
            "spec:" + body)


def _cell_text() -> str:
    text = resources.installed("cell", "sim").read_text()
    return ("# This project's simulated cell: a copy of pinsert's own `sim` cell. Named sim, it is the\n"
            "# one `pinsert run` uses from this folder (the project comes first on the search path).\n"
            + text)


def files() -> dict[str, str]:
    """The starter project: relative path -> text."""
    out: dict[str, str] = {}
    for src in sorted(STARTER.rglob("*")):
        if not src.is_file() or "__pycache__" in src.parts:
            continue
        rel = src.relative_to(STARTER)
        rel = rel.with_name(RENAMED.get(rel.name, rel.name))
        text = src.read_text()
        out[rel.as_posix()] = text
    out["configs/connectors/my_connector.yaml"] = _connector_text()
    out["configs/cells/sim.yaml"] = _cell_text()
    out["tree.schema.json"] = _schema_text()
    return dict(sorted(out.items()))


def _schema_text() -> str:
    """The JSON Schema of tree files with every skill registered now (the trees' ``$schema`` line names it)."""
    import json

    from pinsert.bt.jsonschema import tree_schema

    return json.dumps(tree_schema(), indent=1, ensure_ascii=False) + "\n"


def init_project(folder: str | Path) -> list[Path]:
    """Write the starter project into ``folder`` (created if need be); return the files written.

    Raises:
        ProjectExists: ``folder`` already holds files (nothing is overwritten).
    """
    root = Path(folder)
    if root.exists() and (not root.is_dir() or any(root.iterdir())):
        raise ProjectExists(f"{root} already holds files: pinsert init writes a new project into a new or "
                            "empty folder")
    written = []
    for rel, text in files().items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    log.info("wrote a cell project of %d files to %s", len(written), root)
    return written
