"""One error hierarchy for all of pinsert.

Every error a user can cause or a device can raise derives from :class:`PinsertError`.
Where a built-in exception means the same thing, the pinsert error also derives from it
(as python-can does), so callers may catch either: a :class:`DeviceTimeout` is also a
:class:`TimeoutError`, a :class:`ConfigError` is also a :class:`ValueError`.
"""

from __future__ import annotations

from dataclasses import dataclass


class PinsertError(Exception):
    """Root of every error pinsert raises on purpose."""


@dataclass(frozen=True)
class Location:
    """Where in a configuration file something is (1-based line and column)."""

    file: str
    line: int = 0
    col: int = 0

    def __str__(self) -> str:
        if self.line <= 0:
            return self.file
        return f"{self.file}:{self.line}:{max(self.col, 1)}"


class ConfigError(PinsertError, ValueError):
    """A configuration or tree file is wrong; carries one or more located messages.

    Args:
        message: What is wrong and what was expected.
        location: Where it is, when known.
    """

    def __init__(self, message: str, location: Location | None = None) -> None:
        self.message = message
        self.location = location
        self.errors: list[ConfigError] = [self]
        super().__init__(str(self))

    def __str__(self) -> str:
        if self.location is None:
            return self.message
        return f"{self.location}: {self.message}"

    @classmethod
    def collect(cls, errors: list[ConfigError]) -> ConfigError:
        """Bundle several errors into one (its ``errors`` lists them all)."""
        if len(errors) == 1:
            return errors[0]
        bundle = cls("\n".join(str(e) for e in errors))
        bundle.errors = list(errors)
        return bundle


class HalError(PinsertError):
    """A device of the cell failed. ``device`` names it."""

    def __init__(self, device: str, message: str) -> None:
        self.device = device
        super().__init__(f"{device}: {message}")


class DeviceTimeout(HalError, TimeoutError):
    """A device did not answer, or its data is older than allowed."""


class DeviceFault(HalError):
    """A device reported a fault or behaves outside its specification."""


class DeviceNotFound(HalError, LookupError):
    """A device the cell needs is absent or cannot be opened."""


class SafetyStop(HalError):
    """Motion was stopped by a safety rule (force limit, travel limit, e-stop)."""
