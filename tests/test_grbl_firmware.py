"""The GRBL driver against the emulator where GRBL 1.1h's firmware is less kind than its docs (issue 13).

Each test names the firmware source it follows (gnea/grbl 1.1h); see docs/drivers.md.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from grbl_util import FAST, idle, wait_for

from pinsert.base.errors import ConfigError, DeviceFault, SafetyStop
from pinsert.hal.cellconfig import open_cell
from pinsert.hal.drivers.grbl import AxisSpec, GrblAxis, GrblController, GrblLight
from pinsert.hal.drivers.grbl_devices import _Output
from pinsert.hal.drivers.grbl_protocol import _Owner
from pinsert.hal.emulators.grbl_emulator import GrblEmulator
from pinsert.hal.interfaces import MotionState

REPO = Path(__file__).resolve().parents[1]
def _cell(tmp_path: Path, options: str = "", emulator: str = "{}", **devices: str) -> Path:
    """configs/cells/mock.yaml with some devices on a GRBL emulator ``e``."""
    text = (REPO / "configs" / "cells" / "mock.yaml").read_text()
    for role, url in devices.items():
        text = "\n".join(f"  {role}: {url}" if line.startswith(f"  {role}:") else line
                         for line in text.splitlines()) + "\n"
    text += f"  grbl:\n    emulators:\n      e: {emulator}\n"
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


# -- 1. soft-limit travel: system.c system_check_travel_limits() -----------------------------


def test_soft_limits_are_the_machine_space_minus_travel_to_zero() -> None:
    with GrblEmulator({**FAST, 20: 1, 22: 1, 130: 50.0, 27: 1.0}) as e:
        e.homing_time = 0.2
        c = GrblController(e.port, timeout=1.0, poll_hz=100)
        c.open(home=True)
        try:
            ax = GrblAxis(c, "x", AxisSpec("X"))
            assert ax.limits == (-50.0, 0.0)  # [-$130, 0], not +-$130
            wait_for(lambda: ax.position() == pytest.approx(-1.0, abs=1e-3))  # homed: -$27 (pull-off)
            ax.move_to(-20.0)
            wait_for(lambda: ax.position() == pytest.approx(-20.0, abs=1e-3) and ax.state() == MotionState.IDLE)
            ax.jog(30.0)  # towards machine zero: GRBL accepts it, up to 0
            wait_for(lambda: ax.position() > -10.0 or ax.state() == MotionState.FAULT)
            assert ax.state() == MotionState.MOVING
            wait_for(idle(ax))
            assert ax.position() == pytest.approx(0.0, abs=1e-3)
            with pytest.raises(SafetyStop):
                ax.move_to(5.0)  # past the machine's end: refused before anything is sent
        finally:
            c.close()


def test_without_soft_limits_the_driver_still_keeps_the_machine_space(ctl: GrblController) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X", sign=-1.0, offset=10.0))
    assert ax.limits == (10.0, 410.0)  # hal = -mpos + 10, mpos in [-400, 0]
    with pytest.raises(SafetyStop):
        ax.move_to(0.0)


def test_homing_force_set_origin_with_an_inverted_homing_direction() -> None:
    with GrblEmulator({**FAST, 20: 1, 22: 1, 23: 1, 130: 50.0, 131: 50.0}, options="VZ") as e:
        e.homing_time = 0.1
        c = GrblController(e.port, timeout=1.0, poll_hz=100)
        c.open(home=True)
        try:
            assert GrblAxis(c, "x", AxisSpec("X")).limits == (0.0, 50.0)  # X homes to its negative end
            assert GrblAxis(c, "y", AxisSpec("Y")).limits == (-50.0, 0.0)
        finally:
            c.close()


# -- 2. jog cancel: the serial RX buffer survives it (protocol.c, EXEC_CYCLE_STOP) -----------


def test_a_jog_cancel_waits_for_the_lines_still_in_grbls_rx_buffer(emu: GrblEmulator, ctl: GrblController) -> None:
    emu.line_time = 0.03  # a busy controller: lines wait in its RX buffer
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ax.move_to(-60.0, speed=40.0)
    wait_for(lambda: ax.position() < -3.0)
    ax.stop()
    wait_for(idle(ax))
    rest = ax.position()
    time.sleep(0.3)  # every line sent before the cancel has been parsed by now
    assert emu.state == "Idle"
    assert emu.mpos[0] == pytest.approx(rest, abs=1e-3), "the axis moved after the driver declared it at rest"
    assert ax.position() == pytest.approx(rest, abs=1e-3)


# -- 3. feed hold: a cancel in Jog, Hold blocks $J= (protocol.c, system.c case 'J') ----------


def test_feed_hold_holds_a_driver_motion_and_resume_finishes_it(emu: GrblEmulator, ctl: GrblController) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ax.move_to(-30.0, speed=20.0)
    wait_for(lambda: ax.position() < -3.0)
    ctl.feed_hold()
    time.sleep(0.3)
    held = ax.position()
    time.sleep(0.3)
    assert ax.position() == pytest.approx(held, abs=1e-3), "the driver kept streaming after the hold"
    assert held > -25.0
    assert ax.state() == MotionState.MOVING  # held, not finished
    ctl.resume()
    wait_for(lambda: ax.position() == pytest.approx(-30.0, abs=1e-3) and ax.state() == MotionState.IDLE, timeout=5)


def test_nothing_is_streamed_while_grbl_is_in_hold(emu: GrblEmulator, ctl: GrblController) -> None:
    ctl.send("G1X-8F600", None)  # a g-code move at 10 mm/s
    wait_for(lambda: emu.mpos[0] < -1.0)
    ctl.feed_hold()
    wait_for(lambda: ctl.status is not None and ctl.status.state == "Hold")
    z = GrblAxis(ctl, "z", AxisSpec("Z"))
    z.move_to(-2.0)
    time.sleep(0.3)
    assert z.state() != MotionState.FAULT  # a $J= in Hold would get error:8
    assert emu.mpos[2] == pytest.approx(0.0, abs=1e-6)
    ctl.resume()
    wait_for(lambda: z.position() == pytest.approx(-2.0, abs=1e-3) and z.state() == MotionState.IDLE, timeout=5)
    assert emu.mpos[0] == pytest.approx(-8.0, abs=1e-3)


# -- 4. outputs of the build: gcode.c (ENABLE_M7), report.c [OPT:] and A: --------------------


def test_an_output_the_build_lacks_is_refused_at_open(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"mist .*\[OPT:V,15,128\]"):
        open_cell(_cell(tmp_path, back_light="grbl://emulator/e?output=mist"))


def test_mist_on_a_build_with_it_opens(tmp_path: Path) -> None:
    with open_cell(_cell(tmp_path, emulator="{options: VM}", back_light="grbl://emulator/e?output=mist")) as cell:
        assert cell.back_light.describe()["output"] == "mist"


def test_an_output_is_confirmed_by_the_status_reports_accessory_field(emu: GrblEmulator, ctl: GrblController) -> None:
    out = _Output(ctl, "flood", _Owner("back_light"))
    light = GrblLight("back_light", out, [out])
    light.set(True)
    wait_for(lambda: emu.flood)
    wait_for(light.is_on)
    emu.flood = False  # the output dropped without the driver asking (a door, a reset, a fuse)
    emu._outputs_changed()
    wait_for(lambda: not light.is_on(), timeout=1.0)


# -- 5. homing: no status while it homes (limits.c limits_go_home()) --------------------------


HOMING = {**FAST, 22: 1, 24: 300.0, 25: 1200.0, 26: 25.0, 27: 1.0, 130: 20.0, 131: 20.0, 132: 20.0}


def test_homing_longer_than_the_status_timeout_leaves_grbl_ready() -> None:
    with GrblEmulator(HOMING) as e:
        assert e.homing_duration() > 1.0
        c = GrblController(e.port, timeout=0.4, poll_hz=100)
        c.open(home=True)
        try:
            ax = GrblAxis(c, "x", AxisSpec("X"))
            wait_for(lambda: ax.state() == MotionState.IDLE)
            assert e.state == "Idle"  # not Hold: no '!' reached it while homing
            ax.move_to(-5.0)
            wait_for(lambda: ax.position() == pytest.approx(-5.0, abs=1e-3) and ax.state() == MotionState.IDLE)
        finally:
            c.close()


def test_the_homing_timeout_comes_from_the_settings() -> None:
    with GrblEmulator(HOMING) as e:
        c = GrblController(e.port, timeout=0.4, poll_hz=100)
        c.open()
        try:
            bound = c.homing_timeout()
            assert e.homing_duration() < bound < 4 * e.homing_duration() + 1.0
        finally:
            c.close()


# -- 6. beams: never on an input that can stop the machine (config.h, protocol.c door) -------


def test_beams_on_the_door_input_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"'D' .*door"):
        open_cell(_cell(tmp_path, platform="grbl://emulator/e?axis=Y&beams=P,D&radius=5"))


def test_the_default_beams_are_on_inputs_that_cannot_stop_the_machine(tmp_path: Path) -> None:
    with open_cell(_cell(tmp_path, platform="grbl://emulator/e?axis=Y&radius=5")) as cell:
        beams = cell.platform.describe()["beams"]
        assert "D" not in beams and "H" not in beams and "S" not in beams and "R" not in beams


def test_a_beam_on_a_limit_input_needs_hard_limits_and_homing_off(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"'Z' .*\$21"):
        open_cell(_cell(tmp_path, emulator="{settings: {21: 1}}", platform="grbl://emulator/e?axis=Y&beams=P,Z"))


def test_the_emulators_door_stops_spindle_and_coolant() -> None:
    with GrblEmulator(FAST, options="V+") as e:
        e.flood, e.spindle = True, 500.0
        e.set_pins("D")
        wait_for(lambda: e.state == "Door:1")
        assert (e.flood, e.spindle) == (False, 0.0)
        e.set_pins("")
        wait_for(lambda: e.state == "Door:0")
    with GrblEmulator(FAST) as e:  # a default build has no door input
        e.set_pins("D")
        time.sleep(0.05)
        assert e.state == "Idle"


# -- 7. a lost reset (serial.c CMD_RESET, main.c banner) --------------------------------------


def test_a_lost_soft_reset_is_sent_again_until_the_banner(emu: GrblEmulator, ctl: GrblController) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    emu.trigger_alarm(1)
    wait_for(lambda: ax.state() == MotionState.FAULT)
    emu.drop_input[0x18] = 1  # the first 0x18 is lost on the wire
    ax.reset()
    wait_for(idle(ax), timeout=3.0)
    ax.move_to(-1.0)
    wait_for(lambda: ax.position() == pytest.approx(-1.0, abs=1e-3))


def test_a_reset_that_never_arrives_fails_clearly(emu: GrblEmulator) -> None:
    c = GrblController(emu.port, timeout=0.4, poll_hz=100)
    c.open()
    try:
        ax = GrblAxis(c, "x", AxisSpec("X"))
        emu.trigger_alarm(1)
        wait_for(lambda: ax.state() == MotionState.FAULT)
        emu.drop_input[0x18] = 1000
        ax.reset()
        wait_for(lambda: c.fault is not None and "soft reset" in c.fault, timeout=3.0)
        with pytest.raises(DeviceFault, match=r"no banner after \d+ soft resets"):
            ax.move_to(-1.0)
    finally:
        c.close()


# -- 8. planner starvation: Bf: and a host stall (jogging.md, report.c Bf:) -------------------


def test_a_host_stall_longer_than_the_timeout_is_recovered_not_a_fault(emu: GrblEmulator) -> None:
    c = GrblController(emu.port, timeout=0.4, poll_hz=100)
    c.open()
    try:
        ax = GrblAxis(c, "x", AxisSpec("X"))
        ax.move_to(-30.0, speed=30.0)
        wait_for(lambda: ax.position() < -3.0)
        with c._lock:
            time.sleep(0.6)  # the host stalls (GC, swap, a busy tick): nothing is sent or read
        assert emu.state == "Idle"  # the planner ran dry mid-motion
        seen: list[MotionState] = []

        def arrived() -> bool:
            seen.append(ax.state())
            return ax.position() == pytest.approx(-30.0, abs=1e-3) and seen[-1] == MotionState.IDLE

        wait_for(arrived, timeout=5.0)
        assert MotionState.FAULT not in seen
        assert emu.state == "Idle"
    finally:
        c.close()


def test_a_short_stall_does_not_starve_the_planner() -> None:
    with GrblEmulator({**FAST, 10: 3}) as e:  # $10=3: Bf: in every report
        c = GrblController(e.port, timeout=1.0, poll_hz=100)
        c.open()
        try:
            ax = GrblAxis(c, "x", AxisSpec("X"))
            ax.move_to(-60.0, speed=30.0)
            wait_for(lambda: ax.position() < -5.0)
            with c._lock:
                time.sleep(0.15)
                assert e.state == "Jog", "the planner ran dry in a 0.15 s stall"
            ax.stop()
            wait_for(idle(ax))
        finally:
            c.close()


def test_alarm_10_is_the_firmwares_dual_axis_homing_failure() -> None:
    from pinsert.hal.drivers.grbl_codes import alarm_meaning

    assert "second dual axis limit switch" in alarm_meaning(10)  # system.h EXEC_ALARM_HOMING_FAIL_DUAL_APPROACH
