"""The viewer's HTTP server: the page in ``static/`` and JSON answers from a :class:`RunIndex`.

The standard library's threaded HTTP server is enough here, and takes no dependency: the page
is served to one person on loopback; it asks for small JSON documents (the run's outline, one
tick's state, a window of signals, a page of transitions), frames as PNG files, and one
server-sent event stream while a run is followed live. A thread per connection carries that.

Routes (all ``GET``):

* ``/`` and ``/static/...``: the page and its vendored libraries;
* ``/api/meta``: the tree (nodes with their labels, ports and FILE:LINE), the wires, the skills'
  spans, the failures, the frames, the signal names, the last tick and the end record;
* ``/api/state?tick=N``: the tree after tick ``N``; ``/api/tick?t=S``: the tick at cell time ``S``;
* ``/api/transitions?tick=N&include=&exclude=&idle=0|1``;
* ``/api/signals?t0=&t1=``; ``/file/PATH``: a frame of the run directory;
* ``/api/live``: server-sent events, one ``{"tick", "t", "end"}`` each time the log grows;
* ``/api/control`` (``GET``) and ``/api/control/ACTION`` (``POST``, a JSON body): forwarded to the
  run's controller (:mod:`pinsert.app.view.control`) when ``pinsert run --view`` gave its port;
  otherwise, or once the run is over, ``{"available": false, "why": ...}``.
"""

from __future__ import annotations

import json
import logging
import math
import mimetypes
import threading
import time
import urllib.parse
from collections.abc import Mapping
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

from pinsert.app.view.index import RunIndex
from pinsert.app.view.runfiles import blackbox_signals, events, frames, trace_signals, wires
from pinsert.base import yamlio
from pinsert.base.errors import PinsertError

log = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
"""The page and its vendored libraries."""

HOST = "127.0.0.1"
"""The viewer listens on loopback only."""


def _finite(value: Any) -> Any:
    """``value`` with NaN and infinities as strings (JSON has neither)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _tree_source(index: RunIndex) -> tuple[Path, dict[str, Any] | None] | None:
    """The tree file and inputs the run was built from: the log's header, else the job's records."""
    tree = index.header.get("tree")
    inputs = index.header.get("inputs")
    if isinstance(tree, str) and tree and Path(tree).is_file():
        return Path(tree), inputs if isinstance(inputs, dict) else None
    import sqlite3

    db = index.run_dir / "run.db"
    if not db.is_file():
        return None
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0)
        try:
            row = con.execute("SELECT value FROM run WHERE key = 'job_file'").fetchone()
        finally:
            con.close()
    except sqlite3.Error:
        return None
    if row is None:
        return None
    from pinsert.app.jobs import load_job

    job = load_job(json.loads(row[0]))
    return job.tree, job.tree_inputs()


def node_details(index: RunIndex) -> tuple[list[dict[str, Any]], str]:
    """Each node's label lines and ports, from its tree loaded again; and why not, when it cannot be."""
    import py_trees

    try:
        source = _tree_source(index)
        if source is None:
            return [], "the log names no tree file, and there is no job record beside it"
        from pinsert.bt import graph
        from pinsert.bt.loader import load_tree

        py_trees.blackboard.Blackboard.clear()
        tree = load_tree(source[0], inputs=source[1])
        order = graph.preorder(tree.root)
        nodes = index.nodes
        if len(order) != len(nodes) or any(b.name != e.get("name") for b, e in zip(order, nodes, strict=True)):
            return [], f"{source[0]} no longer matches the log (edited after the run?): no parameters shown"
        pictures = graph.pictures(tree)
        out = []
        for node in order:
            info = tree.nodes.get(node.id)
            ports = []
            if isinstance(node, py_trees.ports.PortsMixin):
                cls = type(node)
                for port in (*cls.input_ports(), *cls.output_ports()):
                    try:
                        key = node._get_blackboard_key(port)
                    except Exception:  # an unwired optional port
                        continue
                    ports.append({"port": port, "dir": "in" if port in cls.input_ports() else "out", "key": key})
            params = getattr(node, "params", None)
            out.append({
                "lines": list(pictures[node.id].lines[1:]),
                "params": {k: _finite(v) for k, v in params.items()} if isinstance(params, Mapping) else {},
                "ports": ports,
                "loc": str(info.location) if info is not None else "",
                "subtree": info.subtree if info is not None else "",
            })
        return out, ""
    except PinsertError as exc:
        return [], f"the tree could not be loaded again: {exc}"
    finally:
        py_trees.blackboard.Blackboard.clear()


def cell_limits(index: RunIndex) -> dict[str, float]:
    """The force limit of the run's cell (``safety.force_limit_n``), when its config can be read."""
    cell = index.header.get("cell")
    path: Path | None = Path(cell) if isinstance(cell, str) and cell else None
    if path is None:
        import sqlite3

        db = index.run_dir / "run.db"
        if db.is_file():
            try:
                con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1.0)
                row = con.execute("SELECT value FROM run WHERE key = 'cell'").fetchone()
                con.close()
                path = Path(json.loads(row[0])) if row else None
            except (sqlite3.Error, ValueError):
                path = None
    out: dict[str, float] = {}
    if path is None or not path.is_file():
        return out
    try:
        data = yamlio.load_mapping(path)
    except PinsertError:
        return out
    safety = data.get("safety")
    if isinstance(safety, Mapping):
        for key in ("force_limit_n", "trip_fraction"):
            value = safety.get(key)
            if isinstance(value, int | float):
                out[key] = float(value)
    return out


class View:
    """What the server answers from: the index of one run and what is read beside it.

    Args:
        source: A tick log or a run directory.
        live: Follow the log as it grows (a run in progress; the directory may hold no log yet).
        control: The port of the run's controller on 127.0.0.1 (``/api/control`` is forwarded to it).
    """

    def __init__(self, source: str | Path, *, live: bool = False, control: int | None = None) -> None:
        self.source = Path(source)
        self.live = live
        self.control = control
        self.index: RunIndex | None = None
        self.details: list[dict[str, Any]] = []
        self.details_note = ""
        self.details_ready = False
        self.limits: dict[str, float] = {}
        self._outline: dict[str, Any] | None = None
        self._outline_version = -1
        self._lock = threading.Lock()
        self.changed = threading.Condition()
        self.started = time.time()
        if not live:
            self._attach(RunIndex.open(self.source))

    def _attach(self, index: RunIndex) -> None:
        self.index = index
        self.limits = cell_limits(index)
        self.details_note = "loading the tree file again for parameters and ports..."
        # Loading the tree again (its skills, its subtrees) takes about a second: the page opens
        # without it and shows parameters and ports as soon as they are known.
        self._details_thread = threading.Thread(target=self._load_details, args=(index,), name="pinsert-view-tree",
                                                daemon=True)
        self._details_thread.start()

    def _load_details(self, index: RunIndex) -> None:
        details, note = node_details(index)
        with self._lock:
            self.details, self.details_note = details, note
            self.details_ready = True
            self._outline = None

    def wait_details(self, timeout: float = 30.0) -> None:
        """Wait until the tree's parameters and ports are loaded (or known not to be)."""
        thread = getattr(self, "_details_thread", None)
        if thread is not None:
            thread.join(timeout)

    def poll(self) -> bool:
        """Index what was written since the last call; True when something was."""
        if self.index is None:
            try:
                self._attach(RunIndex.open(self.source, since=self.started - 1.0))
            except PinsertError:
                return False
            grew = True
        else:
            grew = self.index.refresh()
        if grew:
            with self.changed:
                self.changed.notify_all()
        return grew

    def follow(self, stop: threading.Event, period: float = 0.25) -> None:
        """Poll every ``period`` seconds until ``stop`` is set or the log's end record is read."""
        while not stop.wait(period):
            self.poll()
            if self.index is not None and self.index.end is not None:
                with self.changed:
                    self.changed.notify_all()
                return

    def outline(self) -> dict[str, Any]:
        """The run's outline (``/api/meta``), rebuilt only when the index grew."""
        ix = self.index
        if ix is None:
            return {"waiting": str(self.source)}
        with self._lock:
            if self._outline is not None and self._outline_version == ix.version:
                return self._outline
            run_wires = wires(ix.run_dir)
            run_events = events(ix.run_dir)
            signals = sorted(ix.signals)
            extra = {**_event_signals(run_events), **blackbox_signals(ix.run_dir), **trace_signals(ix.run_dir)}
            marks = [{"t": t, "label": f"detent at {v:.2f} mm"} for t, v in ix.signals.get("/wire/detent_depth", [])]
            nodes = []
            recovery = ix.recovery_nodes
            for i, n in enumerate(ix.nodes):
                if not isinstance(n, dict):
                    n = {"name": f"(node {i}: not a mapping in the log)"}
                parent = n.get("parent")
                if isinstance(parent, bool) or not isinstance(parent, int) or not 0 <= parent < i:
                    parent = None if i == 0 else 0  # a malformed parent: hung under the root, not lost
                entry = {"id": i, "name": str(n.get("name", "")), "kind": str(n.get("kind", "")),
                         "type": str(n.get("type", "")), "parent": parent, "recovery": i in recovery}
                if i < len(self.details):
                    entry.update(self.details[i])
                elif n.get("loc"):
                    entry["loc"] = n["loc"]
                nodes.append(entry)
            self._outline = _finite({
                "log": str(ix.log_path),
                "run": str(ix.run_dir),
                "live": self.live,
                "tick_hz": ix.header.get("tick_hz"),
                "t0": ix.header.get("t0", 0.0),
                "header": {k: v for k, v in ix.header.items() if k not in ("nodes", "blackboard")},
                "nodes": nodes,
                "details_note": self.details_note,
                "details_ready": self.details_ready,
                "first_tick": int(ix.ticks[0]) if ix.ticks else 0,
                "last_tick": ix.last_tick,
                "last_t": ix.last_time,
                "end": ix.end,
                "wires": run_wires,
                "spans": ix.skill_spans(),
                "recoveries": ix.recovery_spans(),
                "failures": list(ix.failures),
                "frames": frames(ix.run_dir, run_events, run_wires),
                "signals": signals + sorted(extra),
                "limits": self.limits,
                "marks": marks,
            })
            self._outline_version = ix.version
            return self._outline

    def signal_window(self, t0: float, t1: float) -> dict[str, Any]:
        """The signals in ``[t0, t1]``: the blackboard's numbers, the records' events, the black box, the trace."""
        ix = self.index
        if ix is None:
            return {}
        out: dict[str, Any] = ix.signal_window(t0, t1)
        extra: dict[str, Any] = {**_event_signals(events(ix.run_dir)), **blackbox_signals(ix.run_dir),
                                 **trace_signals(ix.run_dir)}
        for name, points in extra.items():
            out[name] = [[t, v] for t, v in points if t0 <= t <= t1]
        return _finite(out)


def _event_signals(run_events: list[dict[str, Any]]) -> dict[str, list[tuple[float, float]]]:
    """Signals of the records: the robot's position at each event, each insertion's peak force."""
    out: dict[str, list[tuple[float, float]]] = {}
    for ev in run_events:
        robot = ev["cell"].get("robot") if isinstance(ev["cell"], dict) else None
        if isinstance(robot, list) and len(robot) == 3 and all(isinstance(v, int | float) for v in robot):
            for axis, v in zip("xyz", robot, strict=True):
                out.setdefault(f"records: robot.{axis} (mm)", []).append((ev["t"], float(v)))
        if ev["kind"] == "peak" and isinstance(ev["detail"].get("force_n"), int | float):
            out.setdefault("records: peak force (N)", []).append((ev["t"], float(ev["detail"]["force_n"])))
    return out


class _Handler(BaseHTTPRequestHandler):
    server: _Server
    disable_nagle_algorithm = True  # headers and body go out at once (no 40 ms delayed-ACK stall per answer)
    # protocol_version stays HTTP/1.0: one connection per answer

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s " + format, self.address_string(), *args)

    def do_GET(self) -> None:
        url = urllib.parse.urlsplit(self.path)
        query = {k: v[-1] for k, v in urllib.parse.parse_qs(url.query).items()}
        view = self.server.view
        try:
            if url.path in ("/", "/index.html"):
                self._file(STATIC / "index.html")
            elif url.path.startswith("/static/"):
                self._file(STATIC / url.path[len("/static/"):], root=STATIC)
            elif url.path.startswith("/file/") and view.index is not None:
                self._file(view.index.run_dir / urllib.parse.unquote(url.path[len("/file/"):]),
                           root=view.index.run_dir)
            elif url.path == "/api/meta":
                self._json(view.outline())
            elif url.path == "/api/live":
                self._live()
            elif url.path == "/api/control":
                self._control("GET", "/status", None)
            elif view.index is None:
                self._json({"waiting": str(view.source)})
            elif url.path == "/api/state":
                self._json(_finite(view.index.state(int(query.get("tick", "0")))))
            elif url.path == "/api/tick":
                self._json({"tick": view.index.tick_of(float(query.get("t", "0")))})
            elif url.path == "/api/transitions":
                self._json(_finite(view.index.transition_rows(
                    tick=int(query.get("tick", "0")), include=query.get("include", ""),
                    exclude=query.get("exclude", ""), hide_idle=query.get("idle", "0") != "1")))
            elif url.path == "/api/signals":
                self._json(view.signal_window(float(query.get("t0", "-inf")), float(query.get("t1", "inf"))))
            else:
                self.send_error(HTTPStatus.NOT_FOUND)
        except ValueError as exc:
            self.send_error(HTTPStatus.BAD_REQUEST, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            pass

    def do_POST(self) -> None:
        url = urllib.parse.urlsplit(self.path)
        try:
            if url.path.startswith("/api/control/"):
                length = min(int(self.headers.get("Content-Length") or 0), 1 << 16)
                self._control("POST", "/" + url.path[len("/api/control/"):], self.rfile.read(length))
            else:
                self.send_error(HTTPStatus.NOT_FOUND)
        except ValueError as exc:
            self.send_error(HTTPStatus.BAD_REQUEST, str(exc))
        except (BrokenPipeError, ConnectionResetError):
            pass

    def _control(self, method: str, path: str, body: bytes | None) -> None:
        """Forward a control request to the run's controller; its answer (or why there is none)."""
        import http.client

        port = self.server.view.control
        if port is None:
            self._json({"available": False, "why": "a run on disk: nothing to pause (pinsert run --view pauses, "
                        "steps and sets breakpoints on a run as it ticks)"})
            return
        con = http.client.HTTPConnection(HOST, port, timeout=15)
        try:
            con.request(method, path, body=body, headers={"Content-Type": "application/json"})
            answer = con.getresponse()
            data, code = answer.read(), answer.status
        except OSError:
            self._json({"available": False, "state": "over", "why": "the run is over"})
            return
        finally:
            con.close()
        self.send_response(code)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(data)

    def _json(self, value: Any) -> None:
        body = json.dumps(value, separators=(",", ":"), default=str).encode()
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "application/json")
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _file(self, path: Path, root: Path | None = None) -> None:
        path = path.resolve()
        if (root is not None and not path.is_relative_to(root.resolve())) or not path.is_file():
            self.send_error(HTTPStatus.NOT_FOUND)
            return
        body = path.read_bytes()
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", mimetypes.guess_type(path.name)[0] or "application/octet-stream")
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def _live(self) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "close")
        self.close_connection = True
        self.end_headers()
        view = self.server.view
        last = None
        while not self.server.stopping.is_set():
            ix = view.index
            now = None if ix is None else (ix.last_tick, ix.end is not None)
            if now != last and ix is not None:
                last = now
                data = json.dumps(_finite({"tick": ix.last_tick, "t": ix.last_time, "end": ix.end}))
                self.wfile.write(f"data: {data}\n\n".encode())
                self.wfile.flush()
                if ix.end is not None:
                    return
            with view.changed:
                view.changed.wait(1.0)


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, view: View, port: int) -> None:
        self.view = view
        self.stopping = threading.Event()
        super().__init__((HOST, port), _Handler)


class ViewServer:
    """The viewer served on loopback, in a thread; a context manager.

    Args:
        view: What to serve.
        port: The port (0: any free one).
    """

    def __init__(self, view: View, port: int = 0) -> None:
        self.view = view
        self._server = _Server(view, port)
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()

    @property
    def url(self) -> str:
        """The page's address."""
        host, port = self._server.server_address[:2]
        return f"http://{host!s}:{port}/"

    def start(self) -> ViewServer:
        """Serve (and follow the log, when live) in background threads."""
        self._threads.append(threading.Thread(target=self._server.serve_forever, name="pinsert-view", daemon=True))
        if self.view.live:
            self._threads.append(threading.Thread(target=self.view.follow, args=(self._stop,),
                                                  name="pinsert-view-follow", daemon=True))
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        """Stop serving. Safe to call twice."""
        self._stop.set()
        self._server.stopping.set()
        with self.view.changed:
            self.view.changed.notify_all()
        self._server.shutdown()
        self._server.server_close()
        for t in self._threads:
            t.join(timeout=2.0)
        self._threads.clear()

    def __enter__(self) -> ViewServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def wait(self) -> None:
        """Block until interrupted (Ctrl-C)."""
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
