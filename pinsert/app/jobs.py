"""Harness jobs: a connector and the wires to insert, run by a tree on a cell.

A job file (``configs/jobs/*.yaml``)::

    pinsert_job: 1
    job: demo                          # the job's name (this key marks a job file)
    connector: circular13              # a name in configs/connectors/, or a layout file
    tree: ../../trees/harness.yaml     # optional; relative to this file
    order: back_to_front               # or as_given (default back_to_front: see load_job)
    pin: {type: silver_064, protrusion_mm: [10, 40]}
    wires:
      - {wire: W1, hole: 1}
      - {wire: W2, hole: 7}

:func:`run_job` opens the cell, loads the tree with the job as its inputs, runs it with a
tick log, shows progress, and writes ``results.json`` and the annotated frames.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinsert.app import runstore
from pinsert.app.blackbox import open_blackbox
from pinsert.app.carry import KEYS, FingerRecorder, ResumeRefused, TaughtRecorder, holes_from, reference_from
from pinsert.app.journal import Journal, WireEntry
from pinsert.app.results import _entries, _results
from pinsert.app.resume import Plan, ResumeCheck, file_digest, resumed_cell, resumed_job, settle, stop_where
from pinsert.app.resume import plan as resume_plan
from pinsert.app.signals import stop_on_signals
from pinsert.app.trace import open_trace
from pinsert.app.witness import FaultWitness
from pinsert.base import resources, yamlio
from pinsert.base.errors import ConfigError, PinsertError
from pinsert.base.schema import OPTIONAL, REQUIRED, Integer, ListOf, Number, Schema, Section, String, Values, Vector
from pinsert.perception.connector import find_connector

log = logging.getLogger(__name__)

SPEC = 1
"""The project's root (trees/ and configs/ live here in a checkout)."""


@dataclass(frozen=True)
class Wire:
    """One wire of a job: its name and the hole it goes into."""

    name: str
    hole: int


@dataclass(frozen=True)
class Job:
    """A harness job, read from its file."""

    name: str
    path: Path
    connector: str
    tree: Path
    pin_type: str
    protrusion_mm: tuple[float, float]
    wires: tuple[Wire, ...]
    where: dict[str, Any] = field(default_factory=dict, compare=False, repr=False)
    """Locations in the job file of ``pin_type`` and ``protrusion_mm`` (for the checks against the cell)."""

    def tree_inputs(self) -> dict[str, Any]:
        """The values the harness tree receives as its inputs."""
        return {
            "connector": self.connector,
            "wires": [w.hole for w in self.wires],
            "pin_type": self.pin_type,
            "pin_length_min": float(self.protrusion_mm[0]),
            "pin_length_max": float(self.protrusion_mm[1]),
        }


def _check_job(v: Values) -> None:
    if v.pinsert_job != SPEC:
        raise ConfigError(f"unsupported job format {v.pinsert_job}; this pinsert reads pinsert_job: {SPEC}",
                          v.where("pinsert_job"))
    lo, hi = v.pin.protrusion_mm
    if not 0 < lo <= hi:
        raise ConfigError(f"'protrusion_mm' must be [min, max] with 0 < min <= max, got {[lo, hi]}",
                          v.pin.where("protrusion_mm"))


JOB = Schema(
    "job",
    Section(
        {
            "pinsert_job": Integer(doc=f"marks a job file; the format version ({SPEC})"),
            "job": String(doc="the job's name"),
            "description": String("", doc="one line about the job"),
            "connector": String(doc="a connector type on the search path, or a layout file (beside the job)"),
            "tree": String("", doc="the tree file, relative to the job (default: the library's harness tree)"),
            "order": String("back_to_front", choices=("back_to_front", "as_given"),
                            doc="back_to_front inserts the holes farthest from the camera first (no wire hides "
                                "a hole still to do)"),
            "pin": Section(
                {
                    "type": String("default", doc="the pin type the feeder presents"),
                    "protrusion_mm": Vector(2, (10.0, 40.0), item=Number(gt=0.0, max=1000.0), unit="mm",
                                            doc="[min, max] of how far the pin may protrude from the fingertips"),
                },
                doc="the production pin", title="pin", default=REQUIRED,
            ),
            "wires": ListOf(
                Section({"wire": String(OPTIONAL, doc="the wire's name (default W1, W2, ... by position)"),
                         "hole": Integer(doc="the hole it goes into")}, title="a wire"),
                default=REQUIRED, min_items=1, doc="the wires to insert (at least one; each hole once)",
            ),
        },
        title="a job",
        check=_check_job,
    ),
    doc="A harness job (``configs/jobs/*.yaml``): a connector and the wires to insert, run by a tree. The tree "
        "receives the job as its inputs: connector, wires (hole numbers), pin_type, pin_length_min, "
        "pin_length_max.",
)
"""The job file format."""


def load_job(path: str | Path) -> Job:
    """Read and check a job file through :data:`JOB`.

    Raises:
        ConfigError: with file:line:col and what was expected.
    """
    p = Path(path)
    d = yamlio.load_mapping(p)
    v = JOB.read(d)
    connector = v.connector
    local = p.parent / connector
    if connector.endswith((".yaml", ".yml")) and local.is_file():
        connector = str(local.resolve())  # a layout file beside the job
    layout = find_connector(connector, d.where("connector"))
    beside = p.parent / v.tree  # a tree file relative to the job, else a tree name on the search path
    tree = beside.resolve() if v.tree and beside.is_file() else resources.find(
        "tree", v.tree or "harness", d.where("tree") if v.tree else None)
    wires: list[Wire] = []
    seen: set[int] = set()
    for i, item in enumerate(v.wires):
        if item.hole not in layout.numbers:
            raise ConfigError(
                f"connector {layout.name} has no hole {item.hole} (holes: {', '.join(map(str, layout.numbers))})",
                item.where("hole"),
            )
        if item.hole in seen:
            raise ConfigError(f"hole {item.hole} is used by two wires", item.where("hole"))
        seen.add(item.hole)
        wires.append(Wire(item.wire if item.wire is not None else f"W{i + 1}", item.hole))
    check_layout(layout, v.wires, d.where("connector"))
    if v.order == "back_to_front":
        # A wire hides what stands behind it in the camera's view: insert the holes farthest
        # from the camera first, so that no wire stands in front of a hole still to be done.
        wires.sort(key=lambda w: -layout.hole(w.hole).v)
    where = {"pin_type": v.pin.where("type"), "protrusion_mm": v.pin.where("protrusion_mm")}
    return Job(v.job, p, connector, tree, v.pin.type, v.pin.protrusion_mm, tuple(wires), where)


def check_layout(layout: Any, wires: Any, connector_at: Any) -> None:
    """The job's holes lie on the face, clear of every other hole and of the registration mark.

    A hole's outline is its diameter plus its lead-in chamfer on each side. Errors point at the
    job's wire (a hole off the face or overlapping another) or its ``connector:`` line (the mark
    on a hole: the numbering could not be proven).

    Raises:
        ConfigError: at FILE:LINE:COL of the job.
    """
    r = layout.hole_diameter / 2.0 + layout.chamfer
    by_number = {h.number: h for h in layout.holes}
    mu, mv = layout.mark
    hu, hv = layout.mark_size[0] / 2.0, layout.mark_size[1] / 2.0
    for h in layout.holes:
        # nearest point of the mark's rectangle to the hole's centre
        du = max(abs(h.u - mu) - hu, 0.0)
        dv = max(abs(h.v - mv) - hv, 0.0)
        if math.hypot(du, dv) < r:
            raise ConfigError(f"connector {layout.name}: its registration mark at ({mu:g}, {mv:g}) mm sits on hole "
                              f"{h.number}: the holes' numbering cannot be proven", connector_at)
    for item in wires:
        h = by_number[item.hole]
        if layout.shape == "circle":
            off = math.hypot(h.u, h.v) + r > layout.size[0] / 2.0 + 1e-9
        else:
            off = abs(h.u) + r > layout.size[0] / 2.0 + 1e-9 or abs(h.v) + r > layout.size[1] / 2.0 + 1e-9
        if off:
            raise ConfigError(f"hole {h.number} of connector {layout.name} at ({h.u:g}, {h.v:g}) mm does not lie on "
                              f"its face ({layout.shape} {layout.size[0]:g} mm)", item.where("hole"))
        for other in layout.holes:
            gap = math.hypot(other.u - h.u, other.v - h.v)
            if other.number != h.number and gap < 2.0 * r:
                raise ConfigError(f"hole {h.number} of connector {layout.name} overlaps hole {other.number} "
                                  f"({gap:.2f} mm apart, each {2 * r:.2f} mm across with its chamfer)",
                                  item.where("hole"))


def check_job_against_cell(job: Job, cell: Any) -> None:
    """The job's pin type exists at the cell's feeder, and its length range fits the feeder's.

    The feeder's types come from ``cell.stations.pin_types()`` (name -> (min, max) protrusion,
    mm) when the stations say; a cell whose stations do not is not checked here.

    Raises:
        ConfigError: at the job's ``pin:`` entries.
    """
    types_of = getattr(cell.stations, "pin_types", None)
    if types_of is None:
        return
    types = types_of()
    if job.pin_type not in types:
        raise ConfigError(f"pin type '{job.pin_type}' is not at the cell's feeder (it has: "
                          f"{', '.join(sorted(types))})", job.where.get("pin_type"))
    lo, hi = (float(x) for x in types[job.pin_type])
    jlo, jhi = job.protrusion_mm
    if jlo > lo or jhi < hi:
        raise ConfigError(f"'protrusion_mm' [{jlo:g}, {jhi:g}] mm does not contain the feeder's range for "
                          f"{job.pin_type} [{lo:g}, {hi:g}] mm: a pin outside the job's range would be driven "
                          f"where the procedure has not looked", job.where.get("protrusion_mm"))


class _Progress:
    """One status line, rewritten at most a few times a second (or plain log lines without a TTY)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled
        self.tty = enabled and sys.stderr.isatty()
        self._last = 0.0
        self.done = 0
        self.inserted = 0

    def wire_end(self, entry: WireEntry) -> None:
        self.done += 1
        self.inserted += int(entry.inserted)
        if self.enabled and not self.tty:
            state = "inserted" if entry.inserted else f"skipped ({entry.reason})"
            sys.stderr.write(f"wire {self.done}/{self.total}: hole {entry.hole} {state}\n")

    def tick(self, t: float, current: str) -> None:
        if not self.tty:
            return
        now = time.monotonic()
        if now - self._last < 0.25:
            return
        self._last = now
        line = f"\r wires {self.done}/{self.total} ({self.inserted} in)  t={t:7.2f}s  {current[:60]:<60}"
        sys.stderr.write(line)
        sys.stderr.flush()

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def _current_skill(root: Any) -> str:
    """Name and feedback of the deepest running behaviour."""
    node = root
    while True:
        children = getattr(node, "children", None)
        running = [c for c in children or [] if c.status.value == "RUNNING"]
        if not running:
            break
        node = running[0]
    return f"{node.name}: {node.feedback_message}" if node.feedback_message else node.name


def run_job(
    job_path: str | Path,
    cell_path: str | Path | None = None,
    seed: int = 0,
    out_dir: str | Path | None = None,
    *,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
    max_time_per_wire: float = 120.0,
    ticklog: bool = True,
    post_tick: list[Any] | None = None,
    max_ticks: int | None = None,
    max_time: float | None = None,
    tick_hz: float | None = None,
    resume: str | Path | None = None,
    skip_idle: bool = False,
    blackbox: bool | None = None,
) -> dict[str, Any]:
    """Run a harness job on a cell; return the results (also written to ``out_dir/results.json``).

    ``resume`` continues the stopped run in that directory (:mod:`pinsert.app.resume`) with its
    seed, records (``run.db``) and, on a simulated cell, world (``out_dir`` and ``seed`` ignored).

    ``post_tick`` handlers are called with the runner after every tick (observers: a test's
    fault injection, a benchmark's probe). ``max_ticks`` and ``max_time`` (cell seconds) stop
    the run early (default: ``max_time_per_wire`` a wire plus 120 s); ``tick_hz`` replaces the
    cell's tick rate. The cell is a file or a name on the search path (default ``sim``).
    ``skip_idle`` skips the tree's tick while every running skill only waits
    (:class:`pinsert.bt.runner.Runner`: the same outcome, tick for tick).
    ``blackbox`` switches the black box of failed skills (:mod:`pinsert.app.blackbox`) on or
    off (default: as the cell config's ``options.blackbox`` says, on).

    Raises:
        ConfigError: a bad job, tree or cell file.
        HalError: a device could not be opened.
    """
    import py_trees

    from pinsert.app.logheader import run_meta
    from pinsert.bt.loader import load_tree
    from pinsert.bt.runner import Runner
    from pinsert.bt.ticklog import TickLog
    from pinsert.hal.cellconfig import open_cell

    full_job, job, plan, seed, out = _prepare(job_path, seed, out_dir, resume)
    # A process may run many jobs (trials): nothing of an earlier run may leak into this one.
    py_trees.blackboard.Blackboard.clear()
    given = resources.find("cell", cell_path) if cell_path else None
    cell_file = (resumed_cell(plan, resume or "", given) if plan is not None
                 else given or resources.find("cell", "sim"))  # a resume: the cell the run recorded
    tree = load_tree(job.tree, inputs=job.tree_inputs()) if plan is None else None
    wall0 = time.perf_counter()
    # every stop signal after the first is noted, not fatal, until results.json is written: the
    # handlers stay installed over the results, not only over the run
    with stop_on_signals() as latch:
        with open_cell(cell_file, seed=seed, overrides=overrides) as cell:
            check_job_against_cell(job, cell)  # before anything moves
            journal, bar, oracle, store = _journal(cell, out, len(job.wires), progress, ticks := {"n": 0})
            store.set_meta(job=job.name, job_file=str(Path(job_path).resolve()), cell=str(Path(cell_file).resolve()),
                           cell_digest=file_digest(cell_file), seed=seed, state="running")
            (health, watchdog, guard), witness = _handlers(cell), FaultWitness(cell, journal)
            taught = TaughtRecorder(store, cell.clock, lambda: ticks["n"])
            check: list[Any] = []
            held = ""
            if plan is not None:
                try:
                    job, tree, check, held = _start_resume(plan, journal, oracle, job, cell, store, taught)
                except (ResumeRefused, KeyboardInterrupt) as exc:  # the cell disagrees with the records, or a stop
                    latch.armed = False
                    why = str(exc) if isinstance(exc, ResumeRefused) else (
                        f"{exc or 'interrupted'} during the resume's check of the cell, before the tree ran")
                    log.error("%s", why)
                    # with the world's state as the check left it (a pin pushed part of the way home)
                    store.event("run_end", cell.clock.now(), ticks["n"], {"reason": why}, world=True)
                    return _save(store, out, _results(full_job, cell_file, seed, _entries(store),
                                                      time.perf_counter() - wall0, cell.clock.now(), "FAILURE", why))
            assert tree is not None

            def count(_: Any) -> None:
                ticks["n"] += 1
                if ticks["n"] % 50 == 0:
                    bar.tick(cell.clock.now(), _current_skill(tree.root))

            log_ctx = TickLog(out / (f"ticks.resume{plan.part}.jsonl" if plan else "ticks.jsonl"), nodes=tree.nodes,
                              meta=run_meta(tree, cell_file, seed, job=job.name, job_file=str(Path(job_path).resolve()))
                              ) if ticklog else None
            box = open_blackbox(cell, out, blackbox, wire=lambda: _wire_name(job, journal))
            trace = open_trace(box, out)  # the whole run's signals, for pinsert view
            fingers = FingerRecorder(store, cell, tree.root, lambda: ticks["n"], held)
            py_trees.trees.setup(tree.root, cell=box.cell_for_skills(cell) if box else cell, clock=cell.clock,
                                 journal=journal, blackbox=box)
            try:
                limit = max_time if max_time is not None else max_time_per_wire * len(job.wires) + 120.0
                runner = Runner(tree.root, cell.clock, tick_hz or float(cell.options.get("tick_hz", 1000.0)), cell=cell,
                                pre_tick=[health, watchdog, guard, witness, *check],
                                post_tick=[witness, count, store.watch, fingers, taught, *(post_tick or []),
                                           *([trace] if trace is not None else [])],
                                max_ticks=max_ticks, max_time=limit, ticklog=log_ctx, own_cell=False, setup=False,
                                skip_idle=skip_idle, on_stop=[box.run_stopped] if box is not None else [])
                if box is not None:
                    box.tick = lambda: runner.ticks
                result = runner.run()
                latch.armed = False  # a stop signal from here on is noted: the records are being written
                reason = _close_journal(journal, result.reason, health.tripped or guard.tripped or witness.tripped,
                                        witness.first, where=lambda: stop_where(store, cell))
            finally:
                latch.armed = False
                bar.close()
                if trace is not None:
                    trace.close()
                if log_ctx is not None:
                    log_ctx.close()
            cell_time, peak_truth = cell.clock.now(), (oracle.max_force() if oracle is not None else None)
        results = _results(full_job, cell_file, seed, _entries(store), time.perf_counter() - wall0, cell_time,
                           str(result.status.value), reason)
        if peak_truth is not None:
            results["summary"]["true_peak_force_n"] = peak_truth
            # the pins in the reject bin (truth)
            results["summary"]["rejected_pins"] = len(getattr(oracle.world, "rejected", ()))
        return _save(store, out, results)


def _wire_name(job: Job, journal: Journal) -> str | None:
    """The name of the wire in progress (for the black box), or None."""
    cur = journal.current
    return next((w.name for w in job.wires if cur is not None and w.hole == cur.hole), None)


def _save(store: runstore.RunStore, out: Path, results: dict[str, Any]) -> dict[str, Any]:
    """The run's end in its records, then ``results.json`` (atomically); the results."""
    s = results["summary"]
    store.set_meta(state="ended", outcome=s["outcome"], reason=s["reason"], cell_time_s=s["cell_time_s"])
    store.close()
    runstore.write_json_atomically(out / "results.json", results)
    return results


def _close_journal(journal: Journal, reason: str, tripped: str | None, fault: str | None = None,
                   where: Any = None) -> str:
    """Close the wire left open when the run ended; the run's reason as the job records it.

    A safety handler's trip (a dead device, an unexpected contact) is the open wire's reason;
    a tree that gave up says on what: the run's first device fault (``fault``), else its
    last failure. A wire still open is recorded stopped (``truth["stopped_by"]``: what stopped
    it), with where its pin was as the cell reports it (``where()``, appended to its reason).
    """
    cur = journal.current
    if cur is not None:
        cur.truth["stopped_by"] = tripped or reason
        said = where() if where is not None else ""
        if said:
            cur.truth["stopped_where"] = said
    if tripped is not None:
        journal.note_event("trip", {"reason": tripped})
        if journal.current is not None:
            journal.finish_wire(False, tripped, None)
    if reason.startswith("interrupted") and journal.current is not None:
        journal.finish_wire(False, reason, None)  # the wire in progress was stopped, whatever it met before
    journal.close_open(reason)
    journal.note_event("run_end", {"reason": reason})
    if reason == "failure" and fault is not None:
        return f"failure: {fault}"
    if reason == "failure" and journal.failures:
        return f"failure: {journal.last_failure()}"
    return reason


def _prepare(
    job_path: str | Path, seed: int, out_dir: str | Path | None, resume: str | Path | None
) -> tuple[Job, Job, Plan | None, int, Path]:
    """The job, the part of it to run now, the resume plan, the seed and the run's directory."""
    full_job = job = load_job(job_path)
    plan = resume_plan(job, resume) if resume is not None else None
    if plan is not None:
        job, seed, out_dir = resumed_job(job, plan), plan.seed, resume
    out = Path(out_dir) if out_dir else Path("runs") / f"{job.name}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    return full_job, job, plan, seed, out


def _start_resume(
    plan: Plan, journal: Journal, oracle: Any, job: Job, cell: Any, store: runstore.RunStore, taught: TaughtRecorder
) -> tuple[Job, Any, list[Any], str]:
    """A resumed run: the world put back, the records checked against the cell, the tree told; job, tree, check.

    The simulated world is restored first (a real cell kept it); the cell's clock then runs a
    quarter of a second with nothing moving (its devices report their state). :func:`settle`
    checks the connector against the carried analysis before anything moves (a refusal ends the
    run with nothing moved: :class:`~pinsert.app.carry.ResumeRefused`). The tree is loaded with
    the job's inputs and ``carried_over`` (the reference and hole analysis are on the
    blackboard: no re-teach) and ``held`` (a pin left in the fingers to put away first).
    """
    import py_trees

    from pinsert.bt.loader import load_tree

    if oracle is not None and plan.world is not None:
        oracle.restore_physical(job.connector, plan.world)
    cell.clock.wait_until(cell.clock.now() + 0.25)
    journal.note_event("resume", {"part": plan.part, "done": list(plan.done), "in_progress": plan.in_progress,
                                  "todo": list(plan.todo), "carried": plan.carried})
    settled = settle(plan, cell, find_connector(job.connector))
    plan = settled.plan
    if settled.finished is not None:  # its pin went in before the crash: its record, as the cell showed it
        journal.begin_wire(settled.finished)
        entry = journal.wires[-1]
        entry.truth["resumed"] = ("pushed home at the resume" if plan.pushed_home is not None
                                  else "found in its hole at the resume (detent felt, pin let go)")
        for pin in oracle.inserted() if oracle is not None else []:  # the simulator's truth of that pin
            if pin.hole == settled.finished:
                entry.truth.update(lateral_error_mm=pin.entry_error, seated=pin.seated, depth_mm=pin.depth,
                                   entered_hole=pin.hole)
        journal.finish_wire(True, None, plan.pushed_home)
        job = resumed_job(job, plan)
    inputs = job.tree_inputs()
    if plan.carried:
        inputs["carried_over"] = True
    if settled.held:
        inputs["held"] = settled.held
    tree = load_tree(job.tree, inputs=inputs)
    py_trees.blackboard.Blackboard.set("/occupied", list(plan.done))  # the holes that already hold a wire
    if plan.carried:
        layout = find_connector(job.connector)
        for kind, value in (("reference", reference_from(plan.reference or {})),
                            ("holes", holes_from(plan.holes or {}, layout))):
            py_trees.blackboard.Blackboard.set(KEYS[kind], value)
            taught.seen(kind, value)
        return job, tree, [], settled.held
    check = ResumeCheck(plan)
    journal.on_event.append(check.on_event)
    return job, tree, [check], settled.held


def _handlers(cell: Any) -> tuple[Any, Any, Any]:
    """The safety handlers before each tick: the device-health guard first (it vouches for the force)."""
    from pinsert.hal.health import DeviceHealthGuard
    from pinsert.hal.safety import ContactGuard, ForceWatchdog

    return DeviceHealthGuard(cell), ForceWatchdog(cell), ContactGuard(cell)


def _journal(
    cell: Any, out: Path, wires: int, progress: bool, ticks: dict[str, int]
) -> tuple[Journal, _Progress, Any, runstore.RunStore]:
    """The run's journal and its durable store, the progress display and, on a simulated cell, each wire's truth.

    A wire's end reaches the truth first, then the store (committed), then the display: what
    the display says has ended is on disk.
    """
    oracle = _oracle(cell)
    journal = Journal(cell.clock, out, tick=lambda: ticks["n"])
    bar = _Progress(wires, progress)
    if oracle is not None:
        truth = _WireTruth(oracle)
        journal.on_wire_begin.append(truth.begin)
        journal.on_wire_end.append(truth.end)
    store = runstore.attach(out, journal, cell, oracle, lambda: ticks["n"])
    journal.on_wire_end.append(bar.wire_end)
    return journal, bar, oracle, store


class _WireTruth:
    """Ground truth of each wire from the simulator's oracle (the report's lateral-error column)."""

    def __init__(self, oracle: Any) -> None:
        self.oracle = oracle
        self._inserted = 0

    def begin(self, entry: WireEntry) -> None:
        self._inserted = len(self.oracle.inserted())

    def end(self, entry: WireEntry) -> None:
        pins = self.oracle.inserted()
        if len(pins) > self._inserted:
            entry.truth["lateral_error_mm"] = pins[-1].entry_error
            entry.truth["seated"] = pins[-1].seated
            entry.truth["depth_mm"] = pins[-1].depth
            entry.truth["entered_hole"] = pins[-1].hole  # the hole the pin is truly in (the world's numbering)
        else:
            entry.truth.setdefault("lateral_error_mm", None)  # no pin went in now: no lateral error at insertion
            grasp = self.oracle.world.grasp if getattr(self.oracle, "world", None) is not None else None
            # a wire the run's end stopped with the pin in the fingers partly in a hole (a skipped wire's pin is
            # withdrawn by the tree after its record: not in a hole)
            if "stopped_by" in entry.truth and grasp is not None and grasp.captured_hole is not None:
                entry.truth["entered_hole"] = grasp.captured_hole
                entry.truth["depth_mm"] = grasp.depth
                entry.truth["in_fingers"] = True


def _oracle(cell: Any) -> Any:
    """The simulator's ground truth for the report, when the cell is simulated."""
    try:
        from pinsert.hal.sim.oracle import oracle_for
    except ImportError:
        return None
    try:
        return oracle_for(cell)
    except (PinsertError, ValueError, TypeError, AttributeError):
        return None
