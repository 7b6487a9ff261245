"""Reading a tick log back (:mod:`pinsert.bt.ticklog` writes them; the format is described there).

:func:`read` reads a whole log, checking every record; :class:`TickLogData` rebuilds the
tree's state at any tick; :func:`follow` reads a log as it is written. A malformed line is a
:class:`~pinsert.base.errors.ConfigError` at its FILE:LINE, never a traceback.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import re
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from py_trees.common import Status

from pinsert.base.errors import ConfigError, Location
from pinsert.bt.values import NON_FINITE

log = logging.getLogger(__name__)

FORMAT = 1
"""The tick log format version (``pinsert_ticklog`` in the header)."""


@dataclasses.dataclass
class TickState:
    """The tree as it stood after one tick."""

    tick: int
    t: float
    status: dict[int, str]
    feedback: dict[int, str]
    blackboard: dict[str, Any]
    visited: set[int]
    log: list[list[str]]


@dataclasses.dataclass
class TickLogData:
    """A tick log read back.

    Attributes:
        path: The file.
        header: The header record.
        records: The tick records, in order.
        end: The last record's ``end`` mapping, or None when the run did not finish writing.
        end_log: The log records of the last record (those emitted as the run ended).
    """

    path: Path
    header: dict[str, Any]
    records: list[dict[str, Any]]
    end: dict[str, Any] | None
    end_log: list[list[str]] = dataclasses.field(default_factory=list)

    @property
    def nodes(self) -> list[dict[str, Any]]:
        """The header's node entries (index = id)."""
        return list(self.header.get("nodes", []))

    @property
    def ticks(self) -> int:
        """How many ticks were recorded."""
        return len(self.records)

    def state_at(self, tick: int) -> TickState:
        """Statuses, feedback and blackboard after tick ``tick`` (1-based; clamped to the log)."""
        status: dict[int, str] = {n["id"]: Status.INVALID.value for n in self.nodes}
        feedback: dict[int, str] = {}
        board: dict[str, Any] = dict(self.header.get("blackboard", {}))
        current: dict[str, Any] = {"tick": 0, "t": self.header.get("t0", 0.0), "nodes": {}}
        for rec in self.records:
            if rec["tick"] > tick:
                break
            for k, v in rec.get("nodes", {}).items():
                status[int(k)] = v
            for k, v in rec.get("feedback", {}).items():
                feedback[int(k)] = v
            board.update(rec.get("bb", {}))
            current = rec
        rec = current
        return TickState(
            tick=int(rec.get("tick", 0)),
            t=float(rec.get("t", 0.0)),
            status=status,
            feedback=feedback,
            blackboard=board,
            visited=set(rec.get("visited", [])),
            log=list(rec.get("log", [])),
        )


MAX_LINE = 64 << 20
"""The longest line the reader takes (64 MiB; the writer's records are bounded far below)."""

_STATUSES = frozenset(st.value for st in Status)
_ID = re.compile(r"[0-9]{1,9}")


class _Bad(Exception):
    """A field of a record is wrong (the reader turns it into a located ConfigError)."""


def _number(value: Any, what: str) -> float:
    if isinstance(value, str) and value in NON_FINITE:
        return float(value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _Bad(f"'{what}' must be a number")
    return float(value)


def _int(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Bad(f"'{what}' must be an integer")
    return value


def _mapping(rec: dict[str, Any], key: str, value_type: type | tuple[type, ...], *, id_keys: bool = False) -> None:
    table = rec.get(key, {})
    if not isinstance(table, dict):
        raise _Bad(f"'{key}' must be a mapping")
    for k, v in table.items():
        if id_keys and not _ID.fullmatch(k):
            raise _Bad(f"'{key}' must map node ids to values")
        if not isinstance(v, value_type):
            raise _Bad(f"'{key}' holds a value of the wrong type")


def _check_header(rec: dict[str, Any]) -> None:
    """The header's fields that ``show`` reads: nodes (parents first), blackboard, t0, tick_hz."""
    nodes = rec.get("nodes", [])
    if not isinstance(nodes, list):
        raise _Bad("'nodes' must be a list")
    for i, n in enumerate(nodes):
        if not isinstance(n, dict) or n.get("id") != i or isinstance(n.get("id"), bool):
            raise _Bad(f"node {i} must be a mapping with 'id': {i} (nodes are listed in order)")
        parent = n.get("parent")
        if parent is not None and (isinstance(parent, bool) or not isinstance(parent, int) or not 0 <= parent < i):
            raise _Bad(f"the parent of node {i} must be an earlier node's id, or null")
        if not isinstance(n.get("name"), str) or not isinstance(n.get("kind", ""), str):
            raise _Bad(f"node {i} must have a 'name' and a 'kind' that are strings")
        if not isinstance(n.get("loc", ""), str):
            raise _Bad(f"the 'loc' of node {i} must be a string")
    if not isinstance(rec.get("blackboard", {}), dict):
        raise _Bad("'blackboard' must be a mapping")
    _number(rec.get("t0", 0.0), "t0")
    if rec.get("tick_hz") is not None:
        _number(rec["tick_hz"], "tick_hz")


def _check_tick(rec: dict[str, Any]) -> None:
    """A tick record: tick, t, status, visited, nodes, feedback, bb, log."""
    _int(rec["tick"], "tick")
    _number(rec.get("t", 0.0), "t")
    if not _is_status(rec.get("status", Status.INVALID.value)):
        raise _Bad("'status' must be one of " + ", ".join(sorted(_STATUSES)))
    visited = rec.get("visited", [])
    if not isinstance(visited, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in visited):
        raise _Bad("'visited' must be a list of node ids")
    _mapping(rec, "nodes", str, id_keys=True)
    if not all(_is_status(v) for v in rec.get("nodes", {}).values()):
        raise _Bad("'nodes' must map node ids to statuses")
    _mapping(rec, "feedback", str, id_keys=True)
    _mapping(rec, "bb", object)
    _check_log(rec)


def _is_status(value: Any) -> bool:
    return isinstance(value, str) and value in _STATUSES


def _check_log(rec: dict[str, Any]) -> None:
    entries = rec.get("log", [])
    if not isinstance(entries, list) or not all(
        isinstance(e, list) and len(e) == 3 and all(isinstance(x, str) for x in e) for e in entries
    ):
        raise _Bad("'log' must be a list of [LEVEL, LOGGER, TEXT]")


def _check_end(rec: dict[str, Any]) -> None:
    if not isinstance(rec["end"], dict):
        raise _Bad("'end' must be a mapping")
    _check_log(rec)


def _open(p: Path) -> IO[bytes]:
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except FileNotFoundError:
        raise ConfigError(f"no such tick log: {p}", Location(str(p))) from None
    except OSError as exc:
        raise ConfigError(f"cannot read {p}: {exc.strerror or exc}", Location(str(p))) from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ConfigError("not a regular file: a tick log is a file", Location(str(p)))
    return os.fdopen(fd, "rb")


def _parse(raw: bytes, where: Location) -> Any:
    """One line's JSON; ConfigError (at ``where``, with the column when known) when it is not."""
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"not a tick log line: not UTF-8 text (byte {exc.start + 1})",
                          Location(where.file, where.line, exc.start + 1)) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(f"not a tick log line: {exc.msg}", Location(where.file, where.line, exc.colno)) from None
    except (ValueError, RecursionError) as exc:  # a number of 5000 digits; nesting deeper than json's stack
        why = "nested too deeply" if isinstance(exc, RecursionError) else "a number too long to read"
        raise ConfigError(f"not a tick log line: {why}", where) from None


def _header(rec: dict[str, Any], where: Location) -> dict[str, Any]:
    version = rec.get("pinsert_ticklog")
    if version is None:
        raise ConfigError(f"not a pinsert tick log (its first line has no 'pinsert_ticklog': {FORMAT})", where)
    if version != FORMAT or isinstance(version, bool):
        shown = repr(version)[:40] if isinstance(version, int | float | str) else type(version).__name__
        raise ConfigError(f"tick log format version {shown}: this pinsert reads version {FORMAT}", where)
    return rec


def read(path: str | Path) -> TickLogData:
    """Read a tick log; a file that is not one, or a record that is malformed, is a ConfigError naming the line.

    A last line cut short (a run killed while writing) is ignored with a warning. Every field
    :mod:`pinsert.bt.show` reads is checked here, so a log that reads is a log that shows.
    """
    p = Path(path)
    header: dict[str, Any] | None = None
    records: list[dict[str, Any]] = []
    end: dict[str, Any] | None = None
    end_log: list[list[str]] = []
    with _open(p) as fh:
        n = 0
        while raw := fh.readline(MAX_LINE + 1):
            n += 1
            where = Location(str(p), n, 1)
            if len(raw) > MAX_LINE:
                raise ConfigError(f"not a tick log line: longer than {MAX_LINE} bytes", where)
            if not raw.strip():
                continue
            try:
                rec = _parse(raw, where)
            except ConfigError:
                if header is not None and not raw.endswith(b"\n"):
                    log.warning("%s:%d: the last line is cut short (the run was killed?); ignored", p, n)
                    break
                raise
            if not isinstance(rec, dict):
                raise ConfigError("not a tick log line: expected a JSON object", where)
            try:
                if header is None:
                    header = _header(rec, where)
                    _check_header(rec)
                elif "end" in rec:
                    _check_end(rec)
                    end = rec["end"]
                    end_log = list(rec.get("log", []))
                elif "tick" in rec:
                    _check_tick(rec)
                    records.append(rec)
                else:
                    raise _Bad("expected 'tick' or 'end'")
            except _Bad as exc:
                raise ConfigError(f"not a tick log line: {exc}", where) from None
    if header is None:
        raise ConfigError("empty tick log", Location(str(p)))
    return TickLogData(path=p, header=header, records=records, end=end, end_log=end_log)


def _classify(rec: Any, where: Location, header_seen: bool) -> str:
    """``header``, ``end`` or ``tick``: what a parsed line is, checked as :func:`read` checks it."""
    if not isinstance(rec, dict):
        raise ConfigError("not a tick log line: expected a JSON object", where)
    try:
        if not header_seen:
            _header(rec, where)
            _check_header(rec)
            return "header"
        if "end" in rec:
            _check_end(rec)
            return "end"
        if "tick" in rec:
            _check_tick(rec)
            return "tick"
        raise _Bad("expected 'tick' or 'end'")
    except _Bad as exc:
        raise ConfigError(f"not a tick log line: {exc}", where) from None


def follow(
    path: str | Path, *, poll: float = 0.2, give_up: float | None = None,
    writer_gone: Callable[[dict[str, Any]], bool] | None = None,
) -> Iterator[tuple[str, dict[str, Any]]]:
    """The records of a tick log as it is written: ``("header" | "tick" | "end", record)``, in order.

    A last line not yet ended (the writer is in the middle of it) is waited for, not an error;
    the records end with the end record. A line that is whole and malformed is a ConfigError
    naming it, as in :func:`read`. When ``writer_gone(header)`` says the writing process has
    ended and nothing new came for a second, the records end with ``("gone", {})`` instead:
    the run was killed or crashed before its end record.

    Args:
        path: The log (it must exist: the run writes its header when it starts).
        poll: How long to sleep when there is nothing new, s.
        give_up: Stop (with a ConfigError) after this many seconds with nothing new; None: never.
        writer_gone: Whether the log's writer has ended (from its header); None: never asked.
    """
    p = Path(path)
    header_seen = False
    header: dict[str, Any] = {}
    n = 0
    buf = b""
    quiet_since = time.monotonic()
    with _open(p) as fh:
        while True:
            chunk = fh.readline(MAX_LINE + 1 - len(buf))
            if not chunk:
                quiet = time.monotonic() - quiet_since
                if writer_gone is not None and header_seen and quiet > 1.0 and writer_gone(header):
                    yield "gone", {}
                    return
                if give_up is not None and quiet > give_up:
                    state = "no end record" if header_seen else "no header"
                    raise ConfigError(f"nothing new for {give_up:g} s and {state} yet: the run is not writing",
                                      Location(str(p), n + 1))
                time.sleep(poll)
                continue
            quiet_since = time.monotonic()
            buf += chunk
            if len(buf) > MAX_LINE:
                raise ConfigError(f"not a tick log line: longer than {MAX_LINE} bytes", Location(str(p), n + 1, 1))
            if not buf.endswith(b"\n"):
                continue  # the writer has not finished this line: wait for the rest
            raw, buf = buf, b""
            n += 1
            if not raw.strip():
                continue
            where = Location(str(p), n, 1)
            rec = _parse(raw, where)
            kind = _classify(rec, where, header_seen)
            if not header_seen:
                header = rec
            header_seen = True
            yield kind, rec
            if kind == "end":
                return
