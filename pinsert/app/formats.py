"""The reference of pinsert's file formats, ``docs/formats.md``, written from their declarations.

Each format is declared once (:mod:`pinsert.base.schema`) beside the code that reads it; this
module gathers them, in the order a reader meets them, and writes the page.
``tests/test_schema_docs.py`` fails when the committed page differs from what this writes, so
the docs cannot drift from the code. Regenerate with ``python -m pinsert.app.formats``.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from pinsert.app.jobs import JOB
from pinsert.base.schema import Schema
from pinsert.base.schema_docs import markdown
from pinsert.hal.cellconfig import CELL
from pinsert.hal.drivers.canforce import CANFORCE_DEVICE
from pinsert.hal.drivers.cvcamera import CV_DEVICE
from pinsert.hal.drivers.grbl_options import GRBL, GRBL_DEVICE
from pinsert.hal.emulators.force_emulator import FORCE_EMULATOR
from pinsert.hal.emulators.grbl_link import GRBL_EMULATORS
from pinsert.hal.sim.params import SIM
from pinsert.perception.connector import CONNECTOR

log = logging.getLogger(__name__)

INTRO = """\
Generated from the declarations in the code by `python -m pinsert.app.formats`; do not edit.

Every file is YAML, read safely (nothing in a file can run code) with duplicate keys refused.
Every mistake is reported as `FILE:LINE:COL: message`: an unknown key (with the closest known
one), a value of the wrong type, a missing key, a value outside its bounds. Every number must
be finite (`.nan`, `.inf` are refused) unless its row says otherwise. Units: mm, degrees,
seconds of the cell's clock, newtons. A row `a.b` is key `b` inside mapping `a`; `a[]` is an
item of list `a`; `NAME` is a name of your choosing.

The cell's safety parameters live in its `safety:` section, whose bounds no file can go past:
the force limit may not exceed the sensors' range, the hardware's rating, or 100 N. The old
spelling `options: {force_limit_n: ...}` is refused with a message naming the new one.

The simulated cell's faults (`backends.sim.faults`, or injected at run time with
`Oracle.inject`) are listed with its section: a fault's `kind` picks its parameters; it
starts at `start` (s of cell time) or, for grasp faults, when the true force first reaches
`on_force`. For example `faults: [{kind: dropped_frames, start: 2.0, duration: 0.5}]`."""

FORMATS: tuple[Schema, ...] = (
    CELL, SIM, GRBL, GRBL_EMULATORS, FORCE_EMULATOR, GRBL_DEVICE, CANFORCE_DEVICE, CV_DEVICE, CONNECTOR, JOB,
)
"""Every file format, in the order of the page."""


def formats_markdown() -> str:
    """The text of ``docs/formats.md``."""
    return markdown(FORMATS, title="File formats", intro=INTRO)


def write(path: str | Path) -> Path:
    """Write the page to ``path``; return it."""
    p = Path(path)
    p.write_text(formats_markdown(), encoding="utf-8")
    log.info("wrote %s", p)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m pinsert.app.formats [FILE]``: write the page (default: docs/formats.md of this checkout)."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m pinsert.app.formats", description=main.__doc__)
    parser.add_argument("out", nargs="?", default=str(Path(__file__).resolve().parents[2] / "docs" / "formats.md"),
                        help="where to write the page (default: docs/formats.md)")
    args = parser.parse_args(argv)
    write(args.out)
    return 0


if __name__ == "__main__":  # pragma: no cover - the regeneration command
    sys.exit(main())
