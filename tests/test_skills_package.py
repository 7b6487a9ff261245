"""``from pinsert.skills import ...`` gives the built-ins, lazily; outputs are written with ``set_output``."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import entry_points

import pytest
from py_trees.common import Status

import pinsert.skills
from pinsert.hal.mock import setup_skill, tick_until_done


def test_every_built_in_entry_point_is_importable_from_the_package() -> None:
    built_ins = [ep for ep in entry_points(group="pinsert.skills") if ep.value.startswith("pinsert.skills.")]
    assert len(built_ins) >= 27
    for ep in built_ins:
        cls_name = ep.value.split(":")[1]
        assert cls_name in pinsert.skills.__all__, ep
        assert getattr(pinsert.skills, cls_name) is ep.load(), ep


def test_the_package_imports_its_modules_only_when_asked() -> None:
    code = (
        "import sys, pinsert.skills as s\n"
        "assert 'pinsert.skills.servo' not in sys.modules\n"
        "from pinsert.skills import DescendToStrip, LedTouch\n"
        "assert 'pinsert.skills.servo' in sys.modules\n"
        "assert DescendToStrip.__module__ == 'pinsert.skills.servo'\n"
        "assert 'LedTouch' in dir(s)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match="has no attribute 'LedTuch'"):
        pinsert.skills.LedTuch  # noqa: B018
    with pytest.raises(ImportError):
        from pinsert.skills import LedTuch  # noqa: F401


def test_set_output_writes_a_typed_port(mock_cell) -> None:
    from pinsert.skills import PlaceConnector, RecordInserted

    skill = setup_skill(RecordInserted(), mock_cell, inputs={"hole": 4, "occupied": [1]})
    assert tick_until_done(skill, mock_cell).status == Status.SUCCESS
    assert skill.get_last_output("now_occupied") == [1, 4]
    with pytest.raises(TypeError):
        skill.set_output("now_occupied", "not a list")
    with pytest.raises(KeyError):
        skill.set_output("no_such_port", [1])
    assert PlaceConnector.__module__ == "pinsert.skills.connector"


def test_all_lists_what_the_lazy_table_names() -> None:
    assert sorted(pinsert.skills.__all__) == sorted(pinsert.skills._WHERE)
