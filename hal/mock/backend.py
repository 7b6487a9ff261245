"""``mock://`` devices in a cell config: the fakes of :mod:`pinsert.hal.mock.devices`.

The target names the kind of fake; options after ``?`` tune it::

    devices:
      robot: mock://robot?latency=0.005
      wrist: mock://wrist
      platform: mock://platform?radius=5
      gripper: mock://gripper?actuation_time=0.15
      force1: mock://force?sample_rate=1000
      force2: mock://force
      front_light: mock://light?on=true
      back_light: mock://light
      camera: mock://camera?width=320&height=244&frame_rate=30
      stations: mock://stations?load_time=0.5&feed_time=0.2
    backends:
      mock: {latency: 0.005}      # defaults for every mock device

Every fake shares the cell's clock; station poses come from the config's ``stations``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError
from pinsert.hal.cellconfig import Backend, DeviceUrl, OpenContext
from pinsert.hal.interfaces import Device, StationPoses, Vec3
from pinsert.hal.mock import devices as d

log = logging.getLogger(__name__)

_OPTIONS: dict[str, dict[str, type]] = {
    "robot": {"latency": float},
    "wrist": {"latency": float},
    "platform": {"latency": float, "radius": float, "beam_width": float},
    "gripper": {"actuation_time": float},
    "force": {"sample_rate": float, "max_age": float, "buffer_seconds": float},
    "light": {"on": bool, "level": float},
    "camera": {"width": int, "height": int, "frame_rate": float, "max_age": float},
    "stations": {"load_time": float, "feed_time": float},
}
"""Mock device kinds and the options each takes (query string or ``backends.mock``)."""

_ROLE_KINDS = {
    "robot": "robot",
    "wrist": "wrist",
    "platform": "platform",
    "gripper": "gripper",
    "force1": "force",
    "force2": "force",
    "front_light": "light",
    "back_light": "light",
    "camera": "camera",
    "stations": "stations",
}


class MockBackend(Backend):
    """Opens fakes for ``mock://KIND?OPTION=VALUE`` device strings.

    The ``backends.mock`` section may give default values of any option (applied to every
    kind that takes it); an unknown option there or in a device string is a ConfigError.
    """

    def __init__(self, ctx: OpenContext) -> None:
        super().__init__(ctx)
        known = {name for opts in _OPTIONS.values() for name in opts}
        self._defaults: dict[str, Any] = {}
        section = {**dict(ctx.options), **ctx.overrides}
        for key, value in section.items():
            if key not in known:
                where = ctx.options.where(key, value=False) if key in ctx.options else None
                raise ConfigError(
                    f"unknown option '{key}' in backends.mock{yamlio.did_you_mean(key, known)}; "
                    f"known: {', '.join(sorted(known))}",
                    where,
                )
            self._defaults[key] = value

    def open(self, role: str, url: DeviceUrl) -> Device:
        """Open the fake named by ``url`` for ``role``."""
        kind = url.target.strip("/")
        if kind not in _OPTIONS:
            raise url.error(
                f"unknown mock device '{kind}'{yamlio.did_you_mean(kind, _OPTIONS)}; "
                f"expected mock://KIND with KIND one of: {', '.join(_OPTIONS)}"
            )
        expected = _ROLE_KINDS.get(role)
        if expected is not None and expected != kind:
            raise url.error(f"the '{role}' role needs mock://{expected}, not mock://{kind}")
        opts = self._options(kind, url)
        clock = self.ctx.clock
        makers: dict[str, Callable[[], Device]] = {
            "robot": lambda: d.MockRobot(role, clock, **opts),
            "wrist": lambda: d.MockWrist(role, clock, **opts),
            "platform": lambda: d.MockPlatform(role, clock, **opts),
            "gripper": lambda: d.MockGripper(role, clock, **opts),
            "force": lambda: d.MockForceSensor(role, clock, **opts),
            "light": lambda: d.MockLight(role, clock, **opts),
            "camera": lambda: self._camera(role, opts),
            "stations": lambda: d.MockStations(role, clock, poses=self._poses(), **opts),
        }
        try:
            device = makers[kind]()
        except ValueError as exc:
            raise url.error(str(exc)) from None
        log.debug("opened %s for %s", url.raw, role)
        return device

    def _options(self, kind: str, url: DeviceUrl) -> dict[str, Any]:
        allowed = _OPTIONS[kind]
        for key in url.query:
            if key not in allowed:
                raise url.error(
                    f"unknown option '{key}' of mock://{kind}{yamlio.did_you_mean(key, allowed)}; "
                    f"it takes: {', '.join(allowed) or 'none'}"
                )
        out: dict[str, Any] = {}
        for key, convert in allowed.items():
            if key in url.query:
                out[key] = url.option(key, convert)
            elif key in self._defaults:
                value = self._defaults[key]
                ok = isinstance(value, bool) if convert is bool else (
                    isinstance(value, int | float) and not isinstance(value, bool)
                )
                if not ok:
                    raise ConfigError(
                        f"backends.mock.{key} must be {'a boolean' if convert is bool else 'a number'}, got {value!r}",
                        self.ctx.options.where(key) if key in self.ctx.options else None,
                    )
                out[key] = convert(value)
        return out

    def _camera(self, role: str, opts: dict[str, Any]) -> Device:
        width = opts.pop("width", 320)
        height = opts.pop("height", 244)
        return d.MockCamera(role, self.ctx.clock, resolution=(width, height), **opts)

    def _poses(self) -> StationPoses:
        st = self.ctx.config.get("stations")
        if not isinstance(st, yamlio.LocDict):
            return d.DEFAULT_POSES
        return StationPoses(
            fixture=Vec3(*yamlio.get_vector(st, "fixture", 3)),
            feeder=Vec3(*yamlio.get_vector(st, "feeder", 3)),
            led_rest=Vec3(*yamlio.get_vector(st, "led_rest", 3)),
            safe_height=yamlio.get(st, "safe_height", float),
        )
