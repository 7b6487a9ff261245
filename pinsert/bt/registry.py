"""The skill registry: every skill a tree may name.

Built-in skills and skills of other packages register the same way, through the
``pinsert.skills`` entry point group (pinsert's own are listed in its ``pyproject.toml``)::

    [project.entry-points."pinsert.skills"]
    my_skill = "my_package.skills:MySkill"

A skill module is imported only when a tree names the skill.
"""

from __future__ import annotations

from typing import Any

from pinsert.base.registry import Registry

SKILLS: Registry[Any] = Registry("skill", group="pinsert.skills")
"""Skill name (snake_case, as written in tree files) -> the skill's class."""
