"""Reading tree files: the top-level keys, includes, subtrees with their declared ports, tree inputs.

Includes are confined: an ``include`` is a relative path, looked up beside the including
file and then in the ``trees/`` folder of each root of the search path
(:func:`pinsert.base.resources.search_path`: the project, ``PINSERT_PATH``, pinsert's own
library); what it names, symbolic links resolved, must lie inside the main tree's folder or
one of those ``trees/`` folders. Only regular files of bounded size are read
(:func:`pinsert.base.yamlio.read_text`), includes nest at most :data:`MAX_INCLUDE_DEPTH`
deep, and a file that is not a tree file (no ``pinsert_tree:`` at its top) is reported as
such, never echoed key by key.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pinsert.base import resources, yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.registry import RegistryError
from pinsert.base.yamlio import LocDict, LocList, did_you_mean, kind
from pinsert.bt.loader.model import (
    FORMAT_VERSION,
    INCLUDED_KEYS,
    TOP_KEYS,
    Context,
    PortDecl,
    SubtreeDef,
    TreeInput,
    empty_map,
    keys_used,
)
from pinsert.bt.loader.porttypes import PORT_TYPES, Unknown, check_value, lookup_type, type_name, type_names

MAX_INCLUDE_DEPTH = 16
"""How deep includes may nest (a file including a file including ...)."""


def include_roots(main: Path) -> list[Path]:
    """The folders an include may lead into: the main tree's folder, and ``trees/`` of each search-path root."""
    roots = [main.resolve().parent]
    for root in resources.search_path():
        folder = (root / resources.KINDS["tree"]).resolve()
        if folder not in roots and folder.is_dir():
            roots.append(folder)
    return roots


class FileReader(Context):
    """Reads a tree file and the files it includes into subtree definitions and tree inputs."""

    roots: list[Path]

    def read_file(self, path: Path, stack: tuple[Path, ...], included_at: Location | None) -> LocDict | None:
        """Read ``path`` and, first, the files it includes; None when unreadable or already read."""
        resolved = path.resolve()
        if included_at is None:
            self.roots = include_roots(path)
        if resolved in stack:
            chain = " -> ".join(p.name for p in (*stack[stack.index(resolved) :], resolved))
            assert included_at is not None
            self.error(f"include cycle: {chain}", included_at)
            return None
        if resolved in self.files:
            return None
        try:
            d = yamlio.load_mapping(path)
        except ConfigError as exc:
            if included_at is not None and "no such file" in exc.message:
                self.error(f"included file not found: {path}", included_at)
            else:
                self.errors.extend(exc.errors)
            return None
        self.files[resolved] = d
        if not self.check_top(d, path, included_at):
            return None
        includes = d.get("include") or []
        if includes == []:
            where = []
        elif isinstance(includes, str):
            includes = [includes]
            where = [d.where("include")]
        elif isinstance(includes, LocList):
            where = [includes.where(i) for i in range(len(includes))]
        else:
            self.error(f"'include' must be a list of file names, got {kind(includes)}", d.where("include"))
            includes, where = [], []
        for inc, loc in zip(includes, where, strict=True):
            if not isinstance(inc, str):
                self.error(f"an include must be a file name, got {kind(inc)}", loc)
                continue
            if len(stack) >= MAX_INCLUDE_DEPTH:
                self.error(f"includes nest more than {MAX_INCLUDE_DEPTH} files deep", loc)
                break
            target = self.resolve_include(inc, path, loc)
            if target is not None:
                self.read_file(target, (*stack, resolved), loc)
        subs = d.get("subtrees") or empty_map(d.where())
        if not isinstance(subs, LocDict):
            self.error(f"'subtrees' must be a mapping of name -> subtree, got {kind(subs)}", d.where("subtrees"))
            subs = empty_map(d.where())
        for name, body in subs.items():
            self.read_subtree(name, body, subs)
        return d

    def check_top(self, d: LocDict, path: Path, included_at: Location | None) -> bool:
        """Check the version and the top-level keys; False for an included file that is not a tree file."""
        main = included_at is None
        if "pinsert_tree" not in d:
            if included_at is not None:
                self.error(
                    f"included file {path} is not a pinsert tree file (no 'pinsert_tree: {FORMAT_VERSION}' at its top)",
                    included_at,
                )
                return False
            self.error(
                f"missing 'pinsert_tree: {FORMAT_VERSION}' (the tree format version) at the top of the file",
                Location(str(path), 1, 1),
            )
            return True  # a tree without its version line: its keys are not echoed, its tree is still checked
        version = d["pinsert_tree"]
        if not isinstance(version, int) or isinstance(version, bool) or version != FORMAT_VERSION:
            shown = yamlio.shown(repr(version)) if isinstance(version, int | float | str) else kind(version)
            self.error(
                f"unsupported tree format version {shown}; this pinsert reads pinsert_tree: {FORMAT_VERSION}",
                d.where("pinsert_tree"),
            )
        allowed = TOP_KEYS if main else INCLUDED_KEYS
        for key in d:
            if key not in allowed:
                hint = did_you_mean(key, allowed)
                extra = "" if main or key not in TOP_KEYS else " (an included file holds subtrees only)"
                self.error(
                    f"unknown key '{yamlio.shown(key)}' at the top of a tree file{hint}{extra}; "
                    f"expected: {', '.join(allowed)}",
                    d.where(key, value=False),
                )
        return True

    def resolve_include(self, name: str, including: Path, loc: Location) -> Path | None:
        """The file ``include: [name]`` of ``including`` names, confined to :attr:`roots`; None after an error."""
        if not name.strip() or "\0" in name:
            self.error("an include must be a file name, got an empty or malformed one", loc)
            return None
        if os.path.isabs(name):
            self.error(
                f"an include is a path relative to the including file (or a tree on the search path), "
                f"not an absolute path: '{yamlio.shown(name)}'",
                loc,
            )
            return None
        beside = Path(os.path.normpath(including.parent / name))
        outside: Path | None = None
        for candidate in (beside, *(root / name for root in self.roots[1:])):
            try:
                real = candidate.resolve()
                exists = real.exists()
            except (OSError, RuntimeError, ValueError):
                continue
            if not exists:
                continue
            if any(real.is_relative_to(root) for root in self.roots):
                return candidate if candidate is beside else real
            outside = outside or real
        if outside is not None:
            self.error(
                f"include '{yamlio.shown(name)}' leads outside the tree's folder and the search path's trees "
                f"({', '.join(str(r) for r in self.roots)}): refused",
                loc,
            )
            return None
        return beside  # not found: read_file reports it

    def read_subtree(self, name: str, body: Any, subs: LocDict) -> None:
        """Check and record the subtree ``name`` (its ports, its root left to build)."""
        loc = subs.where(name, value=False)
        if name in self.subtrees:
            first = self.subtrees[name].location
            self.error(f"subtree '{name}' is defined twice: here and at {first}", loc)
            return
        if not isinstance(body, LocDict):
            self.error(f"subtree '{name}' must be a mapping with 'root' (and optional 'ports'), got {kind(body)}", loc)
            return
        for key in body:
            if key not in ("root", "ports", "description"):
                self.error(
                    f"unknown key '{key}' in subtree '{name}'{did_you_mean(key, ('root', 'ports'))}; "
                    "expected: root, ports, description",
                    body.where(key, value=False),
                )
        if "root" not in body:
            self.error(f"subtree '{name}' has no 'root' node", body.where())
            return
        ports: dict[str, PortDecl] = {}
        raw_ports = body.get("ports") or empty_map(body.where())
        if not isinstance(raw_ports, LocDict):
            self.error(f"'ports' of subtree '{name}' must be a mapping, got {kind(raw_ports)}", body.where("ports"))
            raw_ports = empty_map(body.where())
        for pname, spec in raw_ports.items():
            decl = self.read_port_decl(pname, spec, raw_ports)
            if decl is not None:
                ports[pname] = decl
        self.subtrees[name] = SubtreeDef(
            name=name,
            root=body["root"],
            root_location=body.where("root"),
            ports=ports,
            location=loc,
            used_keys=keys_used(body["root"], set()),
        )

    def read_type(self, spec: LocDict, what: str) -> Any:
        """The type named by ``type:`` in ``spec`` (``any`` when not written), or None after an error."""
        tname = spec.get("type", "any")
        if isinstance(tname, str):
            try:
                return lookup_type(tname, self.registry)
            except RegistryError as exc:
                if tname in PORT_TYPES:  # named, but its entry point failed to import, or ambiguous
                    self.error(f"{exc} (the type of {what})", spec.where("type"))
                    return None
        shown = tname if isinstance(tname, str) else kind(tname)
        names = type_names(self.registry)
        self.error(
            f"unknown type '{shown}' of {what}{did_you_mean(str(tname), names)}; expected one of: {', '.join(names)}",
            spec.where("type"),
        )
        return None

    def read_port_decl(self, pname: str, spec: Any, table: LocDict) -> PortDecl | None:
        """One declared port of a subtree, or None after an error."""
        loc = table.where(pname, value=False)
        if spec is None:
            spec = LocDict()
            spec.loc, spec.key_locs, spec.value_locs = loc, {}, {}
        if not isinstance(spec, LocDict):
            self.error(f"port '{pname}' must be a mapping like {{type: int, direction: in}}, got {kind(spec)}", loc)
            return None
        bad = [k for k in spec if k not in ("type", "direction", "default", "doc")]
        for k in bad:
            self.error(
                f"unknown key '{k}' in port '{pname}'{did_you_mean(k, ('type', 'direction', 'default', 'doc'))}; "
                "expected: type, direction, default, doc",
                spec.where(k, value=False),
            )
        t = self.read_type(spec, f"port '{pname}'")
        direction = spec.get("direction", "in")
        if direction not in ("in", "out", "inout"):
            self.error(
                f"'direction' of port '{pname}' must be in, out or inout, got {direction!r}", spec.where("direction")
            )
            direction = "in"
        default = spec.get("default")
        if t is not None and "default" in spec:
            ok, default = check_value(default, t)
            if not ok:
                self.error(
                    f"default of port '{pname}' must be {type_name(t)}, got {kind(spec['default'])}",
                    spec.where("default"),
                )
        return PortDecl(pname, t if t is not None else object, direction, default, "default" in spec, loc)

    def read_inputs(self, d: LocDict) -> None:
        """Record the tree inputs the main file declares."""
        raw = d.get("inputs") or empty_map(d.where())
        if not isinstance(raw, LocDict):
            self.error(
                f"'inputs' must be a mapping of name -> {{type: ..., default: ...}}, got {kind(raw)}", d.where("inputs")
            )
            return
        for name, spec in raw.items():
            loc = raw.where(name, value=False)
            if not isinstance(spec, LocDict):
                self.error(
                    f"tree input '{name}' must be a mapping like {{type: int, default: 3}}, got {kind(spec)}", loc
                )
                continue
            for k in spec:
                if k not in ("type", "default", "doc"):
                    self.error(
                        f"unknown key '{k}' in tree input '{name}'{did_you_mean(k, ('type', 'default', 'doc'))}; "
                        "expected: type, default, doc",
                        spec.where(k, value=False),
                    )
            t = self.read_type(spec, f"tree input '{name}'")
            if t is None:
                continue
            default = spec.get("default")
            if "default" in spec:
                ok, default = check_value(default, t)
                if not ok:
                    self.error(
                        f"default of tree input '{name}' must be {type_name(t)}, got {kind(spec['default'])}",
                        spec.where("default"),
                    )
            self.tree_inputs[name] = TreeInput(name, t, default, "default" not in spec, str(spec.get("doc", "")), loc)

    def bind_inputs(self, d: LocDict) -> dict[str, Any]:
        """The value of each tree input: given, defaulted, or unknown (validating, or after an error)."""
        where = d.where("inputs", value=False) if "inputs" in d else Location(d.loc.file, 1, 1)
        given = ", ".join(self.given_inputs)
        declared = ", ".join(f"{n} ({type_name(t.type)})" for n, t in self.tree_inputs.items()) or "none"
        not_given = [n for n in self.tree_inputs if n not in self.given_inputs]
        for name in self.given_inputs:
            if name not in self.tree_inputs:
                self.error(
                    f"unknown tree input '{name}' given{did_you_mean(name, not_given)}; the caller gives: {given}; "
                    f"this tree declares: {declared} (declare '{name}' under 'inputs', or do not give it)",
                    where,
                )
        values: dict[str, Any] = {}
        for name, decl in self.tree_inputs.items():
            if name in self.given_inputs:
                ok, value = check_value(self.given_inputs[name], decl.type)
                if not ok:
                    self.error(
                        f"tree input '{name}' must be {type_name(decl.type)}, got {kind(self.given_inputs[name])} "
                        f"{self.given_inputs[name]!r}",
                        decl.location,
                    )
                    value = Unknown(decl.type)  # what the tree does with it is still checked
            elif not decl.required:
                value = decl.default
            elif self.validate_only:
                value = Unknown(decl.type)
            else:
                self.error(
                    f"tree input '{name}' ({type_name(decl.type)}) is required and was not given; "
                    f"the caller gives: {given or 'nothing'} (give it, or declare a default)",
                    decl.location,
                )
                value = Unknown(decl.type)
            values[name] = value
        return values
