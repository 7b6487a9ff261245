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

import datetime
import hashlib
import json
import logging
import math
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import py_trees
from py_trees.common import Status

from pinsert.base.errors import ConfigError, Location
from pinsert.bt.nodes import ForEach, Guard, Timeout
from pinsert.bt.ticklog_read import FORMAT, MAX_LINE, TickLogData, TickState, follow, read
from pinsert.bt.values import finite, message, summarise, text

if TYPE_CHECKING:
    from pinsert.bt.nodes import NodeInfo
    from pinsert.bt.runner import RunResult

__all__ = ["FORMAT", "MAX_LINE", "TickLog", "TickLogData", "TickState", "follow", "read", "structure", "summarise"]
"""The reader's names (:mod:`pinsert.bt.ticklog_read`) are here too: one module to import for a log."""

log = logging.getLogger(__name__)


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
