"""The behaviours a loaded tree is made of beyond plain py_trees ones, and what the loader tells about them.

The tick log and ``pinsert show`` read trees through this module; they never need the loader.
"""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from pinsert.base.errors import Location

__all__ = ["ForEach", "Guard", "LoadedTree", "NodeInfo", "Placeholder", "Timeout"]

# --------------------------------------------------------------------------------------------
# Decorators that need more than py_trees gives
# --------------------------------------------------------------------------------------------


class Timeout(py_trees.decorators.Timeout):
    """py_trees' Timeout, measured on the tree's clock (``setup(clock=...)``) instead of wall time.

    Args:
        name: The decorator's name.
        child: The decorated behaviour.
        duration: Seconds (of the tree's clock) the child may run.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, duration: float = 5.0) -> None:
        super().__init__(name=name, child=child, duration=duration)
        self.clock: Any = None

    def setup(self, **kwargs: Any) -> None:
        """Take the clock from ``clock=`` (or the cell's)."""
        clock = kwargs.get("clock")
        if clock is None and kwargs.get("cell") is not None:
            clock = getattr(kwargs["cell"], "clock", None)
        if clock is not None:
            self.clock = clock

    def _now(self) -> float:
        return float(self.clock.now()) if self.clock is not None else time.monotonic()

    def initialise(self) -> None:
        """Start the timer on the tree's clock."""
        self.finish_time = self._now() + self.duration
        self.feedback_message = ""

    def tick_needed(self) -> bool:
        """Only once the time is up: until then the decorator passes its child's status on.

        (Its feedback message, the time left, is then not rewritten: a tick log of a run with
        skipped ticks shows it as of the last tick.)
        """
        return self._now() > self.finish_time

    def update(self) -> Status:
        """As py_trees' Timeout.update, on the tree's clock."""
        now = self._now()
        if self.decorated.status == Status.RUNNING and now > self.finish_time:
            self.feedback_message = f"timed out after {self.duration:g} s"
            self.decorated.stop(Status.INVALID)
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{self.finish_time - now:.3f} s left"
        else:
            self.feedback_message = "child finished before the timeout"
        return self.decorated.status


class Guard(py_trees.composites.Sequence):
    """A condition that pre-empts its child as soon as it stops holding.

    py_trees' :class:`~py_trees.decorators.EternalGuard` takes a Python callable, which a
    tree file cannot (and must not) contain; this is py_trees' documented alternative, a
    sequence without memory: the condition is ticked before every tick of the child, and when
    it fails the running child is stopped (its ``terminate(INVALID)`` runs) and the guard fails.

    Args:
        name: The guard's name.
        condition: A behaviour that succeeds while the child may run.
        child: The guarded behaviour.
    """

    def __init__(self, name: str, condition: py_trees.behaviour.Behaviour, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name=name, memory=False, children=[condition, child])


class ForEach(py_trees.decorators.ForEach):
    """py_trees' ForEach, except that an empty list succeeds without ticking the child.

    Args:
        name: The decorator's name.
        child: Run once per item, until it fails.
        source_key: Absolute blackboard key of the list.
        target_key: Absolute blackboard key each item is written to before the child runs.
    """

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """As py_trees' Decorator.tick, but nothing to iterate over is an immediate success."""
        if self.status != Status.RUNNING:
            self.initialise()
            if self._current_item is None:
                self.stop(Status.SUCCESS)
                yield self
                return
        yield from self.decorated.tick()
        new_status = self.update()
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self


class Placeholder(py_trees.behaviour.Behaviour):
    """Stands in for a skill whose parameters are only known once the caller gives inputs."""

    def update(self) -> Status:
        """Never ticked: a placeholder only exists in a tree that is validated, not run."""
        return Status.INVALID


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass
class NodeInfo:
    """What the loader knows about one built node (for the tick log and ``pinsert show``)."""

    kind: str
    """``sequence``, ``retry``, ``skill:wait``, ..."""
    location: Location
    subtree: str = ""
    """The subtree instance's namespace the node belongs to (``/`` for the main tree)."""


@dataclass
class LoadedTree:
    """A tree built from a file and checked.

    Attributes:
        root: The root behaviour.
        path: The file it was read from.
        inputs: The tree inputs, as supplied or defaulted.
        node_count: How many behaviours the tree has.
        nodes: Per behaviour id, its kind and where it was written.
        keys: Each blackboard key the tree wires, with its type.
    """

    root: py_trees.behaviour.Behaviour
    path: Path
    inputs: dict[str, Any]
    node_count: int
    nodes: dict[uuid.UUID, NodeInfo] = field(default_factory=dict)
    keys: dict[str, Any] = field(default_factory=dict)

    def behaviours(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """Every behaviour, depth first."""
        return self.root.iterate()
