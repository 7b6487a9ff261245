"""Where pinsert finds trees, cells, connectors and jobs: one search path, one rule.

A name is looked up in this order, and the first hit wins:

1. as a path: an existing file, absolute or relative to the current directory;
2. in the current project folder (the working directory): ``trees/``, ``configs/cells/``,
   ``configs/connectors/``, ``configs/jobs/``;
3. in each folder of the ``PINSERT_PATH`` environment variable (``os.pathsep``-separated),
   laid out the same way;
4. in the defaults installed with pinsert: ``pinsert/data/`` in an installed package (the
   wheel ships ``trees/`` and ``configs/`` there), the checkout's own ``trees/`` and
   ``configs/`` when pinsert runs from a clone.

Within a folder, ``NAME`` and ``NAME.yaml`` both match, so ``pinsert run demo`` finds
``configs/jobs/demo.yaml`` and a connector type ``circular13`` finds
``configs/connectors/circular13.yaml``. A name may hold a sub-folder: the tree
``lib/procedure`` is ``trees/lib/procedure.yaml``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from pinsert.base.errors import ConfigError, Location

_PACKAGE = Path(__file__).resolve().parents[1]
"""The installed ``pinsert`` package folder."""

_CHECKOUT = _PACKAGE.parent
"""The folder above the package: the checkout's root when pinsert runs from a clone."""

KINDS: dict[str, str] = {
    "tree": "trees",
    "cell": "configs/cells",
    "connector": "configs/connectors",
    "job": "configs/jobs",
}
"""Kind of file -> its folder inside a project (or inside the installed defaults)."""

DEFAULT_JOB = "demo"
"""The job ``pinsert run`` runs when given no name."""


def defaults_root() -> Path:
    """The installed defaults: ``pinsert/data/`` in a wheel, the checkout in a clone."""
    packaged = _PACKAGE / "data"
    if (packaged / "trees").is_dir():
        return packaged
    return _CHECKOUT


def checkout() -> Path | None:
    """The git checkout pinsert runs from, or None when it is installed from a package."""
    if (_CHECKOUT / ".git").exists() and (_CHECKOUT / "pyproject.toml").is_file():
        return _CHECKOUT
    return None


def search_path() -> list[Path]:
    """The project roots searched, in order (see the module's docstring)."""
    roots = [Path.cwd()]
    for entry in os.environ.get("PINSERT_PATH", "").split(os.pathsep):
        if entry.strip():
            roots.append(Path(entry).expanduser())
    roots.append(defaults_root())
    out: list[Path] = []
    for r in roots:
        r = r.resolve()
        if r not in out:
            out.append(r)
    return out


def default(kind: str, name: str) -> Path:
    """A file shipped with pinsert, e.g. ``default("cell", "sim")``; found on the search path."""
    return find(kind, name)


def installed(kind: str, name: str) -> Path:
    """A file of the installed defaults only (never a project's), e.g. ``installed("tree", "lib/procedure")``.

    Raises:
        ConfigError: pinsert ships no such file.
    """
    folder = defaults_root() / KINDS[kind]
    for n in _names(name):
        if (folder / n).is_file():
            return (folder / n).resolve()
    raise ConfigError(f"pinsert ships no {kind} '{name}' (looked in {folder})")


def _names(name: str) -> list[str]:
    return [name] if name.endswith((".yaml", ".yml")) else [f"{name}.yaml", name]


def candidates(kind: str, name: str) -> Iterable[Path]:
    """Every place ``name`` of ``kind`` is looked for, in order."""
    folder = KINDS[kind]
    yield Path(name)
    for root in search_path():
        for n in _names(name):
            yield root / folder / n


def find(kind: str, name: str | Path, location: Location | None = None) -> Path:
    """Resolve ``name`` (a path, or a name on the search path) to an existing regular file.

    Raises:
        ConfigError: nothing matches; the message names every folder searched and the
            names known there.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown kind of file '{kind}' (known: {', '.join(KINDS)})")
    text = str(name)
    for p in candidates(kind, text):
        if p.is_file():
            return p.resolve()
    folders = [root / KINDS[kind] for root in search_path()]
    known = sorted({p.stem for f in folders if f.is_dir() for p in f.glob("*.yaml")})
    label = "connector type" if kind == "connector" else kind
    raise ConfigError(
        f"unknown {label} '{text}': not a file, and not in "
        + ", ".join(str(f) for f in folders)
        + (f" (known {kind}s: {', '.join(known)})" if known else ""),
        location,
    )
