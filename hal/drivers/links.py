"""Device links: how a driver reaches a device that is not behind a real port.

A driver that can talk to an emulator (``grbl://emulator/NAME``, a CAN channel with
``backends.canforce.emulator``) asks this registry for a *link factory* by name; the package
that provides the emulator registers the factory under the entry point group
``pinsert.hal.links``::

    [project.entry-points."pinsert.hal.links"]
    grbl = "pinsert.hal.emulators.grbl_link:open_link"
    canforce = "pinsert.hal.emulators.force_emulator:open_link"

so a driver never imports an emulator (emulators may import drivers). What a factory takes
and returns is the driver's business (see :class:`~pinsert.hal.drivers.grbl_backend.GrblLink`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pinsert.base.errors import ConfigError
from pinsert.base.registry import Registry, RegistryError
from pinsert.base.schema import Boolean, Field, Integer, Number, Section
from pinsert.hal.cellconfig import DeviceUrl

LINKS: Registry[Callable[..., Any]] = Registry("device link", group="pinsert.hal.links")
"""Link name (``grbl``, ``canforce``) -> factory; filled from the ``pinsert.hal.links`` entry points."""


def link_factory(name: str, where: DeviceUrl | None = None) -> Callable[..., Any]:
    """The link factory registered as ``name``.

    Raises:
        ConfigError: nothing is registered as ``name`` (at the device string when given), or
            it failed to import.
    """
    try:
        return LINKS.get(name)
    except RegistryError as exc:
        msg = (f"{exc} (device links come from the 'pinsert.hal.links' entry points: is pinsert installed, "
               f"'pip install -e .'?)")
        raise (where.error(msg) if where is not None else ConfigError(msg)) from None


def url_option(url: DeviceUrl, options: Section, name: str, field: Field | None = None) -> Any:
    """Read the device-string option ``name`` through its declaration in ``options``.

    A driver declares its options once (a :class:`~pinsert.base.schema.Section`, which the
    docs print too) and reads each here: an absent option gives the declared default (None
    for :data:`~pinsert.base.schema.OPTIONAL`); a number must be finite and within its
    bounds, a string one of its choices. ``field`` overrides the declaration (a bound known
    only at open, such as the cell's ``safety.max_device_timeout_s``). Every mistake is a
    ConfigError at the device string.
    """
    decl = field if field is not None else options.fields[name]
    try:
        if name not in url.query:
            return decl.absent(url.location, name)
        if isinstance(decl, Integer):
            return decl.read(url.option(name, int), url.location, name)
        if isinstance(decl, Number):
            return decl.check(url.option(name, float), url.location, name)
        if isinstance(decl, Boolean):
            return url.option(name, bool)
        return decl.read(url.option(name, str), url.location, name)
    except ConfigError as exc:
        if exc.message.startswith("option ") or exc.message.startswith("missing option"):
            raise
        raise url.error(f"option {exc.message}") from None
