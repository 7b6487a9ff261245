"""Substitution rules: test a tree's recovery logic without a cell, by replacing skills with doubles.

BehaviorTree.CPP 4 lets a test replace nodes, matched by name or path, with test doubles
(``factory.loadSubstitutionRuleFromJSON``). This is the same for pinsert trees. A rules file::

    pinsert_substitutions: 1
    doubles:
      no_pin:                                # each start of the node takes the next step;
        - {status: FAILURE, message: "no beam was cut", ticks: 2}
        - {status: SUCCESS}                  # the last step repeats
      ok: {status: SUCCESS}                  # one step
    rules:                                   # per node, the first rule that matches wins
      - {match: "*/Acquire/*/acquire_pin", double: no_pin}
      - {match: "led_touch", real: true}     # keep the real skill (on --cell mock, the mocked HAL)
    default: ok                              # every other skill that needs a cell succeeds at once

A node's **path** is the names from the root down, joined by ``/`` (``Harness/Every wire/Wire/
Insert or skip/Insert/Insert pin/Acquire/Acquire or put back/acquire/acquire_pin``), the names
``pinsert show`` prints. A pattern is an :mod:`fnmatch` glob (``*`` matches any text, ``/``
included): a pattern without ``/`` matches a skill's name or its registered skill id, a
pattern with ``/`` matches its whole path. Only skills are substituted; composites and
decorators are the logic under test. ``default`` names the double of every skill that needs
a cell (a :class:`~pinsert.skills.base.CellSkill`) and matches no rule; the skills that are
tree logic (``fail``, ``succeed``, ``wait``, ``record_inserted``...) stay real unless a rule
names them.

A step: ``status`` (``SUCCESS`` or ``FAILURE``), ``ticks`` (it stays RUNNING until its
``ticks``-th tick, default 1), ``message`` (its feedback; logged as an error when it fails, as
a skill's failure is), ``outputs`` (values written to the skill's own output ports when the
step ends, checked against the ports' types). A rule may add ``times: N``: the double plays
only the node's first N starts, then the real skill runs.

The substituted node keeps its name, id, parameters and port wiring (its class becomes a
subclass of the real one, ``Double[AcquirePin]``), so the tick log, ``pinsert show`` and
``pinsert graph`` see the same tree. A double needs no cell: a tree whose every cell skill is
substituted runs with ``--no-cell``. :func:`run_substituted` runs a tree with rules in one call,
for tests; ``pinsert run TREE --substitute RULES.yaml`` does it from the command line.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import logging
import types
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from pinsert.base import yamlio
from pinsert.base.errors import ConfigError, Location
from pinsert.base.schema import OPTIONAL, Boolean, Integer, ListOf, MapOf, Raw, Schema, Section, String, Values
from pinsert.bt.loader.porttypes import check_value, type_name
from pinsert.bt.nodes import LoadedTree
from pinsert.bt.skill import Skill

__all__ = [
    "SUBSTITUTIONS",
    "Activation",
    "Rules",
    "Step",
    "SubstitutedRun",
    "apply",
    "describe",
    "load_rules",
    "node_paths",
    "rules_from",
    "run_substituted",
]

log = logging.getLogger(__name__)

SPEC = 1
"""The rules file format version (``pinsert_substitutions``)."""

_STEP = Section(
    {
        "status": String("SUCCESS", choices=("SUCCESS", "FAILURE"), doc="how the step ends"),
        "ticks": Integer(1, min=1, max=10_000_000, doc="the step stays RUNNING until its ticks-th tick"),
        "message": String("", doc="the double's feedback; logged as an error when the step fails"),
        "outputs": MapOf(Raw(kinds=()), {}, key_name="PORT",
                         doc="values written to the skill's output ports when the step ends"),
    },
    title="a step",
    doc="one start of the substituted node",
)

_RULE = Section(
    {
        "match": String(doc="a glob over the node's path (with /), or its name or skill id (without /)"),
        "double": String(OPTIONAL, doc="the name of a double in 'doubles'"),
        "real": Boolean(False, doc="keep the real skill (it runs on the run's cell, e.g. --cell mock)"),
        "times": Integer(OPTIONAL, min=1, max=1_000_000,
                         doc="the double plays the node's first N starts only, then the real skill runs"),
    },
    title="a rule",
)

SUBSTITUTIONS = Schema(
    "substitutions",
    Section(
        {
            "pinsert_substitutions": Integer(doc=f"marks a substitution rules file; the format version ({SPEC})"),
            "doubles": MapOf(Raw(kinds=(yamlio.LocDict, yamlio.LocList), type_name="a step or a list of steps"),
                             {}, doc="named doubles: a step, or a list of steps (one per start of the node)"),
            "rules": ListOf(_RULE, default=(), doc="the rules, in order: a node takes the first that matches"),
            "default": String(OPTIONAL, doc="the double every skill that needs a cell plays when no rule "
                                            "matches it (logic skills such as fail and wait stay real)"),
        },
        title="a substitution rules file",
    ),
    doc="Substitution rules (``pinsert run TREE --substitute RULES.yaml``, "
        ":func:`pinsert.bt.substitute.run_substituted`): skills replaced by scripted doubles.",
)
"""The rules file format."""


@dataclasses.dataclass(frozen=True)
class Step:
    """One start of a double: how long it runs, how it ends, what it writes."""

    status: Status = Status.SUCCESS
    ticks: int = 1
    message: str = ""
    outputs: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    where: Location | None = None


@dataclasses.dataclass(frozen=True)
class Rule:
    """One rule: nodes matching ``match`` play ``steps`` (or stay real)."""

    match: str
    steps: tuple[Step, ...] = ()
    real: bool = False
    times: int | None = None
    where: Location | None = None

    def matches(self, path: str, name: str, skill_id: str) -> bool:
        """Whether the node at ``path`` (its ``name``, its registered ``skill_id``) matches."""
        if "/" in self.match:
            return fnmatch.fnmatchcase(path, self.match)
        return fnmatch.fnmatchcase(name, self.match) or fnmatch.fnmatchcase(skill_id, self.match)


@dataclasses.dataclass(frozen=True)
class Activation:
    """One start of a substituted node, as it ended."""

    path: str
    start_tick: int
    status: str
    """``SUCCESS``, ``FAILURE``, ``RUNNING`` (still running), ``INVALID`` (halted) or ``REAL``."""
    message: str = ""


@dataclasses.dataclass
class Rules:
    """Loaded rules, and what the doubles did once applied (for a test's assertions)."""

    rules: list[Rule]
    source: str = "<rules>"
    default: Rule | None = None
    """The double of every cell skill no rule matches (None: they stay real)."""
    activations: list[Activation] = dataclasses.field(default_factory=list)
    substituted: dict[str, Rule] = dataclasses.field(default_factory=dict)
    """Path of each substituted (or kept real) skill -> the rule that took it."""
    tick: int = 0
    """The tick being run (kept by :meth:`pre_tick`; activations record it)."""

    def pre_tick(self, runner: Any) -> None:
        """A Runner pre-tick handler that keeps :attr:`tick` (install it to have ticks in activations)."""
        self.tick = runner.ticks + 1

    def starts(self, pattern: str) -> list[Activation]:
        """The activations of the nodes whose path matches ``pattern`` (a glob; ``*`` spans ``/``)."""
        return [a for a in self.activations if fnmatch.fnmatchcase(a.path, pattern)]

    def count(self, pattern: str) -> int:
        """How many times nodes matching ``pattern`` started."""
        return len(self.starts(pattern))


def load_rules(path: str | Path) -> Rules:
    """Read a rules file.

    Raises:
        ConfigError: at FILE:LINE:COL, for any mistake in the file.
    """
    values = SUBSTITUTIONS.load(path)
    return _rules(values, str(path))


def rules_from(data: Mapping[str, Any] | str, source: str = "<rules>") -> Rules:
    """Rules from a mapping (as a test writes them) or YAML text, checked as a file is.

    Raises:
        ConfigError: for any mistake, located in the YAML text (or in ``source``).
    """
    if isinstance(data, str):
        d = yamlio.loads(data, source)
    else:
        d = yamlio.to_locdict({"pinsert_substitutions": SPEC, **data}, Location(source))
    if not isinstance(d, yamlio.LocDict):
        raise ConfigError(f"substitution rules must be a mapping, got {yamlio.kind(d)}", Location(source))
    return _rules(SUBSTITUTIONS.read(d, source), source)


def _rules(values: Values, source: str) -> Rules:
    if values.pinsert_substitutions != SPEC:
        raise ConfigError(f"unsupported substitution rules format {values.pinsert_substitutions}; this pinsert "
                          f"reads pinsert_substitutions: {SPEC}", values.where("pinsert_substitutions"))
    doubles: dict[str, tuple[Step, ...]] = {}
    raw_doubles = values.doubles
    for name, raw in raw_doubles.items():
        items = raw if isinstance(raw, list) else [raw]
        if not items:
            raise ConfigError(f"double '{name}' has no steps", _where(raw, values.where("doubles")))
        doubles[name] = tuple(_step(item, f"doubles.{name}") for item in items)
    if values.default is not None and values.default not in doubles:
        raise ConfigError(f"no double named '{values.default}'{yamlio.did_you_mean(values.default, doubles)}; "
                          f"defined: {', '.join(sorted(doubles)) or 'none'}", values.where("default"))
    if not values.rules and values.default is None:
        raise ConfigError("substitution rules need 'rules' or a 'default' double", values.where())
    rules: list[Rule] = []
    for r in values.rules:
        where = r.where("match")
        if r.real and r.double is not None:
            raise ConfigError("a rule takes either 'double' or 'real: true', not both", where)
        if not r.real and r.double is None:
            raise ConfigError("a rule needs 'double: NAME' (a double in 'doubles') or 'real: true'", where)
        if r.double is not None and r.double not in doubles:
            raise ConfigError(f"no double named '{r.double}'{yamlio.did_you_mean(r.double, doubles)}; "
                              f"defined: {', '.join(sorted(doubles)) or 'none'}", r.where("double"))
        if r.real and r.times is not None:
            raise ConfigError("'times' counts a double's starts: a real rule takes none", r.where("times"))
        rules.append(Rule(match=r.match, steps=doubles.get(r.double or "", ()), real=r.real, times=r.times,
                          where=where))
    default = None if values.default is None else Rule(match="(default)", steps=doubles[values.default],
                                                       where=values.where("default"))
    return Rules(rules=rules, source=source, default=default)


def _where(value: Any, default: Location) -> Location:
    return value.where() if isinstance(value, yamlio.LocDict | yamlio.LocList) else default


def _step(raw: Any, label: str) -> Step:
    if not isinstance(raw, yamlio.LocDict):
        raise ConfigError(f"'{label}' must be a step (a mapping: status, ticks, message, outputs), "
                          f"got {yamlio.kind(raw)}", _where(raw, Location("<rules>")))
    v = _STEP.read(raw, raw.where(), label)
    return Step(status=Status.SUCCESS if v.status == "SUCCESS" else Status.FAILURE, ticks=v.ticks,
                message=v.message, outputs=dict(v.outputs), where=raw.where())


# --------------------------------------------------------------------------------------------
# Applying rules to a tree
# --------------------------------------------------------------------------------------------


def node_paths(root: py_trees.behaviour.Behaviour) -> Iterator[tuple[str, py_trees.behaviour.Behaviour]]:
    """Every behaviour with its path (names from the root, joined by ``/``), depth first."""
    stack: list[tuple[str, py_trees.behaviour.Behaviour]] = [(root.name, root)]
    while stack:
        path, node = stack.pop()
        yield path, node
        stack.extend((f"{path}/{c.name}", c) for c in reversed(list(node.children)))


def apply(tree: LoadedTree, rules: Rules) -> Rules:
    """Substitute the tree's skills by the rules (in place); returns ``rules``, which records the starts.

    Raises:
        ConfigError: at the rule, a rule that matches no skill of the tree (a typo in a pattern
            would otherwise test nothing), or a step's outputs that name no output port of a
            skill it matched, or hold a value of the wrong type.
    """
    used: set[int] = set()
    for path, node in node_paths(tree.root):
        if not isinstance(node, Skill):
            continue
        info = tree.nodes.get(node.id)
        skill_id = info.kind.removeprefix("skill:") if info is not None else type(node).__name__
        for i, rule in enumerate(rules.rules):
            if rule.matches(path, node.name, skill_id):
                used.add(i)
                rules.substituted[path] = rule
                if not rule.real:
                    _check_outputs(rule, node, skill_id)
                    _substitute(node, rule, path, rules)
                break
        else:
            if rules.default is not None and getattr(type(node), "NEEDS_CELL", False):
                rules.substituted[path] = rules.default
                _check_outputs(rules.default, node, skill_id)
                _substitute(node, rules.default, path, rules)
    for i, rule in enumerate(rules.rules):
        if i not in used:
            raise ConfigError(f"rule '{rule.match}' matches no skill of {tree.path} (a pattern without '/' "
                              "matches a name or skill id; with '/', the whole path, e.g. '*/Acquire/*')",
                              rule.where or Location(rules.source))
    return rules


def _check_outputs(rule: Rule, node: Skill, skill_id: str) -> None:
    outs = type(node).output_ports()
    for step in rule.steps:
        for port, value in step.outputs.items():
            where = step.where or rule.where or Location("<rules>")
            if port not in outs:
                listing = ", ".join(outs) or "none"
                raise ConfigError(f"skill '{skill_id}' ({node.name}) has no output port '{port}'"
                                  f"{yamlio.did_you_mean(port, outs)}; its outputs: {listing}", where)
            ok, _ = check_value(value, outs[port].data_type)
            if not ok:
                raise ConfigError(f"output '{port}' of skill '{skill_id}' takes {type_name(outs[port].data_type)}, "
                                  f"got {yamlio.kind(value)} {value!r}", where)


_DOUBLE_CLASSES: dict[type, type] = {}


def _double_class(cls: type) -> type:
    """A subclass of the skill class ``cls`` whose lifecycle plays the node's rule (cached per class)."""
    if cls not in _DOUBLE_CLASSES:
        body = {"NEEDS_CELL": False, "setup": _Double.setup, "initialise": _Double.initialise,
                "update": _Double.update, "terminate": _Double.terminate, "__module__": __name__,
                "__doc__": f"A test double standing in for {cls.__name__} (substitution rules)."}
        _DOUBLE_CLASSES[cls] = types.new_class(f"Double[{cls.__name__}]", (cls,), {"register": False},
                                               lambda ns: ns.update(body))
    return _DOUBLE_CLASSES[cls]


@dataclasses.dataclass
class _State:
    rule: Rule
    path: str
    record: Rules
    real: Any
    starts: int = 0
    step: Step | None = None
    ticks: int = 0
    playing_real: bool = False
    activation: int = -1
    tick_source: Any = None


class _Double:
    """The lifecycle methods of a double (bound into each ``Double[...]`` class)."""

    _pinsert_double: _State

    def setup(self: Any, **kwargs: Any) -> None:
        st: _State = self._pinsert_double
        Skill.setup(self, **kwargs)
        if st.rule.times is not None and kwargs.get("cell") is not None:
            st.real.setup(self, **kwargs)  # the real skill may play the later starts

    def initialise(self: Any) -> None:
        st: _State = self._pinsert_double
        st.starts += 1
        st.ticks = 0
        tick = st.record.tick
        st.playing_real = st.rule.times is not None and st.starts > st.rule.times
        if st.playing_real:
            st.record.activations.append(Activation(st.path, tick, "REAL"))
            st.real.initialise(self)
            return
        st.step = st.rule.steps[min(st.starts, len(st.rule.steps)) - 1]
        st.activation = len(st.record.activations)
        st.record.activations.append(Activation(st.path, tick, "RUNNING", st.step.message))
        self.feedback_message = ""

    def update(self: Any) -> Status:
        st: _State = self._pinsert_double
        if st.playing_real:
            return Status(st.real.update(self))
        assert st.step is not None
        st.ticks += 1
        if st.ticks < st.step.ticks:
            self.feedback_message = f"double: {st.step.ticks - st.ticks} ticks to go"
            return Status.RUNNING
        for port, value in st.step.outputs.items():
            self.set_output(port, check_value(value, type(self).output_ports()[port].data_type)[1])
        self.feedback_message = st.step.message or f"double: {st.step.status.value}"
        if st.step.status == Status.FAILURE:
            logging.getLogger(f"pinsert.skills.{st.real.__name__}").error(
                "%s failed: %s", self.name, st.step.message or "(a double's scripted failure)")
        return st.step.status

    def terminate(self: Any, new_status: Status) -> None:
        st: _State = self._pinsert_double
        if st.playing_real:
            st.real.terminate(self, new_status)
            return
        if 0 <= st.activation < len(st.record.activations):
            a = st.record.activations[st.activation]
            st.record.activations[st.activation] = dataclasses.replace(a, status=new_status.value)


def _substitute(node: Skill, rule: Rule, path: str, record: Rules) -> None:
    real = type(node)
    node._pinsert_double = _State(rule=rule, path=path, record=record, real=real)  # type: ignore[attr-defined]
    node.__class__ = _double_class(real)


# --------------------------------------------------------------------------------------------
# Running a tree with rules, for tests
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class SubstitutedRun:
    """What :func:`run_substituted` returns: the run's result, and what the doubles did."""

    status: Status
    reason: str
    ticks: int
    rules: Rules
    tree: LoadedTree

    def ran(self, pattern: str) -> bool:
        """Whether any node whose path matches ``pattern`` started (substituted or kept real)."""
        return self.rules.count(pattern) > 0

    def count(self, pattern: str) -> int:
        """How many times nodes whose path matches ``pattern`` started."""
        return self.rules.count(pattern)

    def order(self) -> list[str]:
        """The substituted nodes' paths in the order they started."""
        return [a.path for a in self.rules.activations]


def run_substituted(
    tree_path: str | Path,
    rules: Rules | Mapping[str, Any] | str,
    *,
    inputs: Mapping[str, Any] | None = None,
    cell: Any = None,
    max_ticks: int = 100_000,
    tick_hz: float = 1000.0,
) -> SubstitutedRun:
    """Load ``tree_path``, apply ``rules`` and run it on a simulated clock (no cell unless given).

    ``rules`` is a :class:`Rules`, a mapping (``{"doubles": ..., "rules": [...]}``) or YAML text.
    A tree whose cell skills are all substituted needs no cell; a rule with ``real: true`` on a
    cell skill needs ``cell`` (a mocked HAL cell, :func:`pinsert.hal.mock.make_mock_cell`).

    Raises:
        ConfigError: the tree or the rules are wrong, or a skill that is not substituted needs a cell.
    """
    from pinsert.base.clock import SimClock
    from pinsert.bt.loader import load_tree, refuse_cell_skills
    from pinsert.bt.runner import Runner

    tree = load_tree(tree_path, inputs=dict(inputs or {}))
    applied = apply(tree, rules if isinstance(rules, Rules) else rules_from(rules))
    if cell is None:
        refuse_cell_skills(tree)
    clock = getattr(cell, "clock", None) or SimClock()

    result = Runner(tree.root, clock, tick_hz, cell=cell, max_ticks=max_ticks, pre_tick=[applied.pre_tick],
                    own_cell=False).run()
    return SubstitutedRun(status=result.status, reason=result.reason, ticks=result.ticks, rules=applied, tree=tree)


def describe(rules: Rules) -> Sequence[str]:
    """What the rules did to a tree, a line per rule (the nodes an explicit rule took, by path)."""
    by_rule: dict[int, list[str]] = {}
    for path, rule in rules.substituted.items():
        by_rule.setdefault(id(rule), []).append(path)
    lines = []
    for rule in [*rules.rules, *([rules.default] if rules.default else [])]:
        paths = by_rule.get(id(rule), [])
        what = "kept real" if rule.real else f"{len(rule.steps)}-step double" + (
            f" for the first {rule.times} start(s)" if rule.times else "")
        if rule is rules.default:
            lines.append(f"default ({rule.where}): {what} for {len(paths)} other cell skills")
            continue
        lines.append(f"rule '{rule.match}' ({rule.where}): {what}: " + "; ".join(paths))
    return lines
