"""Resuming a stopped job from its records (``pinsert run JOB --resume RUN_DIR``).

:func:`plan` reads the run's ``run.db``: the wires recorded inserted are not inserted again;
the wire that was in progress when the run stopped (a row ``in_progress``: a crash, ``kill
-9``) is closed as such and done again, unless the cell shows otherwise. On a simulated cell
the world is put back as it was last recorded (the connector clamped where it was, the pins
in their holes): a real cell keeps them across a restart.

Before the first wire, :class:`ResumeCheck` compares the records with what the cell sees: the
back-lit image of the first hole search (``locate_holes``) shows every open hole and hides an
occupied one. A hole recorded inserted that is seen open, or a hole still to do that is
hidden (the wire in progress may have gone in), stops the job with a clear message before a
production pin is taken: no hole is ever entered twice.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

from pinsert.app.runstore import DB_NAME, RunStore
from pinsert.base.errors import ConfigError

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What a resumed job does.

    Attributes:
        done: The holes recorded inserted (left alone).
        in_progress: The hole whose wire was in progress when the run stopped (None: none).
        todo: The holes still to insert, in the job's order.
        world: The simulated world's last recorded physical state (None: none, or a real cell).
        seed: The stopped run's seed.
        part: This resumption's number (1 for the first).
    """

    done: tuple[int, ...]
    in_progress: int | None
    todo: tuple[int, ...]
    world: dict[str, Any] | None
    seed: int
    part: int


def plan(job: Any, run_dir: str | Path) -> Plan:
    """Read the records of ``run_dir`` for ``job``; close a wire left in progress.

    Raises:
        ConfigError: no records there, they are of another job, or every wire is in.
    """
    path = Path(run_dir) / DB_NAME
    if not path.is_file():
        raise ConfigError(f"--resume {run_dir}: no run records there ({DB_NAME})")
    store = RunStore(run_dir)
    try:
        meta = store.meta()
        if meta.get("job") != job.name:
            raise ConfigError(f"--resume {run_dir}: its records are of job '{meta.get('job')}', not '{job.name}'")
        wires = store.wires()
        done = tuple(w["hole"] for w in wires if w["state"] == "done" and w["inserted"])
        open_rows = [w for w in wires if w["state"] == "in_progress"]
        in_progress = open_rows[-1]["hole"] if open_rows else None
        store.db.execute("UPDATE wires SET state='done', inserted=0, reason=? WHERE state='in_progress'",
                         ("run stopped while this wire was in progress (resumed)",))
        todo = tuple(w.hole for w in job.wires if w.hole not in done)
        if not todo:
            raise ConfigError(f"--resume {run_dir}: every wire of job '{job.name}' is recorded inserted")
        part = int(meta.get("resumed", 0)) + 1
        store.set_meta(resumed=part, state="resuming")
        return Plan(done, in_progress, todo, store.last_world(), int(meta.get("seed", 0)), part)
    finally:
        store.close()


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
