"""The tick log: one JSON line per tick, cheap enough to be on for every run.

A log is a file of JSON lines:

* a header, ``{"pinsert_ticklog": 1, "nodes": [...], "blackboard": {...}, ...}``, with the
  blackboard before the first tick (tree inputs, constants) and the tree's structure:
  each node's index (``id``, depth first, parents before children), ``name``, py_trees
  ``type``, pinsert ``kind`` (``sequence``, ``skill:wait``...), ``parent`` index, and where it
  was written (``loc``, ``FILE:LINE:COL``) when known, and for a skill the blackboard key
  each input port reads (``inputs``); the tree's files with their SHA-256 (``files``); and
  what the caller adds (tree, job, cell, seed, inputs, ``pinsert_version``, ``commit``);
* one record per tick, ``{"tick": N, "t": seconds, "status": ROOT, "visited": [id, ...],
  "nodes": {id: STATUS}, "feedback": {id: text}, "bb": {key: value}, "log": [[LEVEL, LOGGER,
  TEXT], ...]}``: the nodes the tick visited, the new status of each node whose status changed
  (visited or not: a halted node changes without being visited), the feedback messages that
  changed, the blackboard keys written in that tick with their values (a key counts as written
  when it holds a new object; large values such as images are summarised by shape, dtype, min
  and max), and the log records emitted under the ``pinsert`` logger. Keys absent from a
  record did not change;
* a last record ``{"end": {"status", "ticks", "time", "reason"}}``.

:func:`read` reads one back; :class:`TickLogData` rebuilds the tree's state at any tick;
:func:`follow` reads one as it is written.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import logging
import math
import os
import re
import stat
import time
import uuid
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from pinsert.base.errors import ConfigError, Location
from pinsert.bt.nodes import ForEach, Guard, Timeout
from pinsert.bt.values import NON_FINITE, finite, message, summarise, text

if TYPE_CHECKING:
    from pinsert.bt.nodes import NodeInfo
    from pinsert.bt.runner import RunResult

log = logging.getLogger(__name__)

FORMAT = 1
"""The tick log format version (``pinsert_ticklog`` in the header)."""

_MISSING = object()


class _Capture(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[list[str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.records.append([record.levelname, record.name, message(record.getMessage())])
        except Exception:  # a malformed message must not break the run
            self.records.append([record.levelname, record.name, message(text(record.msg))])


def _kind_of(node: py_trees.behaviour.Behaviour) -> str:
    if isinstance(node, Guard):
        return "guard"
    if isinstance(node, Timeout):
        return "timeout"
    if isinstance(node, ForEach):
        return "for_each"
    if isinstance(node, py_trees.composites.Sequence):
        return "sequence" if node.memory else "reactive_sequence"
    if isinstance(node, py_trees.composites.Selector):
        return "fallback" if node.memory else "reactive_fallback"
    if isinstance(node, py_trees.composites.Parallel):
        return "parallel"
    if isinstance(node, py_trees.decorators.Decorator):
        return "decorator"
    return "behaviour"


def structure(
    root: py_trees.behaviour.Behaviour, nodes: Mapping[uuid.UUID, NodeInfo] | None = None
) -> tuple[list[py_trees.behaviour.Behaviour], list[dict[str, Any]]]:
    """The tree's nodes depth first (parents first) and their header entries."""
    order: list[py_trees.behaviour.Behaviour] = []
    entries: list[dict[str, Any]] = []
    info = nodes or {}

    def walk(node: py_trees.behaviour.Behaviour, parent: int | None) -> None:
        index = len(order)
        order.append(node)
        meta = info.get(node.id)
        entry: dict[str, Any] = {
            "id": index,
            "name": node.name,
            "type": type(node).__name__,
            "kind": meta.kind if meta is not None else _kind_of(node),
            "parent": parent,
        }
        if meta is not None:
            entry["loc"] = str(meta.location)
        inputs = _input_keys(node)
        if inputs:
            entry["inputs"] = inputs
        entries.append(entry)
        for child in node.children:
            walk(child, index)

    walk(root, None)
    return order, entries


def _input_keys(node: py_trees.behaviour.Behaviour) -> dict[str, str]:
    """A skill's input ports and the blackboard key each reads (``pinsert show`` prints their values)."""
    ports = getattr(node, "input_ports", None)
    client = getattr(node, "_blackboard_client", None)
    if not callable(ports) or client is None:
        return {}
    try:
        names = list(ports())
        remaps = dict(client.remappings)
        namespace = str(client.namespace)
    except Exception:  # a behaviour with ports of its own making: the header goes without
        return {}
    out = {}
    for name in names:
        key = remaps.get(py_trees.blackboard.Blackboard.absolute_name(namespace, name))
        if isinstance(key, str):
            out[str(name)] = key
    return out


def _digests(nodes: Mapping[uuid.UUID, NodeInfo] | None) -> dict[str, str]:
    """The tree's files (every file a node was written in) and the SHA-256 of each, as it is now."""
    out: dict[str, str] = {}
    for file in sorted({info.location.file for info in (nodes or {}).values() if info.location.file}):
        try:
            out[file] = "sha256:" + hashlib.sha256(Path(file).read_bytes()).hexdigest()
        except OSError:
            out[file] = "unreadable"
    return out


class TickLog:
    """Writes a tick log; the runner calls :meth:`begin`, :meth:`visit`, :meth:`record`, :meth:`end`.

    Args:
        path: The file to write (its folder is created).
        nodes: What the loader knows of each node (``LoadedTree.nodes``), for kinds and locations.
        meta: Anything to put in the header (tree file, cell, seed, inputs).
        level: The lowest level of ``pinsert`` log records to capture.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        nodes: Mapping[uuid.UUID, NodeInfo] | None = None,
        meta: Mapping[str, Any] | None = None,
        level: int = logging.INFO,
    ) -> None:
        self.path = Path(path)
        self.nodes_info = nodes
        self.meta = dict(meta or {})
        self.level = level
        self._fh: IO[str] | None = None
        self._order: list[py_trees.behaviour.Behaviour] = []
        self._index: dict[int, int] = {}  # id() of a node -> its index (a UUID hashes in Python, slowly)
        self._last_status: list[Status] = []
        self._last_feedback: list[str] = []
        self._live: set[int] = set()
        self._visited: list[py_trees.behaviour.Behaviour] = []
        self._last_visit: list[py_trees.behaviour.Behaviour] = []
        self._last_ids: list[int] = []
        self._last_joined = ""
        self._stopped: list[int] = []
        self._capture = _Capture()
        self._logger = logging.getLogger("pinsert")
        self._old_level = logging.NOTSET
        self._board: dict[str, Any] = {}
        self._root: py_trees.behaviour.Behaviour | None = None
        self.visit = self._visited.append
        """Called by the runner with each behaviour the tick visits."""
        self.visit_all = self._visited.extend
        """Called by the runner with the list of behaviours the tick visited (one call a tick)."""

    def __enter__(self) -> TickLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def begin(self, root: py_trees.behaviour.Behaviour, *, t: float = 0.0, tick_hz: float | None = None) -> None:
        """Write the header and start capturing blackboard writes and log records."""
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("w", encoding="utf-8", buffering=1 << 16)
        except OSError as exc:
            where = Location(str(self.path))
            raise ConfigError(f"cannot write the tick log here: {exc.strerror or exc}", where) from None
        self._root = root
        self._order, entries = structure(root, self.nodes_info)
        self._index = {id(n): i for i, n in enumerate(self._order)}
        self._last_status = [n.status for n in self._order]
        self._last_feedback = [n.feedback_message for n in self._order]
        self._live = {i for i, st in enumerate(self._last_status) if st is not Status.INVALID}
        self._watch_stops()
        header = {
            "pinsert_ticklog": FORMAT,
            "started": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "t0": t,
            "tick_hz": tick_hz,
            "files": _digests(self.nodes_info),
            **{k: summarise(v) for k, v in self.meta.items()},
            "nodes": entries,
            "blackboard": {k: summarise(v) for k, v in py_trees.blackboard.Blackboard.storage.items()},
        }
        self._board = dict(py_trees.blackboard.Blackboard.storage)
        self._write(header)
        self._old_level = self._logger.level
        if self._logger.getEffectiveLevel() > self.level:
            self._logger.setLevel(self.level)
        self._logger.addHandler(self._capture)

    def record(self, tick: int, t: float) -> None:
        """Write the record of the tick just ticked.

        The common tick (the same nodes visited as the tick before, nothing changed) costs a
        comparison of two short lists and one formatted line: the visited ids are mapped and
        joined only when the visit differs from the last one, and only the nodes that are live
        or visited are looked at (sorted only when one of them changed).
        """
        if self._fh is None:
            return
        nodes_seen = self._visited
        if nodes_seen == self._last_visit:
            visited, joined = self._last_ids, self._last_joined
        else:
            index = self._index
            visited = [j for j in map(index.get, map(id, nodes_seen)) if j is not None]
            joined = ",".join(map(str, visited))
            self._last_visit, self._last_ids, self._last_joined = list(nodes_seen), visited, joined
        nodes_seen.clear()
        changed: dict[int, str] = {}
        feedback: dict[int, str] = {}
        last_status, last_feedback, order, live = self._last_status, self._last_feedback, self._order, self._live
        # A node's status or feedback changes only in its own tick (it is visited) or in its
        # stop() (which begin() wraps to note the node): so these are all to look at.
        stopped = self._stopped
        moved: list[int] = []
        for group in (visited, stopped):
            for i in group:
                node = order[i]
                if node.status is not last_status[i] or node.feedback_message != last_feedback[i]:
                    moved.append(i)
        stopped.clear()
        for i in sorted(set(moved)):
            node = order[i]
            status = node.status
            if status is not last_status[i]:
                last_status[i] = status
                changed[i] = status.value
                if status is Status.INVALID:
                    live.discard(i)
                else:
                    live.add(i)
            fb = node.feedback_message
            if fb != last_feedback[i]:
                last_feedback[i] = fb
                feedback[i] = message(fb) if isinstance(fb, str) else text(fb)
        writes = self._written()
        root_status = order[0].status.value
        assert self._fh is not None
        if not (changed or feedback or writes or self._capture.records) and math.isfinite(t):
            # the common tick (nothing but the visit): formatted directly, the same JSON as below
            self._fh.write(f'{{"tick":{tick},"t":{t!r},"status":"{root_status}","visited":[{joined}]}}\n')
            return
        rec: dict[str, Any] = {"tick": tick, "t": t, "status": root_status, "visited": list(visited)}
        if changed:
            rec["nodes"] = changed
        if feedback:
            rec["feedback"] = feedback
        if writes:
            rec["bb"] = {k: summarise(v) for k, v in writes.items()}
        if self._capture.records:
            rec["log"] = self._capture.records
            self._capture.records = []
        self._write(rec)

    def _watch_stops(self) -> None:
        """Note each node whose ``stop()`` runs (py_trees stops a node without ticking it: a halt, a reset).

        The wrapper is an attribute of the node itself (py_trees calls ``child.stop(...)`` and
        ``self.stop(...)`` through the instance); :meth:`close` takes it away again.
        """
        stopped = self._stopped

        def watch(i: int, inner: Any) -> Any:
            def stop(new_status: Status = Status.INVALID) -> None:
                stopped.append(i)
                inner(new_status)

            stop.ticklog_watch = True  # type: ignore[attr-defined]
            return stop

        self._unwatch_stops()  # a log begun on a tree another log still watches takes the watch over
        for i, node in enumerate(self._order):
            node.stop = watch(i, node.stop)  # type: ignore[method-assign]

    def _unwatch_stops(self) -> None:
        for node in self._order:
            if getattr(node.__dict__.get("stop"), "ticklog_watch", False):
                del node.__dict__["stop"]

    def _written(self) -> dict[str, Any]:
        """Keys whose value is a new object since the last record (cheaper than the activity stream)."""
        last = self._board
        writes = {k: v for k, v in py_trees.blackboard.Blackboard.storage.items() if last.get(k, _MISSING) is not v}
        if writes:
            last.update(writes)
        return writes

    def end(self, result: RunResult | None, *, t: float = 0.0) -> None:
        """Write the last record and stop capturing."""
        if self._fh is None:
            return
        end: dict[str, Any] = {"t": t}
        if result is not None:
            end.update(status=result.status.value, ticks=result.ticks, time=result.time, reason=result.reason)
        else:
            end.update(status=Status.INVALID.value, reason="the run ended with an error")
        rec: dict[str, Any] = {"end": end}
        if self._capture.records:
            rec["log"] = self._capture.records
            self._capture.records = []
        self._write(rec)
        self.close()

    def close(self) -> None:
        """Stop capturing and close the file. Safe to call twice."""
        self._unwatch_stops()
        if self._capture in self._logger.handlers:
            self._logger.removeHandler(self._capture)
            self._logger.setLevel(self._old_level)
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def _write(self, rec: dict[str, Any]) -> None:
        assert self._fh is not None
        try:
            line = json.dumps(rec, default=text, separators=(",", ":"), allow_nan=False)
        except ValueError:  # a NaN or an infinity outside the summarised values (a time, a meta value)
            line = json.dumps(finite(rec), default=text, separators=(",", ":"), allow_nan=False)
        self._fh.write(line + "\n")


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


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
