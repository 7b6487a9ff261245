"""Port and input types: their names in tree files, how values and wirings are checked against them.

A tree file names a type by a word: a built-in one (``int``, ``float``, ``str``, ``bool``,
``list``, ``dict``, ``any``) or the class name of a type that skills pass to each other
(``Reference``, ``GraspInfo``...). Named types are resolved through :data:`PORT_TYPES`, a
:class:`~pinsert.base.registry.Registry` that is filled from

* the ``pinsert.types`` entry point group (``Name = "package.module:Class"``), and
* the types of the ports that the registered skills declare, learned the first time a tree
  names a type that is not yet known (so a skill package's own types need no extra line).

The framework never imports the skills' modules itself: it asks the skill registry.
"""

from __future__ import annotations

import logging
from typing import Any, Union, get_args, get_origin

from py_trees.ports_utils import is_instance_of_type

from pinsert.base.registry import Registry, RegistryError

log = logging.getLogger(__name__)

TYPE_NAMES: dict[str, Any] = {
    "int": int,
    "float": float,
    "str": str,
    "bool": bool,
    "list": list,
    "dict": dict,
    "any": object,
}
"""Type names usable for tree inputs and subtree ports."""

PORT_TYPES: Registry[Any] = Registry("port type", group="pinsert.types")
"""Type name (as written in tree files) -> the Python type."""
for _name, _type in TYPE_NAMES.items():
    PORT_TYPES.add(_name, _type)

_learned: set[tuple[int, str]] = set()
_ambiguous: dict[str, list[str]] = {}


def _learn_port_types(skills: Registry[Any]) -> None:
    """Add the type of every port of every skill in ``skills`` to :data:`PORT_TYPES`, by class name."""
    for skill in skills.names():
        if (id(skills), skill) in _learned:
            continue
        _learned.add((id(skills), skill))
        try:
            cls = skills.get(skill)
            ports = {**cls.input_ports(), **cls.output_ports()}
        except (RegistryError, AttributeError) as exc:
            log.debug("port types of skill '%s' not learned: %s", skill, exc)
            continue
        for port, info in ports.items():
            t = info.data_type
            if not isinstance(t, type) or get_origin(t) is not None or t.__module__ == "builtins":
                continue
            name = t.__name__
            if name not in PORT_TYPES:
                PORT_TYPES.add(name, t, source=f"port '{port}' of skill '{skill}'")
            elif PORT_TYPES.get(name) is not t:
                first = PORT_TYPES.entry(name)
                _ambiguous.setdefault(name, [f"{first.target} ({first.source})"]).append(
                    f"{t.__module__}:{t.__qualname__} (port '{port}' of skill '{skill}')"
                )


def lookup_type(name: str, skills: Registry[Any]) -> Any:
    """The type a tree file names ``name``.

    Args:
        name: A built-in type name, or a type's class name.
        skills: The skill registry whose ports' types may be named.

    Returns:
        The type.

    Raises:
        RegistryError: when ``name`` names no type (with a did-you-mean), names two different
            types, or its entry point fails to import.
    """
    if name not in PORT_TYPES:
        _learn_port_types(skills)
    if name in _ambiguous:
        raise RegistryError(f"type name '{name}' is ambiguous: {' and '.join(_ambiguous[name])}")
    return PORT_TYPES.get(name)


def type_names(skills: Registry[Any]) -> list[str]:
    """Every type name a tree file may use: the built-in ones first, then the others sorted."""
    _learn_port_types(skills)
    return [*TYPE_NAMES, *sorted(n for n in PORT_TYPES.names() if n not in TYPE_NAMES)]


class Unknown:
    """A tree input value not given (``validate`` without inputs)."""

    def __init__(self, t: Any) -> None:
        self.type = t

    def __repr__(self) -> str:
        return f"<{type_name(self.type)} given at load time>"


def type_name(t: Any) -> str:
    """A short, readable name for a port or input type."""
    if t is object or t is Any:
        return "any"
    if isinstance(t, type) and get_origin(t) is None:
        return t.__name__
    return str(t).replace("typing.", "")


def compatible(written: Any, read: Any) -> bool:
    """Whether a value written as ``written`` may be read by a port of type ``read``."""
    if written in (object, Any) or read in (object, Any) or written == read:
        return True
    r_origin, w_origin = get_origin(read), get_origin(written)
    if r_origin in (Union, getattr(__import__("types"), "UnionType", Union)):
        return any(compatible(written, a) for a in get_args(read))
    if w_origin in (Union, getattr(__import__("types"), "UnionType", Union)):
        return all(compatible(a, read) for a in get_args(written))
    r_base, w_base = r_origin or read, w_origin or written
    if isinstance(r_base, type) and isinstance(w_base, type) and issubclass(w_base, r_base):
        if r_origin is None or w_origin is None:
            return True
        return get_args(read) == get_args(written)
    return False


def check_value(value: Any, t: Any) -> tuple[bool, Any]:
    """Check a YAML value against a type; integers become floats for float. Returns (ok, value)."""
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        return True, float(value)
    if isinstance(value, bool) and t in (int, float):
        return False, value
    try:
        return bool(is_instance_of_type(value, t)), value
    except (NotImplementedError, TypeError):
        return isinstance(value, get_origin(t) or object), value


def type_of(value: Any) -> Any:
    """The type a YAML constant is taken as (for a port that declares none)."""
    for t in (bool, int, float, str, list, dict):
        if isinstance(value, t):
            return t
    return object
