"""GRBL 1.1 motion controllers over serial: robot, wrist and platform axes, gripper, lights.

One :class:`GrblController` per serial port, shared by every role that names the port (the
backend is instantiated once per cell). Device strings::

    robot:       grbl:///dev/ttyUSB0?map=x:X,y:Y,z:Z
    wrist:       grbl:///dev/ttyUSB1?map=x:X,z:-Z
    platform:    grbl:///dev/ttyUSB1?axis=Y&beams=P,Z&radius=6  # probe, Z limit ($21=0, $22=0)
    gripper:     grbl:///dev/ttyUSB1?output=flood          # M8 closes, M9 opens
    front_light: grbl:///dev/ttyUSB1?output=spindle        # M3 S<level * smax>, M5
    back_light:  grbl:///dev/ttyUSB0?output=flood          # mist (M7) only with [OPT:M]

The port part is anything :func:`serial.serial_for_url` opens (``/dev/ttyUSB0``,
``loop://``, ``socket://host:port``, ``spy:///dev/ttyUSB0?file=log.txt``); write ``grbl://``
followed by the port (``grbl://socket://host:23?map=...`` works too). Port options are
``baud`` (115200), ``timeout`` (s, 2.0: a response or status report overdue by this much is a
fault), ``poll_hz`` (status reports per second, 50), ``home`` (run ``$H`` at open),
``unlock`` (send ``$X`` at open when the controller starts locked). Axis details come from the
``backends.grbl.axes`` section, keyed ``role.axis`` (``robot.x``, ``platform``)::

    backends:
      grbl:
        axes:
          robot.y: {max_speed: 50, limits: [-10, 120], offset: 100}

``hal = sign * (machine position) + offset``; ``max_speed`` (units/s) defaults to the
controller's ``$11x`` rate, ``limits`` to GRBL's machine space ``[-$13x, 0]`` mapped through
sign and offset (``[0, $13x]`` for a ``$23`` axis of a ``HOMING_FORCE_SET_ORIGIN`` build).

Every motion is a jog (``$J=G53 G21 ... F...``), so every stop is the real-time jog cancel
0x85, which GRBL executes at once and which flushes its planner (not its RX buffer: the
driver accounts for the jogs still in it, see ``docs/drivers.md``). HAL calls never wait for the
controller: lines go to a send queue that an I/O thread streams with GRBL's character-counting
protocol (128-byte RX buffer), the same thread polls ``?`` and parses every response. Axes of
one controller share its one motion stream: a move of one axis queues behind another's.
"""


from pinsert.hal.drivers.grbl_backend import GrblBackend
from pinsert.hal.drivers.grbl_controller import GrblController
from pinsert.hal.drivers.grbl_devices import (
    AxisSpec,
    GrblAxis,
    GrblGripper,
    GrblLight,
    GrblPlatform,
    GrblRobot,
    GrblWrist,
)
from pinsert.hal.drivers.grbl_protocol import RX_BUFFER_SIZE, Status, parse_status
from pinsert.hal.drivers.grbl_stream import GrblStream

__all__ = [
    "RX_BUFFER_SIZE",
    "AxisSpec",
    "GrblAxis",
    "GrblBackend",
    "GrblController",
    "GrblGripper",
    "GrblLight",
    "GrblPlatform",
    "GrblRobot",
    "GrblStream",
    "GrblWrist",
    "Status",
    "parse_status",
]
