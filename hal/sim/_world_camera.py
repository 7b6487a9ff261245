"""The world's camera layer: lights, frame snapshots at exposure time, the renderer's scene."""

from __future__ import annotations

import math
from dataclasses import replace

from pinsert.base.errors import HalError
from pinsert.hal.sim._world_motion import WorldMotion
from pinsert.hal.sim._world_state import Snapshot
from pinsert.hal.sim.render import Fingertips, LedPinState, Lights, PinState, Scene


class WorldCamera(WorldMotion):
    """Lights (a failed light gives nothing), snapshots of the world per frame, scenes."""

    def set_light(self, which: str, on: bool, level: float | None = None) -> None:
        """Switch a light (``front`` or ``back``)."""
        self.sync()
        if level is not None and not (math.isfinite(level) and 0.0 <= level <= 1.0):
            raise HalError(f"{which}_light", f"level must be in [0, 1], got {level}")
        if which == "front":
            self.lights = replace(
                self.lights, front_on=on, front_level=self.lights.front_level if level is None else level
            )
        else:
            self.lights = replace(
                self.lights, back_on=on, back_level=self.lights.back_level if level is None else level
            )

    def effective_lights(self) -> Lights:
        """The lights as they shine (a failed light gives nothing)."""
        li = self.lights
        if self.light_failed["front"]:
            li = replace(li, front_level=0.0)
        if self.light_failed["back"]:
            li = replace(li, back_level=0.0)
        return li

    def _snapshot(self, k: int, t: float) -> None:
        g = self.grasp
        frozen = replace(g) if g is not None else None
        tip = self.tip_at(t)
        black = any(f.kind == "black_frames" and f.active(t) for f in self.faults)
        dropped = any(f.kind == "dropped_frames" and f.active(t) for f in self.faults)
        self.snapshots[k] = Snapshot(
            number=k,
            t=t,
            platform_centre=self.platform_centre_at(t),
            psi=self.psi_at(t),
            grasp=frozen,
            tip=tip,
            connector=self.connector,
            wires=tuple(p.hole for p in self.inserted),
            lights=self.effective_lights(),
            exposure=self.exposure,
            gain=self.gain,
            black=black,
            dropped=dropped,
        )
        old = k - self._keep_snapshots
        self.snapshots.pop(old, None)

    def scene(self, snap: Snapshot) -> Scene:
        """The renderer's :class:`Scene` for a snapshot."""
        pin = led = None
        g = snap.grasp
        if g is not None and snap.tip is not None and snap.psi is not None:
            r = math.radians(snap.psi)
            axis = (0.0, -math.sin(r), -math.cos(r))
            if g.kind == "led":
                led = LedPinState(tip=snap.tip, axis=axis, diameter=g.diameter, length=g.length)
            else:
                pin = PinState(tip=snap.tip, axis=axis, diameter=g.diameter, length=g.length, finish=g.finish,
                               bend=(g.bend_x, g.bend_n * math.cos(r), -g.bend_n * math.sin(r)),
                               bend_section=g.bend_section)
        return Scene(
            connector=snap.connector.state() if snap.connector is not None else None,
            wires=snap.wires,
            pin=pin,
            led_pin=led,
            fingertips=Fingertips(centre=snap.platform_centre),
            lights=snap.lights,
            exposure=snap.exposure,
            gain=snap.gain,
            frame_number=snap.number,
            noise_seed=self.camera_noise_seed,
        )

    def newest_frame_number(self) -> int:
        """The newest frame whose readout is complete (exposed one frame period ago); -1 if none."""
        return math.floor(self.t * self.params.camera.fps + 1e-9) - 1
