"""The simulator's fast paths give exactly what the plain ones give (issue 16)."""

from __future__ import annotations

import numpy as np

from pinsert.base.resources import installed
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.sim.devices import recent_samples


def test_force_history_is_the_ring_buffers_own_answer_across_wraps_gaps_and_tares() -> None:
    rng = np.random.default_rng(7)
    with open_cell(installed("cell", "sim"), seed=3) as cell:
        world = cell.forces[0]._world  # the test may look inside; skills never do
        ch = world.forces[0]
        cap = ch.t.size
        checked = 0
        while world.t < 2.5 * cap / 1000.0:  # past two wraps of the ring at 1 kHz
            cell.clock.advance(float(rng.choice([0.001, 0.007, 0.05, 0.4])))
            ch.silent = bool(rng.random() < 0.1)  # a gauge that stops answering leaves a gap
            if rng.random() < 0.05:
                cell.forces[0].tare()
            for since in (world.t - 0.0005, world.t - 0.2, world.t - 3.0, -1.0, world.t + 1.0,
                          world.t - float(rng.uniform(0, 12))):
                want, got = ch.recent(since), recent_samples(ch, since)
                assert want.shape == got.shape and np.array_equal(want, got)
                checked += 1
        assert checked > 100


def test_axis_state_is_the_readings_state_while_moving_stopping_and_at_rest() -> None:
    with open_cell(installed("cell", "sim"), seed=1) as cell:
        world = cell.forces[0]._world
        ax = cell.robot.x
        states = set()
        ax.move_to(ax.position() + 40.0)
        for k in range(3000):
            cell.clock.advance(0.001)
            if k == 400:
                ax.stop()
            if k == 900:
                ax.move_to(ax.position() - 10.0)
            assert ax.state() is world.axis_reading("robot.x")[2]
            states.add(ax.state().value)
        assert {"moving", "stopping", "idle"} <= states
