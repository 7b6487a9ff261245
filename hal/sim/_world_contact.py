"""The world's contact layer: the force model (face, capture, detent, slip) and physics stepping."""

from __future__ import annotations

import logging
import math

import numpy as np

from pinsert.hal.sim._world_faults import WorldFaults
from pinsert.hal.sim._world_state import Grasp
from pinsert.hal.sim.physics import InsertionProfile, capture_threshold

log = logging.getLogger(__name__)


class WorldContact(WorldFaults):
    """Contact force at each sample (bulk noise while the tip is provably clear), gauge readings."""

    def _contact_force(self, t: float) -> float:
        """Evaluate the contact model at ``t``; updates the grasp's contact state."""
        g = self.grasp
        tip = self.tip_at(t)
        if g is None or tip is None:
            return 0.0
        x, y, z = tip
        fp = self.params.force
        c = self.connector
        if g.captured_hole is not None and c is not None:
            depth = float(c.centre[1]) - y
            if depth <= 0.0:
                g.captured_hole = None
                g.depth = 0.0
                return 0.0
            prof = g.profile
            assert prof is not None
            g.depth = depth
            if depth >= prof.detent_depth + prof.drop_width:
                g.latched = True
            force = prof.force(depth, g.latched)
            if force > fp.grasp_friction_limit:
                new_depth = prof.depth_for_force(fp.grasp_friction_limit)
                self._slip(g, depth - new_depth)
                g.depth = new_depth
                force = fp.grasp_friction_limit
            return force
        surface = self.surface_under(x, z)
        pen = surface - y
        if pen <= 0.0:
            g.pressing = False
            return 0.0
        if not g.pressing and c is not None and abs(surface - float(c.centre[1])) < 1e-12:
            hole, err = self._nearest_hole(x, z)
            g.entry_error = err
            thr = capture_threshold(c.layout.hole_diameter, c.layout.chamfer, g.diameter, fp.compliance)
            if hole is not None and err <= thr:
                g.captured_hole = hole
                g.profile = InsertionProfile(
                    detent_depth=c.layout.detent_depth,
                    peak=g.peak,
                    drop=g.drop,
                    friction=g.friction,
                    rise_width=min(fp.rise_width, c.layout.detent_depth),
                    drop_width=fp.drop_width,
                    hard_stop=fp.hard_stop,
                    hard_stiffness=fp.hard_stiffness,
                )
                log.debug("pin captured by hole %d (lateral error %.3f mm)", hole, err)
                return self._contact_force(t)
        g.pressing = True
        force = fp.face_stiffness * pen
        if force > fp.grasp_friction_limit:
            self._slip(g, pen - fp.grasp_friction_limit / fp.face_stiffness)
            force = fp.grasp_friction_limit
        return force

    def _slip(self, g: Grasp, amount: float) -> None:
        if amount <= 0:
            return
        g.length -= amount
        g.slipped += amount
        log.debug("pin slipped %.3f mm in the grasp", amount)

    def _nearest_hole(self, x: float, z: float) -> tuple[int | None, float]:
        c = self.connector
        if c is None:
            return None, math.inf
        occupied = {p.hole for p in self.inserted}
        best: tuple[int | None, float] = (None, math.inf)
        for number, pos in c.holes_world().items():
            e = math.hypot(x - pos[0], z - pos[2])
            if e < best[1]:
                best = (None if number in occupied else number, e)
        return best

    def _quiet(self, t_a: float, t_b: float) -> bool:
        """Whether no contact can happen in ``[t_a, t_b]`` (so the samples are noise only)."""
        g = self.grasp
        if g is None:
            return True
        if g.captured_hole is not None or g.pressing:
            return False
        tip = self.tip_at(t_a)
        assert tip is not None
        omega = math.radians(self.axes["platform"].max_speed)
        reach = g.length + abs(g.c)
        bound = self.axes["robot.y"].max_speed + omega * reach
        return tip[1] - bound * (t_b - t_a) > self.face_height() + 0.05

    def _run(self, t_a: float, t_b: float) -> None:
        """Produce the samples and frames in ``(t_a, t_b]``."""
        self._scan_beams(t_a, t_b)
        dt = self.params.step
        n0 = self._n + 1
        n1 = math.floor(t_b / dt + 1e-9)
        fps = self.params.camera.fps
        k0 = math.floor(t_a * fps + 1e-9) + 1
        k1 = math.floor(t_b * fps + 1e-9)
        frames = list(range(k0, k1 + 1))
        if n1 < n0:
            for k in frames:
                self._snapshot(k, k / fps)
            return
        if n1 == n0:
            ts = n0 * dt
            for k in frames:
                if k / fps <= ts:
                    self._snapshot(k, k / fps)
            f = 0.0 if self._quiet(t_a, t_b) else self._contact_force(ts)
            if f != 0.0:
                self.max_force = max(self.max_force, f)
                self._force_faults(f, ts)
            for k in frames:
                if k / fps > ts:
                    self._snapshot(k, k / fps)
            self.true_force = f
            for ch in self.forces:
                ch.push_one(ts, f / 2.0)
            self._n = n1
            return
        times = np.arange(n0, n1 + 1) * dt
        if self._quiet(t_a, t_b):
            for k in frames:
                self._snapshot(k, k / fps)
            forces = np.zeros(times.size)
            self.true_force = 0.0
        else:
            forces = np.empty(times.size)
            fi = 0
            for i, ts in enumerate(times):
                while fi < len(frames) and frames[fi] / fps <= ts:
                    self._snapshot(frames[fi], frames[fi] / fps)
                    fi += 1
                f = self._contact_force(float(ts))
                forces[i] = f
                if f > self.max_force:
                    self.max_force = f
                self._force_faults(f, float(ts))
            for k in frames[fi:]:
                self._snapshot(k, k / fps)
            self.true_force = float(forces[-1])
        half = np.asarray(forces / 2.0, dtype=np.float64)
        for ch in self.forces:
            ch.push(np.asarray(times, dtype=np.float64), half)
        self._n = n1

    def gauge_reading(self, sensor: int, t: float | None = None) -> float:
        """The newest raw reading (N, before any tare) of gauge 1 or 2, stepping to ``t`` first.

        For the CAN force emulator: ``source = lambda t: world.gauge_reading(1, t)``. A gauge that
        never sampled reads its offset.
        """
        if t is not None and t > self.t:
            self.advance_to(t)
        ch = self.forces[sensor - 1]
        last = ch.last_raw()
        return ch.offset if last is None else last[1]
