"""Resuming a stopped job from its records (``pinsert run JOB --resume RUN_DIR``).

:func:`plan` reads the run's ``run.db``: the wires recorded inserted are not inserted again;
the wire in question -- the last one begun, unless it went in: left ``in_progress`` by a crash
(``kill -9``), or closed by the run's stop (a time limit, a signal, a trip, a device fault) or a
skip -- is decided from what the cell shows and what it recorded, and done again unless the cell
shows it in. What the fingers hold comes from the records' last ``fingers`` event and the
gripper's own state (:func:`held_pin`), never from the simulator. The resume runs on the cell
config the run recorded (:func:`resumed_cell`). On a simulated cell
the world is put back as it was last recorded (the connector clamped where it was, the pins
in their holes): a real cell keeps them across a restart.

When the stopped run had taught its reference and analysed the holes (``run.db``, table
``taught``: :mod:`pinsert.app.carry`), the resumed job carries them over instead of teaching
again -- the LED touch needs the back rim in view, and wires already in hide it -- but first
:func:`settle` looks, before anything moves: the back-lit picture must show the registration
mark and every hole still to do where the saved analysis puts them, and hide every hole
recorded inserted; the wire that was in progress is decided from what the cell sees and what
it recorded (its detent felt, the fingers closed or open, its hole hidden or open); anything
else stops the job with ``resume refused: ...`` and nothing moves. The tree is told through its
inputs (``carried_over``, ``held``): ``trees/harness.yaml`` then skips the teach and puts a pin
left in the fingers into the reject bin (``reject_pin``) before the first wire.

Without a carried analysis (the run stopped before its teach ended), the tree teaches again and
:class:`ResumeCheck` compares the records with the first hole search (``locate_holes``): a hole
recorded inserted that is seen open, or a hole still to do that is hidden, stops the job before
a production pin is taken. No hole is ever entered twice.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import sqlite3
from pathlib import Path
from typing import Any

from pinsert.app.runstore import DB_NAME, RunStore
from pinsert.base.errors import ConfigError, PinsertError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a resumed job does.

    Attributes:
        done: The holes recorded inserted (left alone).
        in_progress: The hole of the wire in question (None: none): the last wire begun, if it did not go in --
            left in progress by a crash, stopped by the run's end, or skipped.
        todo: The holes still to insert, in the job's order.
        world: The simulated world's last recorded physical state (None: none, or a real cell).
        seed: The stopped run's seed.
        part: This resumption's number (1 for the first).
        reference: The taught reference as recorded (:func:`pinsert.app.carry.reference_record`), or None.
        holes: The hole analysis as recorded (:func:`pinsert.app.carry.holes_record`), or None.
        detent_felt: The wire in progress had felt its detent (a ``peak`` event) when the run stopped.
    """

    done: tuple[int, ...]
    in_progress: int | None
    todo: tuple[int, ...]
    world: dict[str, Any] | None
    seed: int
    part: int
    reference: dict[str, Any] | None = None
    holes: dict[str, Any] | None = None
    detent_felt: bool = False
    aligned: bool = False
    """The wire in progress had been aligned over its hole (its last phase): its insertion had begun."""
    pushed_home: float | None = None
    """The peak force (N) of the wire in progress when :func:`settle` pushed its pin home (None: it did not)."""
    aligned_robot: tuple[float, float, float] | None = None
    """The robot's position (as the cell reported it) when the wire in question was aligned over its hole."""
    fingers: dict[str, Any] | None = None
    """The last ``fingers`` record (:class:`pinsert.app.carry.FingerRecorder`): closed, and which pin (None: none)."""
    skipped: bool = False
    """The wire in question was closed (skipped, or stopped by the run's end), not left in progress by a crash."""
    cell: str | None = None
    """The cell config file the stopped run ran on (None: not recorded)."""
    cell_digest: str | None = None
    """The SHA-256 of that file's bytes when the run began (None: not recorded, older records)."""

    @property
    def carried(self) -> bool:
        """Whether the reference and the hole analysis are carried over (no re-teach)."""
        return self.reference is not None and self.holes is not None


def plan(job: Any, run_dir: str | Path) -> Plan:
    """Read the records of ``run_dir`` for ``job``; close a wire left in progress.

    Raises:
        ConfigError: no records there, they are of another job, or every wire is in.
    """
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        raise ConfigError(f"--resume {run_dir}: no run records there ({DB_NAME})")
    if path.stat().st_size == 0:  # killed before its first record: there is nothing to continue
        raise ConfigError(f"{path}: the run recorded nothing to resume (an empty file: it was stopped before its "
                          f"first record); run the job again without --resume")
    try:
        return _plan(job, run_dir, path)
    except sqlite3.DatabaseError as exc:  # garbage, a file cut short: not a run's records
        raise ConfigError(f"{path}: not a readable run record ({exc}); it cannot be resumed") from None


def _plan(job: Any, run_dir: str | Path, path: Path) -> Plan:
    """:func:`plan` on a file that is there (sqlite3 errors are the caller's)."""
    store = RunStore(run_dir)
    try:
        meta = store.meta()
        if meta.get("job") is None:
            raise ConfigError(f"{path}: the run recorded nothing to resume (no job in its records: it was stopped "
                              f"before it began); run the job again without --resume")
        if meta.get("job") != job.name:
            raise ConfigError(f"--resume {run_dir}: its records are of job '{meta.get('job')}', not '{job.name}'")
        wires = store.wires()
        done = tuple(w["hole"] for w in wires if w["state"] == "done" and w["inserted"])
        # the wire in question: the last one begun, unless it went in -- left in progress by a crash, or
        # closed by the run's stop (a time limit, a signal, a trip), or skipped with its pin still in the fingers
        last = wires[-1] if wires and not (wires[-1]["state"] == "done" and wires[-1]["inserted"]) else None
        in_progress = last["hole"] if last is not None else None
        seq = last["seq"] if last is not None else -1
        detent = last is not None and store.db.execute(
            "SELECT count(*) FROM events WHERE kind='peak' AND wire=?", (seq,)).fetchone()[0] > 0
        phases = [(json.loads(d).get("phase"), json.loads(c)) for d, c in store.db.execute(
            "SELECT detail, cell FROM events WHERE kind='phase' AND wire=? ORDER BY id", (seq,))]
        aligned_robot = None
        if phases and phases[-1][0] == "aligned":
            robot = phases[-1][1].get("robot")
            if isinstance(robot, list) and len(robot) == 3 and all(isinstance(v, int | float) for v in robot):
                aligned_robot = (float(robot[0]), float(robot[1]), float(robot[2]))
        fingers = store.db.execute("SELECT detail FROM events WHERE kind='fingers' ORDER BY id DESC LIMIT 1").fetchone()
        fingers_record = json.loads(fingers[0]) if fingers else None
        store.db.execute("UPDATE wires SET state='done', inserted=0, reason=? WHERE state='in_progress'",
                         ("run stopped while this wire was in progress (resumed)",))
        todo = tuple(w.hole for w in job.wires if w.hole not in done)
        if not todo:
            raise ConfigError(f"--resume {run_dir}: every wire of job '{job.name}' is recorded inserted")
        part = int(meta.get("resumed", 0)) + 1
        store.set_meta(resumed=part, state="resuming")
        return Plan(done, in_progress, todo, store.last_world(), int(meta.get("seed", 0)), part,
                    store.last_taught("reference"), store.last_taught("holes"), detent,
                    aligned=bool(phases) and phases[-1][0] == "aligned", cell=meta.get("cell"),
                    cell_digest=meta.get("cell_digest"), aligned_robot=aligned_robot, fingers=fingers_record,
                    skipped=last is not None and last["state"] == "done")
    finally:
        store.close()


@dataclasses.dataclass(frozen=True)
class Settled:
    """What :func:`settle` found: the plan as the cell confirmed it, and what the tree is told.

    Attributes:
        plan: The plan, with the wire in progress moved to ``done`` when the cell showed it in.
        held: The pin left in the fingers that the tree puts away first (``""``, ``production``, ``led``).
        finished: The hole of the wire in progress found in (its detent felt, the pin let go), or None.
    """

    plan: Plan
    held: str
    finished: int | None


def settle(p: Plan, cell: Any, layout: Any) -> Settled:
    """Check the records against what the cell sees, before anything moves; decide the wire in progress.

    Only the back light is switched and the fingers' state read. With the carried analysis:
    the mark and every hole still to do where it puts them, every hole recorded inserted hidden.
    The wire in progress (its hole, by the records):

    - a production pin in the fingers (:func:`held_pin`) and the robot where it was when the
      wire was recorded aligned over its hole, or lower (:func:`over_its_hole`: its insertion had
      begun; the pin may be a fraction of a millimetre in, too little to hide the hole's light):
      withdrawing it could enter the hole twice, so it is pushed home (:func:`push_home`: slowly
      down until the detent is felt, then let go; with the detent already recorded felt, only
      let go) and the wire recorded inserted;
    - a production pin in the fingers elsewhere: with its hole open, the pin is put into the
      cell's reject by the tree (a pin that was handled through a crash is not inserted), and the
      wire is done again; with its hole hidden, the job stops (what is in it is not known);
    - its hole hidden, the fingers open and its detent recorded felt: the pin went in and was let
      go before the crash; the wire is recorded inserted;
    - its hole seen open, the fingers open: nothing went in; the wire is done again;
    - its hole hidden, the fingers open and no detent recorded: the job stops (a pin may be in it
      short of its detent: pushing on blind is a guess).

    Raises:
        ResumeRefused: the cell and the records disagree (the message says how).
    """
    from pinsert.app.carry import ResumeRefused, backlit_difference, check_connector, holes_from
    from pinsert.hal.interfaces import GripperState

    closed = cell.gripper.state() is not GripperState.OPEN
    if not p.carried:
        return Settled(p, held_pin(p, closed), None)
    holes = holes_from(p.holes or {}, layout)
    image = backlit_difference(cell)
    todo = set(p.todo) - ({p.in_progress} if p.in_progress is not None else set())
    problems = check_connector(image, holes, set(p.done), todo)
    if problems:
        raise ResumeRefused("resume refused: the connector is not as the records have it: " + "; ".join(problems)
                            + " (nothing moved)")
    held = held_pin(p, closed)
    finished = None
    if p.in_progress is not None:
        hole = p.in_progress
        hidden = bool(check_connector(image, holes, set(), {hole}))
        over = over_its_hole(p, cell)
        if held == "production" and over:
            # the pin is in its hole, or entering it: pushed home, never withdrawn (that would enter it twice)
            held = ""
            peak = push_home(cell, hole, descend=not p.detent_felt)
            finished = hole
            p = dataclasses.replace(p, done=(*p.done, hole),
                                    todo=tuple(h for h in p.todo if h != hole), pushed_home=peak)
        elif held == "production" and hidden:
            raise ResumeRefused(
                f"resume refused: hole {hole} (the wire in question) is hidden, but the production pin in the "
                f"fingers is not where it was aligned over that hole: what is in the hole is not known; check it "
                f"by hand (nothing moved)")
        elif hidden and not p.detent_felt:
            raise ResumeRefused(
                f"resume refused: hole {hole} (the wire in progress) is hidden but no detent was recorded "
                f"for it: a pin may be in it short of its detent; check it by hand (nothing moved)")
        elif hidden:
            finished = hole
            p = dataclasses.replace(p, done=(*p.done, hole),
                                    todo=tuple(h for h in p.todo if h != hole))
    log.info("resume: the cell agrees with the records (%d in, %d to do%s)", len(p.done), len(p.todo),
             f", a {held} pin in the fingers to put away" if held else "")
    return Settled(p, held, finished)


def held_pin(p: Plan, closed: bool) -> str:
    """The pin in the fingers (``""``, ``led``, ``production``): the gripper's own state, and the records' last word.

    The records' last ``fingers`` event names the pin the fingers closed on (recorded as they
    began to close); the gripper says whether they are closed now. Records older than the
    ``fingers`` events: a production pin when a wire is in question, else the LED pin.

    Raises:
        ResumeRefused: the fingers are closed, but the records last saw them open.
    """
    from pinsert.app.carry import ResumeRefused

    f = p.fingers
    if not closed:
        if f is not None and f.get("pin"):
            log.warning("resume: the fingers are open; the records last saw them on the %s pin", f.get("pin"))
        return ""
    if f is None:
        return "production" if p.in_progress is not None else "led"
    if f.get("pin") in ("led", "production"):
        return str(f["pin"])
    raise ResumeRefused("resume refused: the fingers are closed, but the records last saw them "
                        + ("open" if not f.get("closed") else "closed on an unknown pin")
                        + ": what they hold is not known; take it out by hand (nothing moved)")


def over_its_hole(p: Plan, cell: Any, bound_mm: float = 0.5) -> bool:
    """The robot is where it was when the wire in question was aligned over its hole, or below (the cell's own state).

    The pin's insertion had begun and it has not been lifted out since: the robot within
    ``bound_mm`` of that position across, and no higher. Records without the robot's position
    at the ``aligned`` phase: whether that phase was the wire's last.
    """
    if p.aligned_robot is None:
        return p.aligned
    x, y, z = p.aligned_robot
    here = cell.robot.position()
    return abs(here.x - x) <= bound_mm and abs(here.z - z) <= bound_mm and here.y <= y + bound_mm


def push_home(cell: Any, hole: int, *, descend: bool = True, speed: float = 2.0, max_depth_mm: float = 16.0,
              detent_min_n: float = 1.5, drop_fraction: float = 0.3, stop_force_n: float = 7.0) -> float:
    """Push a pin left in its hole (still in the fingers) down to its detent, let go, lift; the peak force, N.

    The robot goes down slowly (``speed``); the fingertip forces are watched every 2 ms: the
    detent is a peak of at least ``detent_min_n`` followed by a drop of ``drop_fraction``; at
    ``stop_force_n`` (below the cell's force limit) or ``max_depth_mm`` without a detent the robot
    stops and the job stops (the pin is left where it is, in the fingers).

    Raises:
        ResumeRefused: no detent (the message says what the forces did).
    """
    from pinsert.app.carry import ResumeRefused
    from pinsert.hal.interfaces import GripperState, MotionState

    clock, axis = cell.clock, cell.robot.y

    def wait(done: Any, timeout_s: float) -> bool:
        end = clock.now() + timeout_s
        while not done():
            if clock.now() > end:
                return False
            clock.wait_until(clock.now() + 0.002)
        return True

    from pinsert.hal.safety import ForceWatchdog

    stop_force_n = min(stop_force_n, 0.9 * ForceWatchdog(cell).trip)  # never past the cell's own force limit
    y0 = axis.position()
    peak, outcome = 0.0, "" if descend else "detent"
    try:
        for f in cell.forces:
            f.tare()
        if descend:
            axis.move_to(y0 - max_depth_mm, speed)
        end = clock.now() + max_depth_mm / speed + 2.0
        while descend and clock.now() < end:
            clock.wait_until(clock.now() + 0.002)
            force = float(sum(f.latest().force for f in cell.forces))
            peak = max(peak, force)
            if force >= stop_force_n:
                outcome = f"the force reached {force:.2f} N before a detent (stop at {stop_force_n:.2f} N)"
                break
            if peak >= detent_min_n and force <= (1.0 - drop_fraction) * peak:
                outcome = "detent"
                break
            if clock.now() > end - 2.0 and axis.state() is MotionState.IDLE:
                outcome = f"no detent within {max_depth_mm:g} mm (peak {peak:.2f} N)"
                break
    except PinsertError as exc:  # a dead gauge, a lost port: stop the push, say so
        outcome = f"a device failed: {exc}"
    except KeyboardInterrupt:  # Ctrl-C, SIGTERM: the push stops before the run does
        axis.stop()
        raise
    axis.stop()
    wait(lambda: axis.state() is MotionState.IDLE, 2.0)
    if outcome != "detent":
        raise ResumeRefused(f"resume refused: the pin left in hole {hole} was pushed on {y0 - axis.position():.2f} mm: "
                            f"{outcome or 'timed out'}; it is left there, in the fingers: check it by hand")
    cell.gripper.open()
    if not wait(lambda: cell.gripper.state() is GripperState.OPEN, 2.0):
        raise ResumeRefused(f"resume refused: the fingers did not open on the pin pushed home in hole {hole}")
    axis.move_to(cell.stations.poses().safe_height)
    wait(lambda: axis.state() is MotionState.IDLE, 10.0)
    log.info("resume: the pin left in hole %d pushed home (detent at %.2f N, %.2f mm on)", hole, peak,
             y0 - axis.position())
    return peak


def resumed_job(job: Any, p: Plan) -> Any:
    """The job with only the wires still to do."""
    return dataclasses.replace(job, wires=tuple(w for w in job.wires if w.hole in p.todo))


class ResumeCheck:
    """Records against the cell's eyes at the first hole search of a resumed run.

    Fed by the journal's events (``phase`` with the holes seen open); a pre-tick handler that
    stops the run on a disagreement.

    Args:
        p: The resume plan.
    """

    def __init__(self, p: Plan) -> None:
        self.plan = p
        self.checked = False
        self.problem: str | None = None

    def on_event(self, kind: str, detail: dict[str, Any]) -> None:
        """At the first ``locate_holes`` picture: compare the holes seen open with the records."""
        if self.checked or kind != "phase" or detail.get("phase") != "locate_holes" or "open" not in detail:
            return
        self.checked = True
        seen_open = set(detail["open"])
        wrong = sorted(h for h in self.plan.done if h in seen_open)
        if wrong:
            self.problem = (f"resume refused: the records say holes {wrong} hold a wire, but the back-lit image "
                            f"shows them open; check the connector (nothing was inserted)")
            return
        hidden = sorted(h for h in self.plan.todo if h not in seen_open)
        if hidden:
            which = ("the wire in progress when the run stopped" if hidden == [self.plan.in_progress]
                     else "not recorded inserted")
            self.problem = (f"resume refused: holes {hidden} ({which}) are hidden in the back-lit image: a pin may "
                            f"be in them; check them (nothing was inserted)")
        else:
            log.info("resume: the cell agrees with the records (%d in, %d open)", len(self.plan.done),
                     len(self.plan.todo))

    def __call__(self, runner: Any) -> None:
        """Stop the run before the next tick when the records and the cell disagree."""
        if self.problem is not None:
            runner.request_stop(self.problem)


def file_digest(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, hex (what a run records of its cell config)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def resumed_cell(p: Plan, run_dir: str | Path, given: Path | None) -> Path:
    """The cell config a resumed run runs on: the one the stopped run recorded, byte for byte.

    The carried reference and hole analysis were measured through that config's camera and
    devices, and the records' physical state is of that cell: another config would make them
    wrong with nothing to notice it. So a ``--cell`` given with ``--resume`` must be the same
    file by content (its SHA-256; a copy elsewhere is fine), and the recorded file must not have
    changed since the run began.

    Args:
        p: The resume plan.
        run_dir: The run's directory (for the messages).
        given: The ``--cell`` file (None: not given).

    Raises:
        ConfigError: the recorded file is gone or changed, or ``given`` is another config.
    """
    if p.cell is None:  # records older than the cell's recording: only what the user gives
        if given is None:
            raise ConfigError(f"--resume {run_dir}: its records do not say which cell it ran on; give --cell CELL")
        return given
    recorded = Path(p.cell)
    if given is not None:
        if p.cell_digest is None:
            if given.resolve() != recorded.resolve():
                raise ConfigError(f"--resume {run_dir}: the run ran on cell {recorded}, not {given}; leave out --cell")
            return given
        if file_digest(given) != p.cell_digest:
            raise ConfigError(f"--resume {run_dir}: --cell {given} is not the cell config the run ran on ({recorded}, "
                              f"sha256 {p.cell_digest[:12]}...): a resume continues on the same cell; leave out --cell")
        return given
    if not recorded.is_file():
        raise ConfigError(f"--resume {run_dir}: the cell config the run ran on, {recorded}, is gone; give a copy of it "
                          f"with --cell")
    if p.cell_digest is not None and file_digest(recorded) != p.cell_digest:
        raise ConfigError(f"--resume {run_dir}: the cell config the run ran on, {recorded}, has changed since it began "
                          f"(sha256 {p.cell_digest[:12]}... then, {file_digest(recorded)[:12]}... now): a resume "
                          f"continues on the same cell; give the original with --cell")
    return recorded


def stop_where(store: RunStore, cell: Any, bound_mm: float = 0.5) -> str:
    """Where the wire under way stood when the run stopped, as the cell reports it (no simulator truth).

    Its hole, the fingers open or closed, its last phase and, after ``aligned``, how far the
    robot has gone down since it was aligned over its hole (its insertion had begun); ``""``
    with no wire under way.
    """
    from pinsert.hal.interfaces import GripperState

    seq = store.seq
    if seq is None:
        return ""
    try:
        row = store.db.execute("SELECT hole FROM wires WHERE seq=?", (seq,)).fetchone()
        last = store.db.execute("SELECT detail, cell FROM events WHERE kind='phase' AND wire=? ORDER BY id DESC "
                                "LIMIT 1", (seq,)).fetchone()
        closed = cell.gripper.state() is not GripperState.OPEN
        here = cell.robot.position()
    except Exception as exc:  # a record must never stop the run's end: say what is missing
        return f"where its pin was is not known ({exc})"
    hole = row[0] if row else "?"
    parts = [f"the fingers {'closed' if closed else 'open'}"]
    phase = json.loads(last[0]).get("phase") if last else None
    robot = json.loads(last[1]).get("robot") if last else None
    if phase == "aligned" and isinstance(robot, list) and len(robot) == 3:
        down = float(robot[1]) - here.y
        across = max(abs(here.x - float(robot[0])), abs(here.z - float(robot[2])))
        if across <= bound_mm and down >= -bound_mm:
            parts.append(f"aligned over hole {hole} and {max(down, 0.0):.2f} mm down since: its insertion had begun")
        else:
            parts.append(f"aligned over hole {hole}, then moved away ({across:.2f} mm across, {-down:.2f} mm up)")
    elif phase is not None:
        parts.append(f"its last phase {phase}")
    else:
        parts.append("before its first phase")
    try:
        parts.append(f"the fingertips reading {float(sum(f.latest().force for f in cell.forces)):.2f} N")
    except Exception as exc:  # a dead gauge (perhaps what stopped the run)
        parts.append(f"the fingertip force not readable ({exc})")
    return "at the stop: " + ", ".join(parts) + " (the cell's own state)"
