"""Breakpoints, stepping and fault injection on a simulated run: the run controller.

The controller lives in the run's process. It is a pair of tick handlers of the runner
(:class:`pinsert.bt.runner.Runner`) and a small loopback HTTP channel (:class:`ControlServer`)
that ``pinsert view --control PORT`` forwards the page's requests to.

How a pause is exact: on a simulated cell the clock only advances when the runner waits for
the next tick, after the post-tick handlers. The controller's post-tick handler decides after
tick ``N`` whether to stop (a breakpoint hit, a step done, a pause asked for); its pre-tick
handler, run before tick ``N + 1`` (the first handler of the list), then blocks until resumed.
While it blocks the clock does not move, so neither does anything of the simulated cell; the
tick log is flushed first, so that the page can show tick ``N``. The controller is installed
through ``post_tick`` alone (what :func:`pinsert.app.jobs.run_job` takes): its first call puts
the pre-tick handler at the head of ``runner.pre_tick``. Pausing at tick ``N`` therefore
means: tick ``N`` ran, the clock moved one period on (as it always does before the next tick),
and tick ``N + 1`` has not started.

With the runner's ``skip_idle`` mode the handlers are still called every period, so a pause,
a step of one tick (one period) and a cell-time breakpoint stop at the same tick as without
it; a node changes status only in a real tick, so node breakpoints agree too.

A node breakpoint fires after the tick in which the node's status changes: ``start`` when it
goes from idle (INVALID) to anything, or from SUCCESS/FAILURE to RUNNING; ``success`` and
``failure`` when it becomes SUCCESS or FAILURE. A node that finishes and starts again within
one tick (SUCCESS to SUCCESS) is not seen to start: py_trees' composites reset their children
to idle before they run them again, so in pinsert's trees this is the rare case.

Only on a simulated cell (``runner.clock.simulated``): on the wall clock, stopping the tree
would leave every motion the skills started running, so every request that would pause is
refused (:class:`ControlError`).

Every operator action that changes the run (a fault injected) is logged at WARNING on this
module's logger, which the tick log records in the next tick's ``log``; pauses and resumes are
logged at INFO; and each action is appended to ``RUN_DIR/operator.jsonl``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
import urllib.parse
from collections.abc import Callable
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from pinsert.base.errors import PinsertError

log = logging.getLogger(__name__)

WHEN = ("start", "success", "failure")
"""What a node breakpoint waits for."""

STEPS = ("tick", "skill", "wire")
"""What a step runs to: one tick; the next start or end of a leaf; the next wire's begin."""

FAULT_KINDS = ("dropped_frames", "black_frames", "light_failure", "force_noisy", "force_stuck", "force_silent",
               "axis_stall", "pin_slip", "pin_drop")
"""The simulated cell's faults that make sense injected mid-run (:mod:`pinsert.hal.sim.faults`)."""

_VERB = {"start": "starts", "success": "succeeds", "failure": "fails"}

REAL_CELL = ("this cell runs on the wall clock: pausing the tree would leave the motions it started running, "
             "so the run cannot be paused, stepped or given breakpoints")


class ControlError(PinsertError):
    """A control request that cannot be done (bad input, a real cell, the run not paused)."""


class RunController:
    """Pause, step, breakpoints and fault injection for one run; thread-safe.

    Give :meth:`handlers` to the runner's ``post_tick``; the operator's requests
    (:meth:`pause`, :meth:`resume`, :meth:`step`, :meth:`add_breakpoint`, :meth:`inject`...)
    come from any thread (the control server's).

    Args:
        run_dir: Where to append ``operator.jsonl`` (None: beside the runner's tick log, or nowhere).
        oracle: How to reach the simulated cell's test API, given the runner's cell
            (default :func:`pinsert.hal.sim.oracle.oracle_for`).
    """

    def __init__(self, run_dir: str | Path | None = None, oracle: Callable[[Any], Any] | None = None) -> None:
        self.run_dir = Path(run_dir) if run_dir is not None else None
        self._oracle_for = oracle
        self._cond = threading.Condition()
        self._runner: Any = None
        self.simulated: bool | None = None
        """Whether the run's clock is simulated (None until the first tick)."""
        self.over = False
        self._paused = False
        self._paused_tick = 0
        self._paused_t = 0.0
        self._tick_t = 0.0
        self._reason = ""
        self._want: str | None = None
        self._step: str | None = None
        self._step_from = 0
        self._breakpoints: list[dict[str, Any]] = []
        self._next_id = 1
        self._order: list[py_trees.behaviour.Behaviour] = []
        self._paths: list[str] = []
        self._leaves: list[py_trees.behaviour.Behaviour] = []
        self._wire_children: list[py_trees.behaviour.Behaviour] = []
        self._last: dict[int, Status] = {}
        self._snapshot: list[Status] = []
        self._wire_last: list[Status] = []
        self._work: list[tuple[Callable[[], Any], dict[str, Any]]] = []
        self.actions: list[dict[str, Any]] = []
        """The operator's actions, in order (``tick``, ``t``, ``action``, ...)."""
        self._version = 0

    # ------------------------------------------------------------------ handlers
    def handlers(self) -> list[Callable[[Any], None]]:
        """The handlers to give the runner's ``post_tick`` (the pre-tick one installs itself)."""
        return [self.post_tick]

    def _install(self, runner: Any) -> None:
        from pinsert.bt.ticklog import structure

        self._runner = runner
        self.simulated = bool(getattr(runner.clock, "simulated", False))
        if self.run_dir is None and getattr(runner, "ticklog", None) is not None:
            self.run_dir = Path(runner.ticklog.path).parent
        self._order, _ = structure(runner.root)
        parent: dict[int, int] = {}
        for i, node in enumerate(self._order):
            for child in node.children:
                parent[id(child)] = i
        self._paths = []
        for node in self._order:
            p = parent.get(id(node))
            self._paths.append(node.name if p is None else f"{self._paths[p]}/{node.name}")
        self._leaves = [n for n in self._order if not n.children]
        self._wire_children = [n.decorated for n in self._order if isinstance(n, py_trees.decorators.ForEach)]
        if not self.simulated:
            if self._breakpoints or self._want:
                log.warning("breakpoints and pauses ignored: %s", REAL_CELL)
            self._breakpoints.clear()
            self._want = None
            self._step = None
            return
        for bp in list(self._breakpoints):  # those set before the run started
            if "node" in bp and "id_node" not in bp:
                try:
                    bp.update(self._resolve(bp["node"]))
                except ControlError as exc:
                    log.warning("%s: dropped", exc)
                    self._breakpoints.remove(bp)
        self._watch_baseline()
        runner.pre_tick.insert(0, self.pre_tick)

    @property
    def paths(self) -> list[str]:
        """Every node's path (names from the root, ``/``-joined), by node id (the tick log's ids)."""
        return list(self._paths)

    def _watch_baseline(self) -> None:
        self._last = {bp["id_node"]: self._order[bp["id_node"]].status for bp in self._breakpoints if "id_node" in bp}

    def post_tick(self, runner: Any) -> None:
        """After each tick: has a breakpoint fired or a step ended? Then pause before the next tick."""
        if self._runner is not runner:
            with self._cond:
                self._install(runner)
        if not self.simulated or self.over:
            return
        self._tick_t = runner.clock.now()
        if not self._breakpoints and self._step is None:
            return
        with self._cond:
            hit = self._check(runner)
            if hit is not None and self._want is None:
                self._want = hit
        if self._want is not None and runner.root.status in (Status.SUCCESS, Status.FAILURE):
            self.pre_tick(runner)  # the tree is done: no next tick to pause before, so pause here

    def _check(self, runner: Any) -> str | None:
        """The reason to pause after this tick, or None."""
        hit: str | None = None
        now = runner.clock.now()
        for bp in list(self._breakpoints):
            if "t" in bp:
                if now >= bp["t"] - 1e-12 and not bp.get("hit"):
                    bp["hit"] = True
                    hit = hit or f"cell time {bp['t']:g} s"
                continue
            i = bp.get("id_node")
            if i is None:
                continue
            status = self._order[i].status
            prev = self._last.get(i, Status.INVALID)
            if status is prev:
                continue
            fired = (
                (bp["on"] == "start" and (prev is Status.INVALID or status is Status.RUNNING))
                or (bp["on"] == "success" and status is Status.SUCCESS)
                or (bp["on"] == "failure" and status is Status.FAILURE)
            )
            if fired:
                hit = hit or f"{bp['path']} {_VERB[bp['on']]}"
        for i in self._last:
            self._last[i] = self._order[i].status
        if self._step == "tick":
            hit = hit or "step: one tick"
        elif self._step == "skill":
            now_leaves = [n.status for n in self._leaves]
            if now_leaves != self._snapshot:
                changed = next(n for n, s in zip(self._leaves, self._snapshot, strict=True) if n.status is not s)
                hit = hit or f"step: {changed.name} {'starts' if changed.status is Status.RUNNING else 'ends'}"
        elif self._step == "wire":
            now_wires = [n.status for n in self._wire_children]
            for n, prev_s, s in zip(self._wire_children, self._wire_last, now_wires, strict=True):
                if s is Status.RUNNING and prev_s is not Status.RUNNING:
                    hit = hit or f"step: the next wire begins ({n.name})"
            self._wire_last = now_wires
        return hit

    def pre_tick(self, runner: Any) -> None:
        """Before each tick: block while paused (the simulated clock and the cell stand still)."""
        if self._want is None:
            return
        with self._cond:
            if self._want is None or self.over:
                return
            self._paused = True
            self._paused_tick = runner.ticks
            self._paused_t = self._tick_t
            self._reason = self._want
            self._want = None
            self._step = None
            self._version += 1
            self._flush(runner)
            log.info("operator: paused at tick %d, t = %.3f s (%s)", runner.ticks, self._paused_t, self._reason)
            self._cond.notify_all()
            try:
                while self._paused:
                    while self._work:
                        fn, slot = self._work.pop(0)
                        try:
                            slot["value"] = fn()
                        except Exception as exc:
                            slot["error"] = exc
                        slot["done"] = True
                        self._cond.notify_all()
                    self._cond.wait(0.1)  # a timeout: Ctrl-C (KeyboardInterrupt) gets through
            finally:
                self._paused = False
                self._version += 1
                for _, slot in self._work:
                    slot["error"] = ControlError("the run ended before this was done")
                    slot["done"] = True
                self._work.clear()
                self._cond.notify_all()
            if self._step == "skill":
                self._snapshot = [n.status for n in self._leaves]
            elif self._step == "wire":
                self._wire_last = [n.status for n in self._wire_children]
            self._watch_baseline()
            log.info("operator: %s at tick %d", f"step ({self._step})" if self._step else "resumed", runner.ticks)

    @staticmethod
    def _flush(runner: Any) -> None:
        """Write out the tick log's buffer, so that the page can show the tick paused at."""
        fh = getattr(getattr(runner, "ticklog", None), "_fh", None)  # TickLog has no public flush
        if fh is not None:
            with contextlib.suppress(OSError, ValueError):
                fh.flush()

    # ------------------------------------------------------------------ requests
    def _refuse_real(self) -> None:
        if self.simulated is False:
            raise ControlError(REAL_CELL)
        if self.over:
            raise ControlError("the run is over")

    def pause(self) -> dict[str, Any]:
        """Pause before the next tick."""
        with self._cond:
            self._refuse_real()
            if not self._paused:
                self._want = self._want or "paused by the operator"
            return self._status()

    def resume(self) -> dict[str, Any]:
        """Go on ticking (breakpoints stay set)."""
        with self._cond:
            self._refuse_real()
            self._step = None
            self._paused = False
            self._cond.notify_all()
            return self._status()

    def step(self, what: str) -> dict[str, Any]:
        """Run one tick, or to the next start or end of a leaf (``skill``), or to the next wire's begin.

        Raises:
            ControlError: ``what`` is not one of :data:`STEPS`, the run is not paused, or the cell is real.
        """
        with self._cond:
            self._refuse_real()
            if what not in STEPS:
                raise ControlError(f"step: one of {', '.join(STEPS)}, got {what!r}")
            if not self._paused:
                raise ControlError("step: the run is not paused (pause it first)")
            if what == "wire" and not self._wire_children:
                raise ControlError("step wire: this tree has no for_each over wires")
            self._step = what
            self._paused = False
            self._cond.notify_all()
            return self._status()

    def _resolve(self, node: Any) -> dict[str, Any]:
        if not self._order:
            return {}
        if isinstance(node, int) and not isinstance(node, bool) and 0 <= node < len(self._order):
            return {"id_node": node, "path": self._paths[node]}
        if isinstance(node, str):
            if node.isdigit() and int(node) < len(self._order):
                return {"id_node": int(node), "path": self._paths[int(node)]}
            matches = [i for i, p in enumerate(self._paths) if p == node or p.endswith("/" + node)]
            if len(matches) == 1:
                return {"id_node": matches[0], "path": self._paths[matches[0]]}
            if len(matches) > 1:
                raise ControlError(f"breakpoint: {len(matches)} nodes match '{node}'; give its id or full path "
                                   f"(e.g. {self._paths[matches[0]]})")
        raise ControlError(f"breakpoint: no node {node!r} (a node id 0-{len(self._order) - 1} or its path)")

    def add_breakpoint(self, node: Any = None, on: str = "failure", t: Any = None) -> dict[str, Any]:
        """Pause after the tick in which ``node`` (id or path) starts, succeeds or fails; or at cell time ``t``.

        Raises:
            ControlError: neither or both given, an unknown node, a bad ``on``, ``t`` not a number, a real cell.
        """
        with self._cond:
            self._refuse_real()
            if (node is None) == (t is None):
                raise ControlError("breakpoint: give a node (id or path) with on=start|success|failure, or a cell "
                                   "time t")
            bp: dict[str, Any]
            if t is not None:
                try:
                    tf = float(t)
                except (TypeError, ValueError):
                    raise ControlError(f"breakpoint: t must be a cell time in seconds, got {t!r}") from None
                if not tf >= 0 or tf == float("inf"):
                    raise ControlError(f"breakpoint: t must be a finite cell time >= 0 s, got {t!r}")
                bp = {"id": self._next_id, "t": tf}
            else:
                if on not in WHEN:
                    raise ControlError(f"breakpoint: on must be one of {', '.join(WHEN)}, got {on!r}")
                bp = {"id": self._next_id, "node": node, "on": on, **self._resolve(node)}
                if "id_node" in bp:
                    self._last[bp["id_node"]] = self._order[bp["id_node"]].status
            self._next_id += 1
            self._breakpoints.append(bp)
            self._version += 1
            return self._status()

    def remove_breakpoint(self, bp_id: Any) -> dict[str, Any]:
        """Remove the breakpoint of that id (``all``: every one)."""
        with self._cond:
            if bp_id == "all":
                self._breakpoints.clear()
            else:
                before = len(self._breakpoints)
                self._breakpoints = [b for b in self._breakpoints if str(b["id"]) != str(bp_id)]
                if len(self._breakpoints) == before:
                    raise ControlError(f"no breakpoint {bp_id!r}")
            self._version += 1
            return self._status()

    def inject(self, fault: dict[str, Any], timeout: float = 10.0) -> dict[str, Any]:
        """Inject a fault of the simulated cell now (the run must be paused); recorded as an operator's action.

        Raises:
            ControlError: not paused, a real cell, a kind not in :data:`FAULT_KINDS`, a bad fault entry.
        """
        if not isinstance(fault, dict) or fault.get("kind") not in FAULT_KINDS:
            kind = fault.get("kind") if isinstance(fault, dict) else fault
            raise ControlError(f"inject: kind must be one of {', '.join(FAULT_KINDS)}, got {kind!r}")
        fault = {k: v for k, v in fault.items() if k != "start"}  # now
        slot: dict[str, Any] = {"done": False}
        with self._cond:
            self._refuse_real()
            if not self._paused:
                raise ControlError("inject: pause the run first (a fault is injected at a tick the page shows)")
            self._work.append((lambda: self._do_inject(fault), slot))
            self._cond.notify_all()
            end = time.monotonic() + timeout
            while not slot["done"]:
                if not self._cond.wait(max(0.0, end - time.monotonic())) and time.monotonic() >= end:
                    raise ControlError("inject: the run did not answer")
            if "error" in slot:
                err = slot["error"]
                raise err if isinstance(err, ControlError) else ControlError(f"inject: {err}")
            return self._status()

    def _do_inject(self, fault: dict[str, Any]) -> Any:
        """In the run's thread, while paused: the oracle's ``inject``; logged and recorded."""
        from pinsert.base.errors import ConfigError

        runner = self._runner
        if runner.cell is None:
            raise ControlError("inject: this run has no cell (--no-cell): there is nothing to inject a fault into")
        find: Callable[[Any], Any]
        if self._oracle_for is not None:
            find = self._oracle_for
        else:
            from pinsert.hal.sim.oracle import oracle_for

            find = oracle_for
        try:
            done = find(runner.cell).inject(dict(fault))
        except ConfigError as exc:
            raise ControlError(f"inject: {exc.message}") from None
        except PinsertError as exc:
            raise ControlError(f"inject: {exc}") from None
        params = {k: v for k, v in fault.items() if k != "kind"}
        action = {"action": "inject", "tick": runner.ticks, "t": runner.clock.now(), "fault": fault,
                  "start": getattr(done, "start", None)}
        self.actions.append(action)
        log.warning("operator: injected fault %s%s at tick %d, t = %.3f s", fault["kind"],
                    f" {json.dumps(params, sort_keys=True)}" if params else "", runner.ticks, runner.clock.now())
        self._record(action)
        self._version += 1
        return done

    def _record(self, action: dict[str, Any]) -> None:
        if self.run_dir is None:
            return
        try:
            with open(self.run_dir / "operator.jsonl", "a", encoding="utf-8") as fh:
                fh.write(json.dumps(action, default=str) + "\n")
        except OSError as exc:
            log.warning("operator.jsonl: %s", exc)

    def finished(self) -> None:
        """The run is over: every request is refused from now on, and nothing waits."""
        with self._cond:
            self.over = True
            self._paused = False
            self._want = None
            self._version += 1
            self._cond.notify_all()

    def status(self) -> dict[str, Any]:
        """What the page shows: paused or running, at which tick and why, the breakpoints, the actions."""
        with self._cond:
            return self._status()

    def wait_paused(self, timeout: float = 10.0) -> bool:
        """Wait until the run is paused (or over); whether it is paused. For tests and scripts."""
        end = time.monotonic() + timeout
        with self._cond:
            while not self._paused and not self.over:
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return self._paused

    def _status(self) -> dict[str, Any]:
        runner = self._runner
        state = "over" if self.over else "waiting" if runner is None else "paused" if self._paused else "running"
        return {
            "available": True,
            "simulated": self.simulated,
            "why": REAL_CELL if self.simulated is False else "",
            "state": state,
            "tick": self._paused_tick if self._paused else (runner.ticks if runner is not None else 0),
            "t": self._paused_t if self._paused else self._tick_t,
            "reason": self._reason if self._paused else "",
            "stepping": self._step,
            "breakpoints": [{k: v for k, v in b.items() if k != "id_node"} | ({"node": b["id_node"]} if "id_node" in b
                            else {}) for b in self._breakpoints],
            "actions": list(self.actions),
            "faults": list(FAULT_KINDS),
            "version": self._version,
        }


class _ControlHandler(BaseHTTPRequestHandler):
    server: _ControlHTTP
    disable_nagle_algorithm = True

    def log_message(self, format: str, *args: Any) -> None:
        log.debug("%s " + format, self.address_string(), *args)

    def do_GET(self) -> None:
        if urllib.parse.urlsplit(self.path).path in ("/", "/status"):
            self._answer(HTTPStatus.OK, self.server.controller.status())
        else:
            self._answer(HTTPStatus.NOT_FOUND, {"error": f"no such control: {self.path}"})

    def do_POST(self) -> None:
        c = self.server.controller
        path = urllib.parse.urlsplit(self.path).path.strip("/")
        try:
            length = int(self.headers.get("Content-Length") or 0)
            raw = self.rfile.read(length) if length else b""
            try:
                body = json.loads(raw) if raw.strip() else {}
            except ValueError:
                raise ControlError("the request's body is not JSON") from None
            if not isinstance(body, dict):
                raise ControlError("the request's body must be a JSON object")
            if path == "pause":
                out = c.pause()
            elif path == "resume":
                out = c.resume()
            elif path == "step":
                out = c.step(str(body.get("what", "tick")))
            elif path == "breakpoints/add":
                out = c.add_breakpoint(node=body.get("node"), on=body.get("on", "failure"), t=body.get("t"))
            elif path == "breakpoints/remove":
                out = c.remove_breakpoint(body.get("id"))
            elif path == "inject":
                out = c.inject(body)
            else:
                self._answer(HTTPStatus.NOT_FOUND, {"error": f"no such control: /{path}"})
                return
        except ControlError as exc:
            self._answer(HTTPStatus.CONFLICT, {"error": exc.message if hasattr(exc, "message") else str(exc),
                                               **c.status()})
            return
        self._answer(HTTPStatus.OK, out)

    def _answer(self, code: HTTPStatus, value: Any) -> None:
        body = json.dumps(value, default=str).encode()
        try:
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):
            pass


class _ControlHTTP(ThreadingHTTPServer):
    daemon_threads = True

    def __init__(self, controller: RunController, port: int) -> None:
        self.controller = controller
        super().__init__(("127.0.0.1", port), _ControlHandler)


class ControlServer:
    """The controller's loopback HTTP channel, served in a thread; a context manager.

    Routes: ``GET /status``; ``POST /pause``, ``/resume``, ``/step`` ``{"what": "tick|skill|wire"}``,
    ``/breakpoints/add`` ``{"node": ID_OR_PATH, "on": "start|success|failure"}`` or ``{"t": S}``,
    ``/breakpoints/remove`` ``{"id": N|"all"}``, ``/inject`` ``{"kind": ..., PARAMS}``. Each
    answers the controller's status (with ``error`` and status 409 when refused).

    Args:
        controller: What to control.
        port: The port on 127.0.0.1 (0: any free one).
    """

    def __init__(self, controller: RunController, port: int = 0) -> None:
        self.controller = controller
        self._server = _ControlHTTP(controller, port)
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        """The port it listens on."""
        return int(self._server.server_address[1])

    def start(self) -> ControlServer:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self._server.serve_forever, name="pinsert-control", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving (the controller is told the run is over). Safe to call twice."""
        self.controller.finished()
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join(timeout=2.0)
            self._thread = None
        self._server.server_close()

    def __enter__(self) -> ControlServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
