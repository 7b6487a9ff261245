"""The data-flow check, once the whole tree is built: every key read is written first, with one type.

An access inside a subtree to a key that the subtree's caller spelled (``remap: {port:
"{key}"}``, or ``autoremap``) is reported at the caller's line, where the mistake can be
fixed, and each mistake once however many nodes of the subtree (and of its own subtrees)
read the key.
"""

from __future__ import annotations

from collections.abc import Callable

from pinsert.base.errors import Location
from pinsert.base.yamlio import did_you_mean
from pinsert.bt.loader.model import Access, Context
from pinsert.bt.loader.porttypes import compatible, type_name

_Report = Callable[[str, str, Location, str], None]
"""``report(what, key, where, message)``: report a mistake (``what`` about ``key``) once per place."""


def _at(a: Access) -> tuple[Location, str, str]:
    """Where to report an access, who to name there, and (when that is a caller's remap) who accessed the key."""
    if a.origin is None or a.origin.location == a.location:
        return a.location, a.who, ""
    return a.origin.location, a.origin.who, f"{a.who} at {a.location}"


class DataFlow(Context):
    """Checks the reads and writes recorded while building."""

    def check_data_flow(self) -> None:
        """Report type clashes between writers and readers, and reads that nothing writes first."""
        seen: set[tuple[str, str, Location]] = set()

        def report(what: str, key: str, where: Location, message: str) -> None:
            if (what, key, where) not in seen:
                seen.add((what, key, where))
                self.error(message, where)

        for key, writes in self.writers.items():
            first = writes[0]
            floc, fwho, _ = _at(first)
            for w in writes[1:]:
                if not (compatible(w.type, first.type) and compatible(first.type, w.type)):
                    where, who, via = _at(w)
                    via = f" ({via})" if via else ""
                    report(
                        "written",
                        key,
                        where,
                        f"blackboard key '{key}' is written as {type_name(w.type)} by {who}{via}, but as "
                        f"{type_name(first.type)} by {fwho} at {floc}",
                    )
        for key, reads in self.readers.items():
            writes = self.writers.get(key, [])
            for r in reads:
                self.check_read(key, r, writes, report)

    def check_read(self, key: str, r: Access, writes: list[Access], report: _Report) -> None:
        """The checks of one read of ``key``."""
        where, who, via = _at(r)
        for w in writes:
            if not compatible(w.type, r.type):
                wloc, wwho, _ = _at(w)
                report(
                    "type",
                    key,
                    where,
                    f"blackboard key '{key}' is read as {type_name(r.type)} by {who}"
                    + (f" ({via})" if via else "")
                    + f", but written as {type_name(w.type)} by {wwho} at {wloc}",
                )
                break
        if not r.required:
            return
        writes = [w for w in writes if not w.declared]
        if not writes:
            hint = self.key_hint(key)
            if via:
                message = (
                    f"{who} is wired to '{key}', which nothing in the tree writes and no tree input supplies{hint}; "
                    f"{via} reads it"
                )
            else:
                message = f"{who} reads '{key}', but nothing in the tree writes it and no tree input supplies it{hint}"
            report("unwritten", key, where, message)
        elif all(w.order >= r.order for w in writes):
            first = min(writes, key=lambda w: w.order)
            hint = self.key_hint(key)
            if via:
                message = (
                    f"{who} is wired to '{key}', which {via} reads before anything writes it (first written by "
                    f"{first.who} at {first.location}){hint}"
                )
            else:
                message = (
                    f"{who} reads '{key}' before anything writes it (first written by {first.who} at {first.location})"
                )
            report("early", key, where, message)

    def key_hint(self, key: str) -> str:
        """A did-you-mean among the other keys written in the namespace of ``key``."""
        namespace, _, name = key.rpartition("/")
        written = [k.rpartition("/")[2] for k in self.writers if k.rpartition("/")[0] == namespace and k != key]
        return did_you_mean(name, written)
