"""Building nodes: the dispatch on a node's kind, composites and decorators.

The built nodes are plain py_trees composites and decorators (and the few of
:mod:`pinsert.bt.nodes`), so a loaded tree ticks exactly as fast as the same tree written
by hand.
"""

from __future__ import annotations

import typing
from typing import Any

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy

from pinsert.base.errors import Location
from pinsert.base.yamlio import LocDict, LocList, did_you_mean, kind
from pinsert.bt.loader.model import COMPOSITES, DECORATORS, KINDS, NODE_KEYS, Scope, key_name
from pinsert.bt.loader.porttypes import Unknown
from pinsert.bt.loader.resources import branch_use, parallel_conflicts
from pinsert.bt.loader.subtrees import SubtreeBuilder
from pinsert.bt.nodes import ForEach, Guard, NodeInfo, Timeout

_POLICIES = "success_on_all, success_on_one or {success_on_selected: [child names]}"


class Builder(SubtreeBuilder):
    """Builds any node of a tree file into py_trees behaviours."""

    def build(
        self, node: Any, loc: Location, scope: Scope, default_name: str = ""
    ) -> py_trees.behaviour.Behaviour | None:
        """Build ``node`` (written at ``loc``) in ``scope``; None after an error."""
        if not isinstance(node, LocDict):
            if isinstance(node, str) and node in self.registry:
                self.error(f"a node must be a mapping; write {{skill: {node}}}", loc)
            else:
                self.error(f"a node must be a mapping with one of: {', '.join(KINDS)}; got {kind(node)}", loc)
            return None
        kinds = [k for k in node if k in KINDS]
        if not kinds:
            first = next((key for key in node if key not in NODE_KEYS), next(iter(node), ""))
            self.error(
                f"unknown node kind '{first}'{did_you_mean(str(first), KINDS)}; a node has one of: {', '.join(KINDS)}",
                node.where(first, value=False) if first else node.where(),
            )
            return None
        if len(kinds) > 1:
            self.error(
                f"a node has exactly one kind, this one has {' and '.join(kinds)}", node.where(kinds[1], value=False)
            )
            return None
        k = kinds[0]
        name = node.get("name", default_name)
        if not isinstance(name, str):
            self.error(f"'name' must be a string, got {kind(name)}", node.where("name"))
            name = ""
        self.order += 1
        order = self.order
        if k in COMPOSITES:
            b = self.build_composite(k, node, name, scope)
        elif k in DECORATORS:
            b = self.build_decorator(k, node, name, scope)
        elif k == "skill":
            b = self.build_skill(node, name, scope, order)
        else:
            b = self.build_subtree(node, name, scope, order)
        if b is not None and b.id not in self.nodes:
            self.nodes[b.id] = NodeInfo(
                k if k != "skill" else f"skill:{node['skill']}", node.where(k, value=False), scope.namespace
            )
        return b

    def build_children(self, node: LocDict, k: str, scope: Scope) -> list[py_trees.behaviour.Behaviour] | None:
        """The built children of a composite; None after an error."""
        children = node[k]
        if not isinstance(children, LocList):
            self.error(f"'{k}' takes the list of its children, got {kind(children)}", node.where(k))
            return None
        if not children:
            self.error(f"'{k}' has no children", node.where(k))
        built = [self.build(c, children.where(i), scope) for i, c in enumerate(children)]
        if any(b is None for b in built):
            return None
        return typing.cast(list[py_trees.behaviour.Behaviour], built)

    def build_composite(self, k: str, node: LocDict, name: str, scope: Scope) -> py_trees.behaviour.Behaviour | None:
        """A sequence, fallback (selector) or parallel, with or without memory."""
        if k == "parallel":
            self.check_node_keys(node, k, ("policy", "synchronise"))
        elif k in ("sequence", "fallback"):
            self.check_node_keys(node, k, ("memory",))
        else:
            self.check_node_keys(node, k, ())
        children = self.build_children(node, k, scope)
        title = name or k.replace("_", " ").title().replace(" ", "")
        memory = True
        if "memory" in node:
            memory = node["memory"]
            if not isinstance(memory, bool):
                self.error(f"'memory' must be true or false, got {kind(memory)}", node.where("memory"))
                memory = True
        if k == "parallel":
            policy = self.parallel_policy(node, children)
            if children is None or policy is None:
                return None
            self.check_parallel_branches(children, node.where(k, value=False))
            return py_trees.composites.Parallel(name=title, policy=policy, children=children)
        if children is None:
            return None
        if k in ("sequence", "reactive_sequence"):
            return py_trees.composites.Sequence(name=title, memory=memory and k == "sequence", children=children)
        return py_trees.composites.Selector(name=title, memory=memory and k == "fallback", children=children)

    def check_parallel_branches(self, children: list[py_trees.behaviour.Behaviour], loc: Location) -> None:
        """An error for each pair of the parallel's branches that command a common resource (:mod:`.resources`)."""
        uses = [branch_use(c, self.nodes, self.skill_classes) for c in children]
        for message in parallel_conflicts(uses):
            self.error(message, loc)

    def parallel_policy(
        self, node: LocDict, children: list[py_trees.behaviour.Behaviour] | None
    ) -> ParallelPolicy.Base | None:
        """The parallel's policy, from ``policy`` and ``synchronise``."""
        raw = node.get("policy", "success_on_all")
        sync = node.get("synchronise", None)
        if sync is not None and not isinstance(sync, bool):
            self.error(f"'synchronise' must be true or false, got {kind(sync)}", node.where("synchronise"))
            return None
        if raw == "success_on_all":
            return ParallelPolicy.SuccessOnAll(synchronise=True if sync is None else sync)
        if raw == "success_on_one":
            if sync:
                self.error(
                    "'synchronise' applies to success_on_all and success_on_selected only", node.where("synchronise")
                )
            return ParallelPolicy.SuccessOnOne()
        if isinstance(raw, LocDict) and list(raw) == ["success_on_selected"]:
            names = raw["success_on_selected"]
            if not isinstance(names, LocList) or not names or not all(isinstance(n, str) for n in names):
                self.error("success_on_selected takes a list of child names", raw.where("success_on_selected"))
                return None
            if children is None:
                return None
            by_name = {c.name: c for c in children}
            chosen = []
            for i, n in enumerate(names):
                if n not in by_name:
                    self.error(f"no child named '{n}' in this parallel{did_you_mean(n, by_name)}", names.where(i))
                    return None
                chosen.append(by_name[n])
            return ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=True if sync is None else sync)
        shown = raw if isinstance(raw, str) else kind(raw)
        hint = did_you_mean(shown, ("success_on_all", "success_on_one", "success_on_selected"))
        self.error(f"unknown parallel policy '{shown}'{hint}; expected {_POLICIES}", node.where("policy"))
        return None

    def build_decorator(self, k: str, node: LocDict, name: str, scope: Scope) -> py_trees.behaviour.Behaviour | None:
        """A decorator around its ``child``, with the argument of its kind key."""
        self.check_node_keys(node, k, ("child",))
        title = name or k.replace("_", " ").title().replace(" ", "")
        if "child" not in node:
            self.error(f"'{k}' needs a 'child' node", node.where(k, value=False))
            return None
        arg_loc = node.where(k)
        if k == "guard":
            condition = self.build(node[k], arg_loc, scope)
            child = self.build(node["child"], node.where("child"), scope)
            if condition is None or child is None:
                return None
            return Guard(name=title, condition=condition, child=child)
        if k == "for_each":
            return self.build_for_each(node, title, scope)
        arg = node[k]
        ok, arg = self.load_time_value(arg, scope, arg_loc, f"'{k}'")
        child = self.build(node["child"], node.where("child"), scope)
        if not ok or child is None:
            return None
        unknown = isinstance(arg, Unknown)
        if k in ("retry", "repeat"):
            if unknown:
                arg = 1
            low = 0 if k == "retry" else -1
            if not isinstance(arg, int) or isinstance(arg, bool) or arg < low or (k == "repeat" and arg == 0):
                what = (
                    "the number of retries after a failure (an integer >= 0)"
                    if k == "retry"
                    else "the number of successes (an integer >= 1, or -1 for ever)"
                )
                self.error(f"'{k}' takes {what}, got {arg!r}", arg_loc)
                return None
            if k == "retry":
                return py_trees.decorators.Retry(name=title, child=child, num_failures=arg + 1)
            if arg == -1:
                return py_trees.decorators.SuccessIsRunning(name=title, child=child)
            return py_trees.decorators.Repeat(name=title, child=child, num_success=arg)
        if k == "timeout":
            if unknown:
                arg = 1.0
            if isinstance(arg, bool) or not isinstance(arg, int | float) or not 0 < arg < float("inf"):
                self.error(f"'timeout' takes the time limit in seconds (a finite number > 0), got {arg!r}", arg_loc)
                return None
            return Timeout(name=title, child=child, duration=float(arg))
        if k == "run_once":
            policies = {
                None: OneShotPolicy.ON_COMPLETION,
                "on_completion": OneShotPolicy.ON_COMPLETION,
                "on_success": OneShotPolicy.ON_SUCCESSFUL_COMPLETION,
            }
            if arg not in policies:
                self.error(f"'run_once' takes nothing, on_completion or on_success, got {arg!r}", arg_loc)
                return None
            return py_trees.decorators.OneShot(name=title, child=child, policy=policies[arg])
        if arg is not None:
            self.error(f"'{k}' takes no argument (write '{k}:' alone), got {arg!r}", arg_loc)
            return None
        cls: Any = {
            "inverter": py_trees.decorators.Inverter,
            "force_success": py_trees.decorators.FailureIsSuccess,
            "force_failure": py_trees.decorators.SuccessIsFailure,
        }[k]
        return typing.cast(py_trees.behaviour.Behaviour, cls(name=title, child=child))

    def build_for_each(self, node: LocDict, title: str, scope: Scope) -> py_trees.behaviour.Behaviour | None:
        """``for_each: {items, item}``: the child once per item of a list on the blackboard."""
        spec = node["for_each"]
        loc = node.where("for_each")
        form = 'for_each: {items: "{list_key}", item: "{item_key}"}'
        if not isinstance(spec, LocDict) or set(spec) != {"items", "item"}:
            self.error(f"'for_each' takes the list to walk and where each item goes: {form}", loc)
            return None
        keys = {}
        for part in ("items", "item"):
            value = spec[part]
            if key_name(value) is None:
                self.error(
                    f"'{part}' of for_each must be a blackboard key, written \"{{key}}\" ({form})", spec.where(part)
                )
                return None
            keys[part] = self.resolve(value, scope, spec.where(part))
        self.order += 1
        order = self.order
        origins = {part: scope.origins.get(str(key_name(spec[part]))) for part in ("items", "item")}
        if keys["items"] is not None:
            self.read(keys["items"], list, spec.where("items"), "the items of for_each", order, True, origins["items"])
        if keys["item"] is not None:
            self.write(keys["item"], object, spec.where("item"), "the item of for_each", order, origins["item"])
        child = self.build(node["child"], node.where("child"), scope)
        if child is None or keys["items"] is None or keys["item"] is None:
            return None
        return ForEach(name=title, child=child, source_key=keys["items"], target_key=keys["item"])
