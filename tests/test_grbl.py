"""The GRBL driver against the GRBL emulator over a real pseudo-terminal."""

from __future__ import annotations

import logging
import time
from pathlib import Path

import pytest
from grbl_util import FAST, idle, wait_for

from pinsert.base.errors import DeviceFault, DeviceNotFound, DeviceTimeout, SafetyStop
from pinsert.hal.drivers.grbl import AxisSpec, GrblAxis, GrblController, parse_status
from pinsert.hal.emulators.grbl_emulator import GrblEmulator
from pinsert.hal.interfaces import MotionState

# -- status report parsing -------------------------------------------------------------------


def test_status_reports_of_every_documented_shape() -> None:
    s = parse_status("<Idle|MPos:1.000,-2.500,3.250|FS:0,0>")
    assert (s.state, s.mpos, s.feed) == ("Idle", (1.0, -2.5, 3.25), 0.0)
    s = parse_status("<Hold:1|WPos:0.000,1.000,2.000|Bf:15,127|FS:600,1000|Pn:PD|WCO:1.000,1.000,1.000>")
    assert (s.state, s.substate, s.wpos, s.wco, s.pins, s.buffer, s.spindle) == (
        "Hold", 1, (0.0, 1.0, 2.0), (1.0, 1.0, 1.0), "PD", (15, 127), 1000.0)
    assert parse_status("<Door:2|MPos:0,0,0|FS:0,0|Ov:100,100,100|A:SF>").substate == 2
    for bad in ("<Idle|MPos:1,2", "ok", "Idle|MPos:0,0,0>", "<Idle|MPos:a,b,c|FS:0,0>"):
        with pytest.raises(ValueError):
            parse_status(bad)


# -- start-up --------------------------------------------------------------------------------


def test_open_reads_banner_settings_and_build_info(ctl: GrblController) -> None:
    assert ctl.version.startswith("1.1h")
    assert ctl.options == "V,15,128"
    assert ctl.settings[110] == 6000.0
    ax = GrblAxis(ctl, "robot.x", AxisSpec("X"))
    assert ax.max_speed == pytest.approx(100.0)  # $110 mm/min -> mm/s
    assert ax.limits == (-400.0, 0.0)  # GRBL's machine space [-$130, 0]
    assert ax.describe()["firmware"].startswith("Grbl 1.1h")


def test_a_silent_port_is_a_timeout_naming_the_port() -> None:
    with GrblEmulator(start=False) as silent:
        c = GrblController(silent.port, timeout=0.2)
        with pytest.raises(DeviceTimeout, match=r"no GRBL banner on '/dev/pts/\d+'"):
            c.open()


def test_a_missing_port_is_not_found() -> None:
    c = GrblController("/dev/does-not-exist", timeout=0.2)
    with pytest.raises(DeviceNotFound, match="cannot open serial port '/dev/does-not-exist'"):
        c.open()


def test_homing_enabled_controller_starts_locked_and_unlocks(emu: GrblEmulator) -> None:
    with GrblEmulator({**FAST, 22: 1}) as locked:
        c = GrblController(locked.port, timeout=1.0)
        c.open()
        try:
            ax = GrblAxis(c, "x", AxisSpec("X"))
            assert ax.state() == MotionState.FAULT
            with pytest.raises(DeviceFault, match="Alarm"):
                ax.move_to(1.0)
            ax.reset()
            wait_for(idle(ax))
            ax.move_to(-1.0)
            wait_for(lambda: ax.position() == pytest.approx(-1.0))
        finally:
            c.close()
        c = GrblController(locked.port, timeout=1.0)
        c.open(home=True)
        try:
            assert GrblAxis(c, "x", AxisSpec("X")).state() == MotionState.IDLE
        finally:
            c.close()


# -- motion ----------------------------------------------------------------------------------


def test_move_reaches_target_and_calls_never_wait(ctl: GrblController, emu: GrblEmulator) -> None:
    ax = GrblAxis(ctl, "wrist.z", AxisSpec("Z", sign=-1.0, offset=5.0))
    t0 = time.perf_counter()
    ax.move_to(8.0, speed=50.0)
    call = time.perf_counter() - t0
    assert ax.state() == MotionState.MOVING
    wait_for(idle(ax))
    assert ax.position() == pytest.approx(8.0, abs=1e-3)
    assert emu.mpos[2] == pytest.approx(-3.0, abs=1e-3)  # hal = -mpos + 5
    logging.getLogger(__name__).info("move_to call took %.3f ms", call * 1e3)


def test_jog_then_stop_with_jog_cancel(ctl: GrblController, emu: GrblEmulator) -> None:
    ax = GrblAxis(ctl, "robot.y", AxisSpec("Y"))
    ax.jog(-40.0)
    wait_for(lambda: ax.position() < -2.0)
    assert ax.velocity() < 0
    ax.stop()
    assert ax.state() in (MotionState.STOPPING, MotionState.IDLE)
    wait_for(idle(ax))
    stopped = ax.position()
    time.sleep(0.05)
    assert ax.position() == pytest.approx(stopped, abs=1e-3)
    assert stopped > -100  # far from the -400 mm limit it was jogging to
    assert emu.state == "Idle"


def test_jog_reversal_cancels_then_jogs_the_other_way(ctl: GrblController) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ax.jog(-50.0)
    wait_for(lambda: ax.position() < -6.0)
    ax.jog(50.0)
    wait_for(lambda: ax.position() > -3.0)
    ax.stop()
    wait_for(idle(ax))


def test_targets_outside_soft_limits_are_refused(ctl: GrblController) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X", limits=(-10.0, 10.0)))
    with pytest.raises(SafetyStop, match=r"outside the soft limits \[-10, 10\]"):
        ax.move_to(11.0)
    assert ax.state() == MotionState.IDLE


def test_controller_error_is_a_fault_with_its_meaning(emu: GrblEmulator) -> None:
    with GrblEmulator({**FAST, 20: 1, 22: 1, 130: 50.0}) as e:
        c = GrblController(e.port, timeout=1.0)
        c.open(unlock=True)
        try:
            ax = GrblAxis(c, "x", AxisSpec("X", limits=(-100.0, 100.0)))
            ax.move_to(-80.0)  # beyond the controller's 50 mm travel
            wait_for(lambda: ax.state() == MotionState.FAULT)
            with pytest.raises(DeviceFault, match=r"error:15 \(jog target exceeds machine travel"):
                ax.move_to(-10.0)
            ax.move_to(-10.0)  # the error was reported once; the axis moves again
            wait_for(lambda: ax.position() == pytest.approx(-10.0, abs=1e-3))
        finally:
            c.close()


def test_alarm_in_the_middle_of_a_jog(ctl: GrblController, emu: GrblEmulator) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ax.jog(-50.0)
    wait_for(lambda: ax.position() < -1.0)
    emu.trigger_alarm(1)
    wait_for(lambda: ax.state() == MotionState.FAULT)
    with pytest.raises(DeviceFault, match="ALARM:1: hard limit triggered"):
        ax.jog(10.0)
    with pytest.raises(DeviceFault, match="ALARM:1"):
        ax.move_to(0.0)
    ax.reset()  # GRBL demanded a reset: soft reset, then $X
    wait_for(idle(ax))
    ax.move_to(0.0)
    wait_for(lambda: ax.position() == pytest.approx(0.0, abs=1e-3) and ax.state() == MotionState.IDLE)


def test_feed_hold_and_resume(ctl: GrblController, emu: GrblEmulator) -> None:
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ctl.send("G1X-20F3000", None)  # a g-code move (a hold pauses it; a jog would be cancelled)
    wait_for(lambda: emu.mpos[0] < -2.0)
    ctl.feed_hold()
    wait_for(lambda: ctl.status is not None and ctl.status.state == "Hold" and ctl.status.substate == 0)
    held = ax.position()
    time.sleep(0.05)
    assert ax.position() == pytest.approx(held, abs=1e-3)
    ctl.resume()
    wait_for(lambda: ax.position() == pytest.approx(-20.0, abs=1e-3))


# -- protocol edge cases ---------------------------------------------------------------------


def test_lines_split_across_reads_unsolicited_messages_and_garbage(
    ctl: GrblController, emu: GrblEmulator, caplog: pytest.LogCaptureFixture
) -> None:
    emu.write_chunk = 3
    emu.push("[MSG:Pgm End]")
    emu.push("%%garbage\x01")
    ax = GrblAxis(ctl, "x", AxisSpec("X"))
    ax.move_to(-5.0)
    wait_for(lambda: ax.state() == MotionState.IDLE and ax.position() == pytest.approx(-5.0, abs=1e-3))
    assert "Pgm End" in ctl.messages
    assert any("unexpected line" in r.message for r in caplog.records)


def test_many_commands_never_overflow_the_rx_buffer(ctl: GrblController, emu: GrblEmulator) -> None:
    lines = [f"M3S{i}" for i in range(60)] + ["M5"]
    for line in lines:
        ctl.send(line, None)
    wait_for(lambda: emu.lines_received[-1:] == ["M5"] and not ctl._inflight, timeout=5.0)
    assert emu.overflows == 0
    assert emu.lines_received[-len(lines):] == lines


def test_a_lost_ok_does_not_hang_the_stream(emu: GrblEmulator, caplog: pytest.LogCaptureFixture) -> None:
    c = GrblController(emu.port, timeout=0.3, poll_hz=100)
    c.open()
    try:
        dropped = []

        def drop_first_ok(data: bytes) -> bytes:
            if data == b"ok\r\n" and not dropped:
                dropped.append(data)
                return b""
            return data

        emu.set_manipulator(drop_first_ok)
        c.send("M8", None)
        ax = GrblAxis(c, "x", AxisSpec("X"))
        ax.move_to(-3.0)
        wait_for(lambda: ax.position() == pytest.approx(-3.0, abs=1e-3) and ax.state() == MotionState.IDLE)
        assert dropped
        assert any("lost" in r.message for r in caplog.records)
    finally:
        c.close()


def test_port_disappears_and_comes_back(tmp_path: Path) -> None:
    link = str(tmp_path / "ttyGRBL0")
    with GrblEmulator(FAST, link=link) as e:
        c = GrblController(link, timeout=0.5, poll_hz=100)
        c.open()
        try:
            ax = GrblAxis(c, "x", AxisSpec("X"))
            ax.jog(-20.0)
            wait_for(lambda: ax.position() < -0.5)
            e.disconnect()
            wait_for(lambda: ax.state() == MotionState.FAULT)
            with pytest.raises(DeviceFault, match=r"serial port .* lost"):
                ax.jog(1.0)
            e.reconnect()  # a new pty behind the same path, and a controller reset
            wait_for(lambda: c.connected, timeout=3.0)
            assert e.state in ("Idle", "Alarm")  # the reset stopped the motion
            with pytest.raises(DeviceFault):
                ax.move_to(0.0)
            ax.reset()
            wait_for(idle(ax))
            ax.move_to(0.0)
            wait_for(lambda: ax.position() == pytest.approx(0.0, abs=1e-3))
        finally:
            c.close()


def test_controller_that_stops_answering_is_a_fault_and_motion_is_held(emu: GrblEmulator) -> None:
    c = GrblController(emu.port, timeout=0.3, poll_hz=100)
    c.open()
    try:
        ax = GrblAxis(c, "x", AxisSpec("X"))
        ax.jog(-20.0)
        wait_for(lambda: ax.position() < -0.2)
        emu.set_manipulator(lambda data: b"")  # the controller goes silent
        wait_for(lambda: ax.state() == MotionState.FAULT)
        with pytest.raises(DeviceFault, match="no status report"):
            ax.jog(1.0)
        wait_for(lambda: emu.state in ("Idle", "Hold:0"))  # the driver cancelled the jog
    finally:
        c.close()


def test_platform_beams_from_the_status_report_pins(ctl: GrblController, emu: GrblEmulator) -> None:
    from pinsert.hal.drivers.grbl import GrblPlatform

    axis = GrblAxis(ctl, "platform.axis", AxisSpec("Y", sign=-1.0, units="deg"))  # hal = -mpos: [0, 400]
    platform = GrblPlatform("platform", axis, ("P", "Z"), radius=8.0)  # probe; Z limit ($21=0, $22=0)
    platform.arm_beams()
    axis.move_to(90.0, speed=60.0)
    wait_for(lambda: -emu.mpos[1] > 30.0)
    on1 = -emu.mpos[1]
    emu.set_pins("P")  # beam 1 interrupted at about 30 deg
    wait_for(lambda: platform.beams_blocked() == (True, False))
    off1 = -emu.mpos[1]
    emu.set_pins("")
    wait_for(lambda: -emu.mpos[1] > 60.0)
    on2 = -emu.mpos[1]
    emu.set_pins("Z")
    wait_for(idle(axis))
    events = platform.beam_events()
    # the event is the middle of the blocked interval, to the angle between two status reports
    # (the emulator runs on the wall clock: on a loaded machine the pins change a little late,
    # so the interval is taken from where the emulator was when the test changed them)
    assert on1 - 3.0 <= events.beam1 <= off1 + 3.0
    assert on2 - 3.0 <= events.beam2 <= 90.0 + 1e-6  # beam 2 stays cut to the end of the turn
    assert events.end_angle == pytest.approx(90.0, abs=1e-3)
    platform.zero()
    assert platform.beam_events().end_angle == pytest.approx(0.0, abs=1e-3)


def test_moves_of_two_axes_queue_and_both_arrive(ctl: GrblController, emu: GrblEmulator) -> None:
    x = GrblAxis(ctl, "wrist.x", AxisSpec("X"))
    z = GrblAxis(ctl, "wrist.z", AxisSpec("Z"))
    x.move_to(-5.0)
    z.move_to(-3.0)  # queued behind x's move on the same controller
    x.move_to(-2.0)
    wait_for(lambda: x.state() == MotionState.IDLE and z.state() == MotionState.IDLE)
    assert (x.position(), z.position()) == (pytest.approx(-2.0, abs=1e-3), pytest.approx(-3.0, abs=1e-3))


def test_stopping_one_axis_leaves_the_other_axis_move_to_arrive(ctl: GrblController) -> None:
    x = GrblAxis(ctl, "wrist.x", AxisSpec("X"))
    z = GrblAxis(ctl, "wrist.z", AxisSpec("Z"))
    z.move_to(-8.0, speed=20.0)
    x.jog(-30.0)  # queued behind z's move
    x.stop()  # GRBL's jog cancel stops everything; the driver sends z's move again
    wait_for(lambda: x.state() == MotionState.IDLE and z.state() == MotionState.IDLE)
    assert z.position() == pytest.approx(-8.0, abs=1e-3)
    assert x.position() == pytest.approx(0.0, abs=1e-3)


def test_a_move_to_where_the_axis_is_finishes(ctl: GrblController) -> None:
    x = GrblAxis(ctl, "x", AxisSpec("X"))
    x.move_to(0.0)
    wait_for(idle(x))
    x.move_to(-4.0, speed=40.0)
    x.move_to(-6.0, speed=40.0)  # further along: extends the running move, no stop
    wait_for(lambda: x.position() < -4.5)
    assert x.state() == MotionState.MOVING
    wait_for(idle(x))
    assert x.position() == pytest.approx(-6.0, abs=1e-3)
