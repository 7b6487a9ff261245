"""Issue 12, what a resume carries over: the world's saved state, the taught records, the check before moving."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pinsert.app.carry import (
    backlit_difference,
    check_connector,
    holes_from,
    holes_record,
    reference_from,
    reference_record,
)
from pinsert.app.runstore import RunStore, _json
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.interfaces import FixtureState
from pinsert.hal.sim.oracle import oracle_for
from pinsert.hal.sim.world import Grasp, World
from pinsert.perception import vision
from pinsert.perception.connector import find_connector
from pinsert.skills.types import ImageGains, Reference

ROOT = Path(__file__).resolve().parent.parent
SIM = ROOT / "configs/cells/sim.yaml"


def test_the_world_state_survives_json_and_a_new_process_random_streams_included():
    w = World.from_cell_config(SIM, seed=5)
    w.advance_to(0.3)
    w.grasp = Grasp(kind="pin", pin_type="silver_064", theta=12.5, c=-1.25, length=22.0, diameter=0.64,
                    finish="silver", phi_ref=3.0, peak=4.2)
    w.axes["robot.x"].x = w.axes["robot.x"].target = 17.5
    state = json.loads(_json(w.physical_state()))  # as run.db holds it
    ahead = w.rng.uniform(size=4)
    gauge = w.forces[0].rng.standard_normal(3)

    other = World.from_cell_config(SIM, seed=123)  # another process, even another seed
    other.restore_physical_state(state, find_connector("circular13"))
    assert np.array_equal(other.rng.uniform(size=4), ahead)  # the next pin, fixture pose... drawn as they would be
    assert np.array_equal(other.forces[0].rng.standard_normal(3), gauge)
    assert other.grasp is not None and other.grasp.theta == 12.5 and other.grasp.c == -1.25
    assert other.gripper.value == "closed"
    assert other.axes["robot.x"].at(other.t)[0] == 17.5


def test_a_pin_captured_in_its_hole_is_restored_in_it_with_its_force_profile():
    w = World.from_cell_config(SIM, seed=2)
    w.load_connector("circular13")
    w.advance_to(2.0)
    assert w.fixture_state is FixtureState.LOADED
    w.grasp = Grasp(kind="pin", pin_type="silver_064", theta=0.0, c=0.0, length=20.0, diameter=0.64,
                    finish="silver", phi_ref=0.0, captured_hole=4, depth=1.5)
    state = json.loads(_json(w.physical_state()))
    other = World.from_cell_config(SIM, seed=2)
    other.restore_physical_state(state, find_connector("circular13"))
    assert other.grasp is not None and other.grasp.captured_hole == 4 and other.grasp.profile is not None
    assert other.connector is not None and np.allclose(other.connector.centre, w.connector.centre)  # type: ignore[union-attr]


def test_the_reference_and_the_holes_read_back_as_recorded(tmp_path):
    ref = Reference(image=(159.5, 74.6), axis_x=0.0, axis_z=11.2, contact_y=30.5, strip_offset_px=30.0,
                    gains=ImageGains(9.56, 4.8, 11.0, 0.2), taught_at=7.2)  # stiffness, stop time: NaN
    store = RunStore(tmp_path)
    store.taught("reference", 7.2, 7200, reference_record(ref))
    back = reference_from(store.last_taught("reference") or {})
    store.close()
    assert back.image == ref.image and back.gains == ref.gains and math.isnan(back.stiffness_n_per_mm)


@pytest.fixture
def placed_cell():
    with open_cell(SIM, seed=4) as cell:
        cell.stations.load_connector("circular13")
        cell.clock.wait_until(cell.clock.now() + 2.0)
        yield cell


def test_the_check_passes_the_connector_as_analysed_and_refuses_one_moved_half_a_millimetre(placed_cell):
    cell = placed_cell
    layout = find_connector("circular13")
    image = backlit_difference(cell)
    analysis = vision.analyse_backlit(image.astype(np.uint8), layout)
    assert analysis.ok, analysis.reason
    saved = holes_from(json.loads(_json(holes_record(analysis))), layout)
    every = set(layout.numbers)
    assert check_connector(image, saved, set(), every) == []
    # the records claim wires the cell lacks: each is named
    assert check_connector(image, saved, {2, 6}, every - {2, 6}) == [
        "hole 2 is recorded holding a wire but is seen open", "hole 6 is recorded holding a wire but is seen open"]
    world = oracle_for(cell).world
    assert world.connector is not None
    world.connector.centre = world.connector.centre + np.array([0.5, 0.0, 0.0])  # knocked while the cell was down
    moved = check_connector(backlit_difference(cell), saved, set(), every)
    assert moved and any("px from where the saved analysis puts it" in p or "not seen open" in p for p in moved), moved
    assert any("registration mark" in p for p in moved), moved
