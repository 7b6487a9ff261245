"""Fake stations: the connector fixture and the pin feeder."""

from __future__ import annotations

from pinsert.base.clock import Clock, SimClock
from pinsert.hal.interfaces import (
    FixtureState,
    StationPoses,
    Stations,
    Vec3,
)
from pinsert.hal.mock.recording import _EPS, MockDevice, recorded
from pinsert.perception.connector import find_connector

__all__ = ["DEFAULT_POSES", "MockStations"]


DEFAULT_POSES = StationPoses(
    fixture=Vec3(0.0, 0.0, 0.0),
    feeder=Vec3(60.0, 40.0, -40.0),
    led_rest=Vec3(-60.0, 40.0, -40.0),
    safe_height=60.0,
)
"""Station poses of the mock cell when none are given (those of ``configs/cells/mock.yaml``)."""


class MockStations(MockDevice, Stations):
    """Fake stations: the fixture is LOADING for ``load_time``, the feeder presents a pin after ``feed_time``.

    Args:
        name: Device name.
        clock: The cell's clock.
        poses: The taught station poses.
        load_time: Seconds to place a connector.
        feed_time: Seconds to present a pin.
    """

    QUERIES = frozenset({"poses", "fixture_state", "pin_ready"})

    def __init__(
        self,
        name: str = "stations",
        clock: Clock | None = None,
        *,
        poses: StationPoses = DEFAULT_POSES,
        load_time: float = 0.5,
        feed_time: float = 0.2,
    ) -> None:
        super().__init__(name, clock or SimClock())
        self._poses = poses
        self.load_time = float(load_time)
        self.feed_time = float(feed_time)
        self._loaded_at: float | None = None
        self.connector: str | None = None
        self._pin_at: float | None = None
        self.pin_type: str | None = None
        self._connector_missing = False
        self._feeder_empty = False

    @recorded
    def poses(self) -> StationPoses:
        """The taught positions of the stations."""
        return self._poses

    @recorded
    def load_connector(self, connector: str) -> None:
        """Start placing a connector of type ``connector``.

        Raises:
            ConfigError: ``connector`` names no connector type or layout file (as on the
                simulated cell: :func:`pinsert.perception.connector.find_connector`).
        """
        find_connector(connector)
        self.connector = connector
        self._loaded_at = self.clock.now() + self.load_time

    @recorded
    def fixture_state(self) -> FixtureState:
        """EMPTY, LOADING, LOADED (EMPTY after loading when scripted missing)."""
        if self._loaded_at is None:
            return FixtureState.EMPTY
        if self.clock.now() < self._loaded_at - _EPS:
            return FixtureState.LOADING
        return FixtureState.EMPTY if self._connector_missing else FixtureState.LOADED

    @recorded
    def present_pin(self, pin_type: str) -> None:
        """Ask the feeder for a pin of ``pin_type``."""
        self.pin_type = pin_type
        self._pin_at = self.clock.now() + self.feed_time

    @recorded
    def pin_ready(self) -> bool:
        """Whether a presented pin waits at the feeder (never, when scripted empty)."""
        if self._feeder_empty or self._pin_at is None:
            return False
        return self.clock.now() >= self._pin_at - _EPS

    def take_pin(self) -> None:
        """Test helper: the pin was picked up (pin_ready() turns False)."""
        self._pin_at = None

    def script_connector_missing(self, missing: bool = True) -> None:
        """Loading ends with an EMPTY fixture (the connector never arrived)."""
        self._connector_missing = missing

    def script_feeder_empty(self, empty: bool = True) -> None:
        """The feeder never presents a pin."""
        self._feeder_empty = empty
