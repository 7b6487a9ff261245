"""Values the procedure's skills pass to each other over blackboard ports.

Everything here is what the cell has *measured*: image points in pixels, robot positions
in its own coordinates, gains the cell estimated from its own motion. None of it comes from
the simulator's truth, and none of it is a calibration constant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ImageGains:
    """Image motion per millimetre of each axis, measured by the cell itself.

    Measured during the reference teach by moving the LED pin a known distance on each axis
    and watching its image move; refined during servoing.

    Attributes:
        down_px_per_mm: Image rows gained (the image moves down) per mm of robot ``-yw``.
        forward_px_per_mm: Image rows gained per mm of wrist ``-zw`` (toward the camera).
        right_px_per_mm: Image columns gained per mm of wrist ``+xw``.
        forward_col_px_per_mm: Image columns gained per mm of wrist ``-zw`` (perspective drift).
    """

    down_px_per_mm: float
    forward_px_per_mm: float
    right_px_per_mm: float
    forward_col_px_per_mm: float = 0.0


@dataclass(frozen=True)
class Reference:
    """The self-taught reference point (report step 3).

    Attributes:
        image: The LED's image at surface contact (px): reference point 1.
        axis_x: Robot x of the LED pin's axis at contact (mm).
        axis_z: Robot z of the LED pin's axis at contact (mm).
        contact_y: Robot y (platform centre) when the LED pin touched the face (mm).
        strip_offset_px: Strip 1 sits this many pixels above reference point 1.
        gains: The image gains measured during the teach.
        taught_at: Cell time of the teach (s).
        stiffness_n_per_mm: The face's contact stiffness the touch measured (force rise per mm while
            backing off), N/mm; NaN when not measured.
        stop_time_s: The robot's vertical stop, measured at the touch: the distance it went on after
            the stop command over the touch speed, s (latency plus braking); NaN when not measured.
    """

    image: tuple[float, float]
    axis_x: float
    axis_z: float
    contact_y: float
    strip_offset_px: float
    gains: ImageGains
    taught_at: float
    stiffness_n_per_mm: float = math.nan
    stop_time_s: float = math.nan

    @property
    def strip1_row(self) -> float:
        """The row of strip 1's centre line."""
        return self.image[1] - self.strip_offset_px


@dataclass(frozen=True)
class GraspInfo:
    """How the pin lies in the grasp, measured with the beams (report step 5).

    Attributes:
        theta_deg: Grasp angle in the platform's frame (DEVELOPERS.md convention).
        offset_mm: Signed offset of the pin's line from the platform centre; once vertical
            the pin's line is at ``z = centre_z + offset_mm``.
        vertical_deg: The platform angle that turns the pin vertical.
        pin: ``"led"`` or ``"production"``.
    """

    theta_deg: float
    offset_mm: float
    vertical_deg: float
    pin: str


@dataclass(frozen=True)
class ServoPoint:
    """Where a servo phase ended: the axes and what the image showed there.

    Attributes:
        robot_y: Robot y at the end (mm).
        wrist_x: Wrist x at the end (mm).
        wrist_z: Wrist z at the end (mm).
        tip: The tip's image (px) measured at rest at the end.
        target: The image target the phase servoed to (px; NaN where not servoed).
        residual_px: Target minus measurement along the servoed image axis.
        shoulder_offset_px: The tip row minus the pin's shoulder row
            (:func:`pinsert.perception.vision.pin_shoulder`) at the end, px; NaN when not measured.
        band_x_px: The pin's x centroid in the sidestep's band just above the tip at the
            end, px; NaN when not measured.
    """

    robot_y: float
    wrist_x: float
    wrist_z: float
    tip: tuple[float, float]
    target: tuple[float, float]
    residual_px: float
    shoulder_offset_px: float = math.nan
    band_x_px: float = math.nan
