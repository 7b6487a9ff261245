"""The CAN force driver against the force emulator on python-can's virtual bus."""

from __future__ import annotations

import re
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np
import pytest

from pinsert.base import yamlio
from pinsert.base.clock import SimClock, WallClock
from pinsert.base.errors import ConfigError, DeviceFault, DeviceTimeout, Location
from pinsert.hal.cellconfig import OpenContext, parse_device_url
from pinsert.hal.drivers.canforce import CanForceBackend, CanForceSensor, default_dbc, load_dbc
from pinsert.hal.emulators.force_emulator import ForceEmulator


@pytest.fixture
def channel() -> str:
    return f"test-{uuid.uuid4().hex[:8]}"


def backend(clock: object, path: str = "cell.yaml") -> CanForceBackend:
    d = yamlio.loads("{}")
    return CanForceBackend(OpenContext(Path(path), d, clock, 0, d))


def url(text: str, line: int = 7) -> object:
    return parse_device_url(text, Location("cell.yaml", line, 11))


def wait_for(cond: Callable[[], bool], timeout: float = 3.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.005)


def test_the_shipped_dbc_decodes_force_in_newtons() -> None:
    db = load_dbc(default_dbc())
    msg = db.get_message_by_name("FingertipForce2")
    assert msg.frame_id == 0x102
    data = msg.encode({"Force": -4.321, "Counter": 200, "Overload": 0, "SensorFault": 1})
    assert data[:2] == (-4321).to_bytes(2, "little", signed=True)
    decoded = msg.decode(data)
    assert decoded["Force"] == pytest.approx(-4.321)
    assert decoded["SensorFault"] == 1


def test_wall_clock_sensor_keeps_latest_and_history(channel: str) -> None:
    clock = WallClock()
    be = backend(clock)
    with ForceEmulator(channel, noise=0.0) as emu:
        f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1"))
        f2 = be.open("force2", url(f"canforce://virtual/{channel}?sensor=2&sign=-1"))
        assert isinstance(f1, CanForceSensor)
        try:
            emu.set_force(1, 2.5)
            emu.set_force(2, 1.0)
            emu.start()
            wait_for(lambda: len(f1.history(1.0)) > 50)
            s = f1.latest()
            assert s.force == pytest.approx(2.5, abs=1e-3)
            assert f2.latest().force == pytest.approx(-1.0, abs=1e-3)
            h = f1.history(0.05)
            assert h.shape[1] == 2 and np.all(np.diff(h[:, 0]) >= 0)
            assert abs(s.t - clock.now()) < 0.05
            f1.tare()
            assert f1.latest().force == pytest.approx(0.0, abs=1e-3)
            assert f1.describe()["message"] == "FingertipForce1 (0x101).Force"
            assert f1.lost_frames == 0
        finally:
            be.close()


def test_stale_data_is_a_timeout(channel: str) -> None:
    clock = WallClock()
    be = backend(clock)
    with ForceEmulator(channel, noise=0.0) as emu:
        try:
            f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1&timeout=0.05"))
            with pytest.raises(DeviceTimeout, match=r"no FingertipForce1 frame \(id 0x101\)") as err:
                f1.latest()
            assert isinstance(err.value, TimeoutError)
            emu.start()
            wait_for(lambda: len(f1.history(1.0)) > 5)
            emu.paused = True
            time.sleep(0.1)
            with pytest.raises(DeviceTimeout, match="stale force data"):
                f1.latest()
        finally:
            be.close()


def test_sensor_fault_flag_and_bus_error_frames_are_faults(channel: str) -> None:
    clock = SimClock()
    be = backend(clock)
    with ForceEmulator(channel, noise=0.0) as emu:
        try:
            f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1"))
            emu.bind(clock)
            clock.advance(0.01)
            f1.latest()
            emu.set_fault(1)
            clock.advance(0.001)
            with pytest.raises(DeviceFault, match="sensor flags a fault"):
                f1.latest()
            emu.set_fault(1, False)
            emu.error_frame()
            clock.advance(0.001)
            with pytest.raises(DeviceFault, match="error frame"):
                f1.latest()
            clock.advance(0.001)
            assert f1.latest().force == pytest.approx(0.0, abs=1e-3)
        finally:
            be.close()


def test_simulated_clock_is_deterministic_and_dated_at_the_sample_period(channel: str) -> None:
    runs = []
    for _ in range(2):
        clock = SimClock()
        be = backend(clock)
        with ForceEmulator(channel, noise=0.05, seed=3) as emu:
            try:
                f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1"))
                emu.bind(clock)
                for _ in range(100):
                    clock.advance(0.001)
                h = f1.history(0.2)
                runs.append(h)
            finally:
                be.close()
    assert runs[0].shape == (101, 2)
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_allclose(np.diff(runs[0][:, 0]), 0.001, atol=1e-9)


def test_lost_frames_are_counted(channel: str) -> None:
    clock = SimClock()
    be = backend(clock)
    with ForceEmulator(channel, noise=0.0) as emu:
        try:
            f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1"))
            assert isinstance(f1, CanForceSensor)
            emu.publish(0.0)
            emu._counter += 4  # four frames "lost on the wire"
            emu.publish(0.001)
            f1.history(1.0)
            assert f1.lost_frames == 4
        finally:
            be.close()


def test_frames_that_do_not_decode_are_counted_not_fatal(channel: str) -> None:
    clock = SimClock()
    be = backend(clock)
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        f1 = be.open("force1", url(f"canforce://virtual/{channel}?sensor=1"))
        assert isinstance(f1, CanForceSensor)
        bus.send(can.Message(arbitration_id=0x101, data=b"\x01", is_extended_id=False))
        with pytest.raises(DeviceTimeout):
            f1.latest()
        assert f1.decode_errors == 1
    finally:
        bus.shutdown()
        be.close()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("canforce://virtual?sensor=1", "expected canforce://INTERFACE/CHANNEL"),
        ("canforce://nosuchbus/x?sensor=1", "unknown python-can interface 'nosuchbus'"),
        ("canforce://virtual/x?sensor=3", "the DBC has no message 'FingertipForce3'; it has: FingertipForce1"),
        ("canforce://virtual/x?signal=Fy", "message 'FingertipForce1' has no signal 'Fy'; it has: Counter, Force"),
        ("canforce://virtual/x?dbc=/nope.dbc", "no such DBC file: /nope.dbc"),
        ("canforce://virtual/x?timeout=soon", "option 'timeout' must be float, got 'soon'"),
        ("canforce://virtual/x?timeout=2", "option 'timeout' must be in (0, 1], got 2"),  # safety.max_device_timeout_s
        ("canforce://virtual/x?rate=0", "option 'rate' must be in (0, 100000], got 0"),
        ("canforce://virtual/x?history=nan", "option 'history' must be a finite number, got 'nan'"),
        ("canforce://virtual/x?sensor=0", "option 'sensor' must be in [1, 255], got 0"),
    ],
)
def test_config_mistakes_name_the_line_and_the_expected_form(text: str, message: str) -> None:
    be = backend(SimClock())
    try:
        with pytest.raises(ConfigError, match="^cell.yaml:7:11: " + re.escape(message)):
            be.open("force1", url(text))
    finally:
        be.close()
