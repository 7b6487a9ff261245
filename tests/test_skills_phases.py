"""Skill phases are enums with one handler each: a mismatch fails when the class is defined."""

from __future__ import annotations

import enum
import inspect

import pytest
from py_trees.common import Status

from pinsert.bt.registry import SKILLS
from pinsert.hal.mock import setup_skill, tick_until_done
from pinsert.skills.base import CellSkill, SkillPhase
from pinsert.skills.connector import PlaceConnector
from pinsert.skills.pin import ReleasePin


def _builtin_cell_skills() -> list[type[CellSkill]]:
    out = []
    for name in SKILLS.names():
        cls = SKILLS.get(name)
        if inspect.isclass(cls) and issubclass(cls, CellSkill):
            out.append(cls)
    return out


def test_every_built_in_phase_has_its_handler_and_readable_text() -> None:
    skills = _builtin_cell_skills()
    assert len(skills) >= 20
    for cls in skills:
        phases = getattr(cls, "Phase", None)
        if phases is None:
            continue
        for member in phases:
            assert callable(getattr(cls, "on_" + member.name.lower())), (cls, member)
            assert isinstance(member.value, str) and member.value, (cls, member)
        texts = [m.value for m in phases]
        assert len(set(texts)) == len(texts), cls


def test_a_phase_without_a_handler_fails_at_class_definition() -> None:
    with pytest.raises(TypeError, match=r"Broken: no handler for phase LIFTING \(needs on_lifting\(\)\)"):

        class Broken(CellSkill):
            INPUT_PORTS: dict = {}
            OUTPUT_PORTS: dict = {}

            class Phase(enum.Enum):
                OPENING = "opening"
                LIFTING = "lifting"

            def on_opening(self) -> Status:
                return Status.RUNNING


def test_a_misspelt_handler_fails_at_class_definition() -> None:
    with pytest.raises(TypeError, match=r"handler on_liftng matches no member of Phase \(OPENING, LIFTING\)"):

        class Typo(CellSkill):
            INPUT_PORTS: dict = {}
            OUTPUT_PORTS: dict = {}

            class Phase(enum.Enum):
                OPENING = "opening"
                LIFTING = "lifting"

            def on_opening(self) -> Status:
                return Status.RUNNING

            def on_lifting(self) -> Status:
                return Status.RUNNING

            def on_liftng(self) -> Status:
                return Status.RUNNING


def test_handlers_without_a_phase_enum_fail_at_class_definition() -> None:
    with pytest.raises(TypeError, match="phase handlers"):

        class NoEnum(CellSkill):
            INPUT_PORTS: dict = {}
            OUTPUT_PORTS: dict = {}

            def on_waiting(self) -> Status:
                return Status.RUNNING


def test_entering_another_skills_phase_is_refused(mock_cell) -> None:
    skill = setup_skill(ReleasePin(), mock_cell)
    skill.initialise()
    assert skill.phase is ReleasePin.Phase.OPENING
    with pytest.raises(TypeError, match="is not one of its phases"):
        skill.set_phase(PlaceConnector.Phase.LOADING)
    skill.set_phase(SkillPhase.START)  # the base's own phases are every skill's


def test_the_tick_log_shows_the_phase_text(mock_cell) -> None:
    skill = setup_skill(PlaceConnector(), mock_cell, inputs={"connector": "circular13"})
    skill.tick_once()
    assert skill.phase is PlaceConnector.Phase.LOADING
    assert skill.feedback_message == skill.phase_text == "loading"
    assert tick_until_done(skill, mock_cell).status == Status.SUCCESS
