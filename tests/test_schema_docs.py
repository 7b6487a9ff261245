"""docs/formats.md is generated from the declarations: it fails here when it drifts."""

from __future__ import annotations

from pathlib import Path

from pinsert.app.formats import FORMATS, formats_markdown

DOC = Path(__file__).resolve().parent.parent / "docs" / "formats.md"


def test_the_committed_formats_page_is_what_the_schema_writes():
    assert DOC.read_text(encoding="utf-8") == formats_markdown(), (
        "docs/formats.md differs from the declarations: regenerate it with `python -m pinsert.app.formats`"
    )


def test_every_format_and_the_safety_section_are_on_the_page():
    text = formats_markdown()
    for schema in FORMATS:
        assert f"## {schema.name}\n" in text
    for key in ("safety.force_limit_n", "safety.sensor_range_n", "safety.hardware_rating_n", "tick_hz",
                "faults[] (kind: pin_slip)", "holes[]", "wires[].hole", "pin_types.NAME.protrusion"):
        assert f"`{key}`" in text
