"""kill -9 in the middle of the 13-wire job, then ``--resume``: what the records kept, and the end.

    python -m benchmarks.kill_resume [--runs 5] [--seed 0] [--out DIR] [--no-resume] [--by-wire] [--signal TERM]

Each run starts ``pinsert run full13`` in a subprocess, waits a random time (5-40 s of wall
time, drawn from ``--seed``; with ``--by-wire``, 0-8 s after a random wire, 1-13, began: on a
loaded machine 40 s of wall time may cover only the first wires), sends SIGKILL, and then
reads what is on disk. With ``--signal TERM`` (or ``HUP``, ``INT``) it sends that signal instead:
the run stops itself, recording the wire under way ``stopped``, and the resume meets a wire that is
closed in the records with its pin perhaps in its hole. It
reads what is on disk:

- ``said ended``: the wires the progress lines on stderr reported ended before the kill
  (a wire's end is committed to ``run.db`` before its progress line is written);
- ``db done`` / ``db in progress``: the wires' rows in ``run.db`` (committed transactions only);
- ``pins (world)``: the pins in holes in the last recorded state of the simulated world,
  against the wires recorded inserted;
- ``integrity``: SQLite's ``PRAGMA integrity_check``.

The claim under test: a kill loses at most the wire in progress (``db done >= said ended``,
at most one row ``in_progress``, the world's pins agree with the wires recorded inserted).

Then ``pinsert run full13 --resume DIR`` continues it; the table shows its exit status, the
wires inserted in ``results.json``, the pins in holes by the simulator's truth (the world's
last state), the most times any hole captured a pin (the world's ``in_hole`` records over
both parts: 1 when no hole was entered twice), whether any hole holds two pins, was entered
by two wires' records or captured a pin twice, and whether the records are complete (no wire
left in progress, every hole of the job recorded inserted).
"""

from __future__ import annotations

import argparse
import json
import random
import re
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def _read(db: Path) -> dict[str, Any]:
    with sqlite3.connect(db) as c:
        rows = c.execute("SELECT hole, state, inserted FROM wires ORDER BY seq").fetchall()
        world = c.execute("SELECT state FROM world ORDER BY id DESC LIMIT 1").fetchone()
        ok = c.execute("PRAGMA integrity_check").fetchone()[0]
    pins = sorted(p["hole"] for p in json.loads(world[0])["pins"]) if world else []
    return {
        "done": [h for h, s, _ in rows if s == "done"],
        "in_progress": [h for h, s, _ in rows if s == "in_progress"],
        "inserted": sorted(h for h, s, i in rows if s == "done" and i),
        "pins": pins,
        "integrity": ok,
    }


def _wait_for_wire(proc: subprocess.Popen[bytes], db: Path, wire: int) -> None:
    """Until the ``wire``-th wire's row is in ``db`` (or the run ended)."""
    while proc.poll() is None:
        try:
            with sqlite3.connect(db) as c:
                if c.execute("SELECT count(*) FROM wires").fetchone()[0] >= wire:
                    return
        except sqlite3.Error:
            pass
        time.sleep(0.01)


def kill_once(out: Path, after_s: float, wire: int | None = None,
              sig: signal.Signals = signal.SIGKILL) -> dict[str, Any]:
    """Run full13 into ``out``, SIGKILL it after ``after_s`` s of wall time; what the records kept.

    With ``wire``, the ``after_s`` count from the moment the ``wire``-th wire began (a kill moment
    that a loaded machine does not move).
    """
    cmd = [sys.executable, "-m", "pinsert.app.cli", "run", "full13", "--out", str(out), "--no-log"]
    with (out.parent / f"{out.name}.stderr").open("w+") as err:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=err)
        if wire is not None:
            _wait_for_wire(proc, out / "run.db", wire)
        time.sleep(after_s)
        finished = proc.poll() is not None
        if not finished:
            proc.send_signal(sig)
        proc.wait()
        err.seek(0)
        said = len(re.findall(r"^wire \d+/\d+: hole \d+", err.read(), flags=re.M))
    rec = _read(out / "run.db")
    rec.update(after_s=after_s, wire=wire, said=said, finished=finished, rc=proc.returncode)
    rec["ok"] = (len(rec["done"]) >= said and len(rec["in_progress"]) <= 1 and rec["integrity"] == "ok"
                 and set(rec["inserted"]) <= set(rec["pins"]) and len(rec["pins"]) <= len(rec["inserted"]) + 1)
    return rec


def resume_once(out: Path) -> dict[str, Any]:
    """``pinsert run full13 --resume out``; its exit status, wires in, and the truth of the holes."""
    cmd = [sys.executable, "-m", "pinsert.app.cli", "run", "full13", "--resume", str(out), "--no-log", "-q"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else None
    with sqlite3.connect(out / "run.db") as c:
        world = c.execute("SELECT state FROM world ORDER BY id DESC LIMIT 1").fetchone()
        # the holes the wires' pins went into (truth); a stopped wire's pin partly in its hole is counted by its
        # resumed record (pushed home), not twice
        entered = [json.loads(t).get("entered_hole") for (t,) in c.execute("SELECT truth FROM wires WHERE inserted")]
        # each time a pin was captured by a hole, the world's record of it (truth), over every part of the run
        captures = [json.loads(d).get("in_hole") for (d,) in c.execute("SELECT detail FROM events WHERE kind='world'")]
        open_rows = c.execute("SELECT count(*) FROM wires WHERE state='in_progress'").fetchone()[0]
        recorded_in = {h for (h,) in c.execute("SELECT hole FROM wires WHERE state='done' AND inserted")}
    pins = [p["hole"] for p in json.loads(world[0])["pins"]] if world else []
    entered = [h for h in entered if h is not None]
    captures = [h for h in captures if h is not None]
    holes = {w["hole"] for w in res["wires"]} if res else set()
    return {"rc": proc.returncode, "inserted": res["summary"]["inserted"] if res else None,
            "total": res["summary"]["total"] if res else None, "pins": len(pins),
            "entries": max((captures.count(h) for h in set(captures)), default=0),
            "twice": len(pins) != len(set(pins)) or len(entered) != len(set(entered))
            or len(captures) != len(set(captures)),
            "complete": res is not None and open_rows == 0 and recorded_in == holes,
            "error": proc.stderr.strip().splitlines()[-1] if proc.returncode and proc.stderr.strip() else ""}


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit 1 if a kill lost more than the wire in progress."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-resume", action="store_true", help="only kill and read the records")
    ap.add_argument("--signal", default="KILL", choices=("KILL", "TERM", "HUP", "INT"),
                    help="the signal that stops the run (default KILL; TERM, HUP, INT: the run stops itself)")
    ap.add_argument("--by-wire", action="store_true",
                    help="kill 0-8 s of wall time after a random wire (1-13) began, not 5-40 s after the start")
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    sig = signal.Signals[f"SIG{args.signal}"]
    base = args.out or Path(tempfile.mkdtemp(prefix="kill_resume-"))
    base.mkdir(parents=True, exist_ok=True)
    print(f"{'wire':>4}  {'kill at s':>9}  "
          f"{'said ended':>10}  {'db done':>7}  {'db in progress':>14}  {'inserted':>8}  "
          f"{'pins (world)':>12}  integrity  kept all  | resume: exit  inserted  pins (truth)  entries a hole  "
          f"a hole twice  records complete")
    bad = 0
    for i in range(args.runs):
        if args.by_wire:
            wire = rng.randint(1, 13)
            r = kill_once(base / f"run{i}", round(rng.uniform(0.0, 8.0), 1), wire, sig)
        else:
            r = kill_once(base / f"run{i}", round(rng.uniform(5.0, 40.0), 1), sig=sig)
        bad += not r["ok"]
        note = " (ended before the kill)" if r["finished"] else ""
        line = (f"{r['wire'] or '-'!s:>4}  {r['after_s']:>9.1f}  "
                f"{r['said']:>10}  {len(r['done']):>7}  {r['in_progress'] or '-'!s:>14}  "
                f"{len(r['inserted']):>8}  {len(r['pins']):>12}  {r['integrity']:>9}  {'yes' if r['ok'] else 'NO':>8}")
        if not args.no_resume and not r["finished"]:
            z = resume_once(base / f"run{i}")
            bad += z["rc"] != 0 or z["twice"] or z["inserted"] != z["total"] or not z["complete"]
            line += (f"  | {z['rc']:>12}  {z['inserted']}/{z['total']:<6}  {z['pins']:>12}  {z['entries']:>14}  "
                     f"{'YES' if z['twice'] else 'no':>12}  {'yes' if z['complete'] else 'NO':>16}  {z['error']}")
        print(line + note, flush=True)
    print(f"runs in {base}")
    return 1 if bad else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
