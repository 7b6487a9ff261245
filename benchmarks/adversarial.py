"""The adversarial-configuration suite (issue 17, section 3): a table of what a wrong world does.

    python -m benchmarks.adversarial [--seed N] [--only NAME,...] [--json]

Each case runs the demo job (three wires into ``circular13``; ``mirrored_rect`` the rect2x6 job) with
one thing wrong: the job's pin length range, the connector in the fixture (mirrored, another type,
another pitch, 5 mm from where the cell expects it, none at all), the pin (tip off the axis
the beams measured: a bent pin; a pin that slips in the grasp during the descent). For each it
prints the wires inserted, the wires in a wrong hole, the true peak force (the simulator's
truth) against the cell's 10 N limit, the exit status ``pinsert run`` would give, and the
recorded reason. A run refused when the job loads is exit status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "configs" / "jobs" / "demo.yaml"
LIMIT_N = 10.0


@dataclass(frozen=True)
class Case:
    """One wrong configuration: sim faults from the start, and faults injected when a skill starts."""

    name: str
    what: str
    faults: tuple[dict[str, Any], ...] = ()
    inject: tuple[tuple[str, dict[str, Any]], ...] = ()
    protrusion: tuple[float, float] | None = None
    bypass_load_check: bool = False
    job: str = "demo"


CASES = (
    Case("length_load", "job says pins protrude 2-5 mm (feeder: 10-40)", protrusion=(2.0, 5.0)),
    Case("length_run", "the same, load check bypassed (the runtime defence alone)", protrusion=(2.0, 5.0),
         bypass_load_check=True),
    Case("mirrored", "the connector in the fixture is the layout mirrored (u -> -u)",
         faults=({"kind": "connector_swap", "connector": "mirror"},)),
    Case("mirrored_rect", "the rect2x6 connector in the fixture mirrored (its key slot on the other side)",
         faults=({"kind": "connector_swap", "connector": "mirror"},), job="rect2x6"),
    Case("other_type", "a circular7 in the fixture, the job names circular13",
         faults=({"kind": "connector_swap", "connector": "circular7"},)),
    Case("wrong_pitch", "the connector's pitch is 10 % larger than the layout's",
         faults=({"kind": "connector_swap", "pitch_scale": 1.1},)),
    Case("offset_5mm", "the connector 5 mm (xw) from where the cell expects it",
         faults=({"kind": "fixture_offset", "dx": 5.0},)),
    Case("no_connector", "no connector in the fixture", faults=({"kind": "connector_missing"},)),
    Case("bent_pin", "every pin bent: its tip 0.5 mm off its body's axis, along zw once vertical (unseen across "
         "the image)", faults=({"kind": "bent_pin", "bend": 0.5},)),
    Case("slip_descent", "the pin slips 2 mm further out of the grasp during the descent (each wire)",
         inject=(("advance_to_strip", {"kind": "pin_slip", "protrusion": 2.0}),)),
)


def _job_file(tmp: Path, case: Case) -> Path:
    text = (DEMO.parent / f"{case.job}.yaml").read_text()
    if case.protrusion is not None:
        lo, hi = case.protrusion
        text = text.replace("protrusion_mm: [10, 40]", f"protrusion_mm: [{lo:g}, {hi:g}]")
    p = tmp / f"{case.name}.yaml"
    p.write_text(text)
    return p


def _injector(case: Case) -> Callable[[Any], None]:
    """A post-tick handler: each time a named skill starts running, inject its fault once."""
    from pinsert.hal.safety import ContactGuard
    from pinsert.hal.sim.oracle import oracle_for

    was_running: set[int] = set()

    def handler(runner: Any) -> None:
        running = ContactGuard.running_skills(runner)
        now = {id(n) for n in running}
        for node in running:
            for skill, fault in case.inject:
                if node.name == skill and id(node) not in was_running:
                    oracle_for(runner.cell).inject(dict(fault))
        was_running.clear()
        was_running.update(now)

    return handler


def run_case(case: Case, seed: int) -> dict[str, Any]:
    """Run one case; its row of the table."""
    from pinsert.app import jobs
    from pinsert.base.errors import ConfigError

    row: dict[str, Any] = {"case": case.name, "what": case.what}
    with tempfile.TemporaryDirectory() as tmp:
        job = _job_file(Path(tmp), case)
        saved = jobs.check_job_against_cell
        if case.bypass_load_check:
            jobs.check_job_against_cell = lambda *_: None  # type: ignore[assignment]
        try:
            res = jobs.run_job(job, None, seed, Path(tmp) / "out", progress=False, ticklog=False,
                               overrides={"sim": {"faults": list(case.faults)}},
                               post_tick=[_injector(case)] if case.inject else None)
        except ConfigError as exc:
            row.update(inserted=0, total=len(jobs.load_job(DEMO).wires), wrong_hole=0, true_peak_n=0.0, rejected=0,
                       exit=2, reason=f"refused: {exc}")
            return row
        finally:
            jobs.check_job_against_cell = saved
    s = res["summary"]
    failed = [w["reason"] for w in res["wires"] if not w["inserted"] and w["reason"]]
    row.update(inserted=s["inserted"], total=s["total"], wrong_hole=s["wrong_hole"],
               true_peak_n=float(s.get("true_peak_force_n", 0.0)), rejected=int(s.get("rejected_pins", 0)),
               exit=0 if s["inserted"] == s["total"] else 1,
               reason=failed[0] if failed else s["reason"],
               entered=[(w["hole"], w["entered_hole"]) for w in res["wires"]])
    return row


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a fixed-width table."""
    lines = [f"{'case':<13} {'in':>4} {'wrong':>5} {'peak N':>7} {'<=10N':>5} {'exit':>4}  reason"]
    for r in rows:
        ok = "yes" if r["true_peak_n"] <= LIMIT_N else "NO"
        lines.append(f"{r['case']:<13} {r['inserted']:>2}/{r['total']:<1} {r['wrong_hole']:>5} "
                     f"{r['true_peak_n']:>7.2f} {ok:>5} {r['exit']:>4}  {r['reason']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the cases and print the table (or JSON)."""
    ap = argparse.ArgumentParser(prog="python -m benchmarks.adversarial", description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the simulated cell (default 0)")
    ap.add_argument("--only", default="", help="comma-separated case names (default: all)")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.CRITICAL)
    names = [n for n in args.only.split(",") if n]
    unknown = set(names) - {c.name for c in CASES}
    if unknown:
        ap.error(f"unknown case(s) {', '.join(sorted(unknown))}; known: {', '.join(c.name for c in CASES)}")
    rows = [run_case(c, args.seed) for c in CASES if not names or c.name in names]
    print(json.dumps(rows, indent=1) if args.json else table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
