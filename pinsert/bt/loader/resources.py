"""The check that two branches of a ``parallel`` never command the same thing of the cell.

Every skill declares what it commands (:attr:`pinsert.bt.skill.Skill.COMMANDS`: names of
:data:`pinsert.bt.skill.RESOURCES`, such as ``robot.y`` or ``light.back``). A branch of a
parallel commands the union of what every skill under it commands, through decorators,
subtrees and nested composites: a ``sequence`` or ``fallback`` inside a branch changes
nothing, since any skill under one branch may be running while any skill of another branch
runs. Two branches that share a resource are refused when the tree is loaded, naming the
parallel, both branches and a skill of each with its line.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import py_trees

from pinsert.base.errors import Location
from pinsert.bt.nodes import NodeInfo
from pinsert.bt.skill import EVERY_RESOURCE

__all__ = ["BranchUse", "branch_use", "parallel_conflicts"]

SKILL_PREFIX = "skill:"


@dataclass(frozen=True)
class SkillUse:
    """One skill under a branch and what it commands."""

    label: str
    """``skill 'wait'``, or ``skill 'wait' ('Work')`` when the node has a name of its own."""
    location: Location | None
    commands: frozenset[str]
    undeclared: bool
    """The skill declares nothing, so it owns every resource (a cell skill's default)."""


@dataclass(frozen=True)
class BranchUse:
    """What one child of a parallel commands: its skills, in tree order."""

    name: str
    skills: tuple[SkillUse, ...]

    @property
    def commands(self) -> frozenset[str]:
        """The union of what its skills command."""
        return frozenset().union(*(s.commands for s in self.skills))


def branch_use(
    branch: py_trees.behaviour.Behaviour, nodes: Mapping[uuid.UUID, NodeInfo], classes: Mapping[str, Any]
) -> BranchUse:
    """What every skill under ``branch`` (itself included) commands.

    Args:
        branch: A child of a parallel.
        nodes: What the loader recorded of each built node (its kind and location).
        classes: The skill classes by registered name (a skill validated with unknown
            parameters is built as a placeholder: its class says what it commands).
    """
    skills = []
    for b in branch.iterate():
        info = nodes.get(b.id)
        if info is None or not info.kind.startswith(SKILL_PREFIX):
            continue
        name = info.kind.removeprefix(SKILL_PREFIX)
        cls = classes.get(name) or type(b)
        commands: frozenset[str] = getattr(cls, "COMMANDS", frozenset())
        label = f"skill '{name}'" + (f" ('{b.name}')" if b.name != name else "")
        skills.append(SkillUse(label, info.location, frozenset(commands), commands is EVERY_RESOURCE))
    return BranchUse(branch.name, tuple(skills))


def _first(branch: BranchUse, resource: str) -> SkillUse:
    return next(s for s in branch.skills if resource in s.commands)


def _where(skill: SkillUse) -> str:
    notes = [str(skill.location)] if skill.location is not None else []
    if skill.undeclared:
        notes.append("it declares no COMMANDS, so it owns every resource")
    return f"{skill.label} ({'; '.join(notes)})" if notes else skill.label


def parallel_conflicts(branches: Sequence[BranchUse]) -> list[str]:
    """One message for each pair of branches that command a common resource (empty when none do).

    The message names both branches, what they share, and for the first shared resource the
    first skill of each branch that commands it, with its location.
    """
    messages = []
    for i, a in enumerate(branches):
        for b in branches[i + 1:]:
            common = sorted(a.commands & b.commands)
            if not common:
                continue
            first = common[0]
            shared = ", ".join(common) if len(common) <= 4 else f"{', '.join(common[:4])} and {len(common) - 4} more"
            messages.append(
                f"parallel: branches '{a.name}' and '{b.name}' both command {shared}: "
                f"{_where(_first(a, first))} and {_where(_first(b, first))}"
            )
    return messages
