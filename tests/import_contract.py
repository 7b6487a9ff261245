"""pinsert's import contract: layers that only point down, and no import cycles.

Every import counts, at module level or inside a function, ``import x`` or ``from x import y``
(relative imports resolved), and so does ``importlib.import_module("literal")``. The
contract (bottom to top; a module may import its own layer and the layers below):

====  ======================================  =========================================
 0    ``pinsert.base``                        errors, clocks, YAML with locations, registries
 1    ``pinsert.perception``                  vision, geometry, connector layouts
 2    ``pinsert.bt`` | ``pinsert.hal``        the tree framework | the HAL (independent)
 3    ``pinsert.skills``                      the built-in skills
 4    ``pinsert.app``, ``pinsert``            CLI, jobs, trials, device checks
====  ======================================  =========================================

Inside the HAL: its core (interfaces, cell configs, safety) imports no backend, a driver
never imports an emulator (emulators register their own device links), and the mocked HAL
never imports the simulator.

:func:`check` works on any folder map, so a test can feed it a deliberate violation.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

FOLDERS: dict[str, Path] = {"pinsert": ROOT / "pinsert", "pinsert.skills": ROOT / "skills", "pinsert.hal": ROOT / "hal"}
"""Import name -> folder (setuptools ``package-dir`` in pyproject.toml)."""

LAYERS: list[list[str]] = [
    ["pinsert.base"],
    ["pinsert.perception"],
    ["pinsert.bt", "pinsert.hal"],
    ["pinsert.skills"],
    ["pinsert.app", "pinsert"],
]
"""Bottom to top. Names in one row are siblings that must not import each other."""

FORBIDDEN: list[tuple[str, str, str]] = [
    ("pinsert.hal.interfaces", "pinsert.hal.", "the HAL's core imports no backend"),
    ("pinsert.hal.cellconfig", "pinsert.hal.", "the HAL's core imports no backend"),
    ("pinsert.hal.safety", "pinsert.hal.", "the HAL's core imports no backend"),
    ("pinsert.hal.drivers", "pinsert.hal.emulators", "a driver never imports an emulator"),
    ("pinsert.hal.mock", "pinsert.hal.sim", "the mocked HAL never imports the simulator"),
    ("pinsert.hal.mock", "pinsert.hal.drivers", "the mocked HAL never imports a driver"),
    ("pinsert.hal.sim", "pinsert.hal.drivers", "the simulator never imports a driver"),
]
"""(importer prefix, imported prefix, rule). The HAL core may import ``pinsert.hal.interfaces``
and ``pinsert.hal.cellconfig``; see :func:`_forbidden`."""

HAL_CORE = ("pinsert.hal", "pinsert.hal.interfaces", "pinsert.hal.cellconfig", "pinsert.hal.safety")


@dataclass(frozen=True)
class Import:
    """One import statement: who imports what, where."""

    importer: str
    imported: str
    file: Path
    line: int
    typing_only: bool = False
    """Under ``if TYPE_CHECKING:``: it keeps the layers, but makes no cycle at run time."""


def modules(folders: Mapping[str, Path]) -> dict[str, Path]:
    """Every module under the folders: dotted name -> file."""
    out: dict[str, Path] = {}
    for package, folder in folders.items():
        for path in sorted(folder.rglob("*.py")):
            rel = path.relative_to(folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            if any(p.startswith(".") or p == "__pycache__" for p in rel.parts):
                continue
            out[".".join([package, *parts])] = path
    return out


def imports(name: str, path: Path) -> Iterable[Import]:
    """Every import of ``pinsert...`` in one module, at any depth."""
    tree = ast.parse(path.read_text(), str(path))
    is_package = path.name == "__init__.py"
    typing_lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for inner in node.body:
                typing_lines.update(range(inner.lineno, (inner.end_lineno or inner.lineno) + 1))
    for node in ast.walk(tree):
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".") if is_package else name.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            # `from pinsert.x import y` may name a submodule y: count both
            targets = [module] + [f"{module}.{a.name}" for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            targets = [node.args[0].value]
        for t in targets:
            if t == "pinsert" or t.startswith("pinsert."):
                yield Import(name, t, path, node.lineno, node.lineno in typing_lines)


def _layer(module: str) -> tuple[int, str] | None:
    best: tuple[int, str] | None = None
    for level, row in enumerate(LAYERS):
        for prefix in row:
            if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best[1])):
                best = (level, prefix)
    return best


def _resolve(imported: str, known: Mapping[str, Path]) -> str | None:
    """The module an import names (``from a import b`` names a.b if that is a module)."""
    while imported and imported not in known:
        imported = imported.rpartition(".")[0]
    return imported or None


def _forbidden(importer: str, imported: str) -> str | None:
    for src, dst, rule in FORBIDDEN:
        if not (importer == src or importer.startswith(src + ".")):
            continue
        if dst == "pinsert.hal." and importer in HAL_CORE:
            if imported.startswith("pinsert.hal.") and imported not in HAL_CORE:
                return rule
        elif imported == dst or imported.startswith(dst + "."):
            return rule
    return None


def check(folders: Mapping[str, Path] = FOLDERS) -> list[str]:
    """Every breach of the contract, as ``file:line: message`` (empty when the code keeps it)."""
    known = modules(folders)
    problems: list[str] = []
    graph: dict[str, set[str]] = {m: set() for m in known}
    edges: dict[tuple[str, str], Import] = {}
    for name, path in known.items():
        for imp in imports(name, path):
            target = _resolve(imp.imported, known)
            if target is None or target == name:
                continue
            if target != "pinsert" and not name.startswith(target + "."):  # a package's own __init__
                if not imp.typing_only:
                    graph[name].add(target)
                edges.setdefault((name, target), imp)
    for (src, dst), imp in sorted(edges.items()):
        where = f"{imp.file.relative_to(ROOT) if imp.file.is_relative_to(ROOT) else imp.file}:{imp.line}"
        a, b = _layer(src), _layer(dst)
        if a is None or b is None:
            continue
        if b[0] > a[0]:
            problems.append(f"{where}: {src} (layer {a[1]}) imports {dst} from the higher layer {b[1]}")
        elif b[0] == a[0] and a[1] != b[1]:
            problems.append(f"{where}: {src} imports {dst}: {a[1]} and {b[1]} are independent siblings")
        rule = _forbidden(src, dst)
        if rule:
            problems.append(f"{where}: {src} imports {dst}: {rule}")
    problems.extend(_cycles(graph, edges))
    return problems


def _cycles(graph: Mapping[str, set[str]], edges: Mapping[tuple[str, str], Import]) -> list[str]:
    """One message per strongly connected group of modules (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    out = []
    for group in groups:
        members = set(group)
        links = [
            f"{a} -> {b} (line {imp.line})"
            for (a, b), imp in sorted(edges.items())
            if a in members and b in members and not imp.typing_only
        ]
        out.append("import cycle among " + ", ".join(group) + ": " + "; ".join(links))
    return out
