"""The reference pages of declared formats: ``docs/formats.md`` is written from the schemas."""

from __future__ import annotations

from collections.abc import Iterable

from pinsert.base.schema import Schema


def format_markdown(schema: Schema, level: int = 2) -> str:
    """One format's reference section: its paragraph, example and table of keys."""
    lines = [f"{'#' * level} {schema.name}", ""]
    if schema.doc:
        lines += [schema.doc, ""]
    if schema.example:
        lines += ["```yaml", schema.example.rstrip(), "```", ""]
    lines += ["| key | type | default | unit | allowed | meaning |", "|---|---|---|---|---|---|"]
    for r in schema.section.rows(""):
        cells = (f"`{r.path}`", r.type, r.default, r.unit, r.limits, r.doc)
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


def markdown(schemas: Iterable[Schema], *, title: str = "File formats", intro: str = "") -> str:
    """The reference page of several formats (``docs/formats.md`` is written by this)."""
    parts = [f"# {title}", ""]
    if intro:
        parts += [intro.rstrip(), ""]
    text = "\n".join(parts) + "\n"
    return text + "\n".join(format_markdown(s) for s in schemas)
