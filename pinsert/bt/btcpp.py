"""BehaviorTree.CPP v4 XML (Groot2's format): export a pinsert tree file, import such XML back to YAML.

Export reads the tree file as the loader does (after checking it), flattens the subtrees it
uses from every included file into one document and writes:

* ``<root BTCPP_format="4" main_tree_to_execute=...>``, one ``<BehaviorTree ID=...>`` per
  subtree (exactly one child each) and one for the main tree;
* nodes as BT.CPP's built-ins where one does the same (``Sequence``, ``ReactiveSequence``,
  ``Fallback``, ``ReactiveFallback``, ``Parallel``, ``RetryUntilSuccessful``, ``Timeout``,
  ``Repeat``, ``Inverter``, ``ForceSuccess``, ``ForceFailure``, ``RunOnce``); a skill as an
  element named by its registered name with its parameters and ports as attributes (BT.CPP
  has only ports; a parameter is an input port fixed at load time); ``<SubTree ID=...>``
  with its remapping as attributes (``_autoremap="true"``);
* ``<TreeNodesModel>`` declaring each skill used (``<Action ID=...>`` with ``input_port`` /
  ``output_port`` elements, description as element text), pinsert's own decorators, and each
  subtree (``<SubTree ID=...>`` with its ports; the main tree's ports are the tree inputs).

``guard`` has no BT.CPP node: it is written as what it is built as, a ``ReactiveSequence``
of the condition and the child (imported back as a ``reactive_sequence``). ``for_each`` and
``run_once: on_success`` are pinsert decorators declared in the model.

Import turns such XML into a pinsert tree (YAML text): the main tree becomes ``root`` with
the tree inputs its model declares, the other trees ``subtrees``; attribute text is typed by
the skill's parameter and port types and the subtrees' declared port types.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import yaml

from pinsert.base.errors import ConfigError, Location
from pinsert.base.registry import Registry, RegistryError
from pinsert.bt.loader import validate
from pinsert.bt.loader.files import FileReader
from pinsert.bt.loader.model import COMPOSITES, DECORATORS, LEAVES, PortDecl, key_name
from pinsert.bt.loader.porttypes import lookup_type, type_name
from pinsert.bt.registry import SKILLS

__all__ = ["BUILTIN", "CUSTOM_DECORATORS", "RESERVED", "cpp_type", "export_xml", "import_xml"]

RESERVED = (
    "name", "ID", "_autoremap", "_skipIf", "_successIf", "_failureIf", "_while",
    "_onHalted", "_onFailure", "_onSuccess", "_post",
)
"""Attributes BT.CPP 4 accepts on any node besides its declared ports."""

BUILTIN = {
    "Sequence": (), "ReactiveSequence": (), "Fallback": (), "ReactiveFallback": (),
    "Parallel": ("success_count", "failure_count"), "RetryUntilSuccessful": ("num_attempts",),
    "Timeout": ("msec",), "Repeat": ("num_cycles",), "Inverter": (), "ForceSuccess": (),
    "ForceFailure": (), "RunOnce": ("then_skip",),
}
"""BT.CPP 4's built-in nodes this module writes, with their ports."""

CUSTOM_DECORATORS = {
    "ForEach": (("items", "input_port", "BT::AnyTypeAllowed", "the list to walk"),
                ("item", "output_port", "BT::AnyTypeAllowed", "where each item is written before the child runs")),
    "RunOnceOnSuccess": (),
}
"""pinsert's decorators with no BT.CPP equivalent: ports (name, direction, type, description)."""

_COMPOSITE_TAGS = {"sequence": "Sequence", "reactive_sequence": "ReactiveSequence", "fallback": "Fallback",
                   "reactive_fallback": "ReactiveFallback", "guard": "ReactiveSequence"}
_SIMPLE_DECORATORS = {"inverter": "Inverter", "force_success": "ForceSuccess", "force_failure": "ForceFailure"}
_CPP_TYPES = {int: "int", float: "double", str: "std::string", bool: "bool", object: "BT::AnyTypeAllowed",
              list: "std::vector<BT::Any>", dict: "std::unordered_map<std::string, BT::Any>"}
_DIRECTIONS = {"in": "input_port", "out": "output_port", "inout": "inout_port"}


def cpp_type(t: Any) -> str:
    """The type name as BT.CPP writes it (a pinsert named type keeps its name)."""
    return _CPP_TYPES.get(t, type_name(t))


def _py_type(name: str | None, registry: Registry[Any]) -> Any:
    if not name:
        return object
    for t, cpp in _CPP_TYPES.items():
        if cpp == name:
            return t
    try:
        return lookup_type(name, registry)
    except RegistryError:
        return object


def _text(value: Any) -> str:
    """A value as attribute text: a string as it is, anything else as JSON (``true``, ``3``, ``[1, 2]``)."""
    return value if isinstance(value, str) else json.dumps(value)


def _value(text: str, t: Any) -> Any:
    """Attribute text back to a value of type ``t`` (a ``"{key}"`` stays a key)."""
    if key_name(text) is not None or t is str:
        return text
    try:
        value = json.loads(text)
    except ValueError:
        low = text.strip().lower()
        return {"true": True, "false": False}.get(low, text)
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


# --------------------------------------------------------------------------------------------
# Export
# --------------------------------------------------------------------------------------------


class _Exporter:
    def __init__(self, reader: FileReader, registry: Registry[Any]) -> None:
        self.reader = reader
        self.registry = registry
        self.skills: dict[str, Any] = {}
        self.used_subtrees: list[str] = []
        self.custom: set[str] = set()
        self.ids: dict[str, str] = {}
        for sub in reader.subtrees:  # BT.CPP has one namespace for node and tree IDs: a skill's name wins
            xid = sub
            while xid in registry or xid in BUILTIN or xid in CUSTOM_DECORATORS or xid in self.ids.values():
                xid += "_tree"
            self.ids[sub] = xid

    def fail(self, message: str, node: Any) -> ConfigError:
        where = node.where() if hasattr(node, "where") else Location("")
        return ConfigError(f"cannot be written as BehaviorTree.CPP XML: {message}", where)

    def node(self, n: Any, root: bool = False) -> ET.Element:
        """``n`` as an element; ``root``: a tree's root, which takes the tree's name when it has none."""
        k = next(key for key in n if key in (*COMPOSITES, *DECORATORS, *LEAVES))
        name = n.get("name")
        if k in COMPOSITES:
            el = self.composite(k, n)
            el.extend(self.node(c) for c in n[k])
        elif k == "guard":
            el = ET.Element("ReactiveSequence")
            el.extend((self.node(n["guard"]), self.node(n["child"])))
        elif k in DECORATORS:
            el = self.decorator(k, n)
            el.append(self.node(n["child"]))
        elif k == "skill":
            el = self.skill(n)
        else:
            el = self.subtree(n)
        if name:
            el.set("name", name)
        elif not root and el.tag in ("ReactiveSequence", "ReactiveFallback") and k != el.tag.lower():
            el.set("name", k.title().replace("_", ""))  # the name the loader gives it (Guard, Sequence)
        return el

    def composite(self, k: str, n: Any) -> ET.Element:
        if k == "parallel":
            policy, sync = n.get("policy", "success_on_all"), n.get("synchronise", True)
            if policy == "success_on_all" and sync:
                return ET.Element("Parallel", success_count="-1", failure_count="1")
            if policy == "success_on_one":
                return ET.Element("Parallel", success_count="1", failure_count="-1")
            raise self.fail("a parallel other than success_on_all (synchronised) or success_on_one", n)
        tag = _COMPOSITE_TAGS[k]
        return ET.Element("Reactive" + tag if n.get("memory", True) is False else tag)

    def decorator(self, k: str, n: Any) -> ET.Element:
        arg = n[k]
        ref = key_name(arg) is not None
        if k in _SIMPLE_DECORATORS:
            return ET.Element(_SIMPLE_DECORATORS[k])
        if k == "repeat":
            return ET.Element("Repeat", num_cycles=str(arg))
        if k == "retry" and not ref:
            return ET.Element("RetryUntilSuccessful", num_attempts=str(int(arg) + 1))
        if k == "timeout" and not ref:
            msec = round(float(arg) * 1000)
            if not math.isclose(msec / 1000, float(arg)):
                raise self.fail(f"timeout {arg} s is not a whole number of milliseconds", n)
            return ET.Element("Timeout", msec=str(msec))
        if k == "run_once":
            if arg == "on_success":
                self.custom.add("RunOnceOnSuccess")
                return ET.Element("RunOnceOnSuccess")
            return ET.Element("RunOnce", then_skip="false")
        if k == "for_each":
            self.custom.add("ForEach")
            return ET.Element("ForEach", items=arg["items"], item=arg["item"])
        raise self.fail(f"'{k}: {arg}' (a {k} given by a tree input)", n)

    def skill(self, n: Any) -> ET.Element:
        name = n["skill"]
        self.skills[name] = self.registry.get(name)
        el = ET.Element(name)
        for group in ("params", "ports"):
            for port, value in (n.get(group) or {}).items():
                el.set(port, _text(value))
        if n.get("autoremap"):
            el.set("_autoremap", "true")
        return el

    def subtree(self, n: Any) -> ET.Element:
        sub = n["subtree"]
        self.use(sub)
        el = ET.Element("SubTree", ID=self.ids[sub])
        if n.get("name") or self.ids[sub] != sub:
            el.set("name", n.get("name") or sub)  # the instance's name, hence its namespace, as in the file
        for port, value in (n.get("remap") or {}).items():
            el.set(port, _text(value))
        if n.get("autoremap"):
            el.set("_autoremap", "true")
        return el

    def use(self, sub: str) -> None:
        if sub not in self.used_subtrees:
            self.used_subtrees.append(sub)

    def model(self, main_id: str, inputs: list[PortDecl], docs: dict[str, str]) -> ET.Element:
        model = ET.Element("TreeNodesModel")
        for name, cls in sorted(self.skills.items()):
            entry = ET.SubElement(model, "Condition" if getattr(cls, "CONDITION", False) else "Action", ID=name)
            entry.text = cls.summary() if hasattr(cls, "summary") else ""
            for pname, param in getattr(cls, "PARAMETERS", {}).items():
                port = ET.SubElement(entry, "input_port", name=pname, type=cpp_type(param.type))
                if not param.required and param.default is not None:
                    port.set("default", _text(param.default))
                port.text = f"(parameter, fixed at load time) {param.doc}".strip()
            for direction, ports in (("input_port", cls.input_ports()), ("output_port", cls.output_ports())):
                for pname, info in ports.items():
                    port = ET.SubElement(entry, direction, name=pname, type=cpp_type(info.data_type))
                    if info.has_default:
                        port.set("default", _text(info.default_value))
                    port.text = info.description
        for tag in sorted(self.custom):
            entry = ET.SubElement(model, "Decorator", ID=tag)
            for pname, direction, t, doc in CUSTOM_DECORATORS[tag]:
                ET.SubElement(entry, direction, name=pname, type=t).text = doc
        self.subtree_model(model, main_id, inputs, docs)
        return model

    def subtree_model(self, model: ET.Element, main_id: str, inputs: list[PortDecl], docs: dict[str, str]) -> None:
        for sub in [main_id, *self.used_subtrees]:
            entry = ET.SubElement(model, "SubTree", ID=main_id if sub == main_id else self.ids[sub])
            decls = inputs if sub == main_id else list(self.reader.subtrees[sub].ports.values())
            for d in decls:
                port = ET.SubElement(entry, _DIRECTIONS[d.direction], name=d.name, type=cpp_type(d.type))
                if d.has_default:
                    port.set("default", _text(d.default))
                if docs.get(f"{sub}/{d.name}"):
                    port.set("description", docs[f"{sub}/{d.name}"])


def _read(path: Path, registry: Registry[Any]) -> tuple[FileReader, Any]:
    errors = validate(path, registry=registry)
    if errors:
        raise ConfigError.collect(errors)
    reader = FileReader(registry, None, True)
    d = reader.read_file(path, (), None)
    if d is None:
        raise ConfigError.collect(reader.errors or [ConfigError("cannot read the tree", Location(str(path)))])
    reader.read_inputs(d)
    return reader, d


def _port_docs(reader: FileReader) -> dict[str, str]:
    """``subtree/port`` -> the ``doc`` of its declaration (the loader keeps no doc of a port)."""
    docs: dict[str, str] = {}
    for d in reader.files.values():
        for sub, body in (d.get("subtrees") or {}).items():
            for port, spec in ((body or {}).get("ports") or {}).items():
                if isinstance(spec, dict) and spec.get("doc"):
                    docs[f"{sub}/{port}"] = str(spec["doc"])
    return docs


def export_xml(path: str | Path, registry: Registry[Any] = SKILLS) -> str:
    """The tree file ``path`` (checked first) as BehaviorTree.CPP v4 XML.

    Raises:
        ConfigError: the tree has errors, or uses what BT.CPP cannot express (located).
    """
    p = Path(path)
    reader, d = _read(p, registry)
    ex = _Exporter(reader, registry)
    docs = _port_docs(reader)
    given = reader.tree_inputs.values()
    inputs = [PortDecl(t.name, t.type, "in", t.default, not t.required, t.location) for t in given]
    for name, t in reader.tree_inputs.items():
        docs[f"@main/{name}"] = t.doc
    if "main" in d:
        main_id, body = d["main"], reader.subtrees[d["main"]].root
        known = {t.name for t in inputs}
        ports = reader.subtrees[main_id].ports.values()
        inputs += [decl for decl in ports if decl.has_default and decl.name not in known]  # fed by their defaults
        main_el = ex.node(body)
        main_el.set("name", main_el.get("name") or main_id)
    else:
        main_id, body = p.stem, d["root"]
        main_el = ex.node(body)
        k = next(key for key in body if key in (*COMPOSITES, *DECORATORS, *LEAVES))
        if not main_el.get("name") and k not in LEAVES:
            main_el.set("name", k.title().replace("_", ""))
    trees: dict[str, ET.Element] = {}
    i = 0
    while i < len(ex.used_subtrees):  # a subtree's own subtrees are appended as they are met
        sub = ex.used_subtrees[i]
        trees[sub] = ex.node(reader.subtrees[sub].root, root=True)
        i += 1
    names = {str(el.get("name")) for tree in (main_el, *trees.values()) for el in tree.iter() if el.get("name")}
    clash = sorted(names & {ex.ids[sub] for sub in ex.used_subtrees})
    if clash:
        raise ConfigError(
            f"BehaviorTree.CPP needs a tree's ID to be no node's name: rename the node(s) named {', '.join(clash)}",
            Location(str(p)),
        )
    while main_id in names or main_id in ex.ids.values() or main_id in registry:  # the main tree's ID is ours
        main_id += "_main"
    trees = {main_id: main_el, **{ex.ids[sub]: el for sub, el in trees.items()}}
    root = ET.Element("root", BTCPP_format="4", main_tree_to_execute=main_id)
    for tree_id, el in trees.items():
        ET.SubElement(root, "BehaviorTree", ID=tree_id).append(el)
    docs = {k.replace("@main", main_id) if k.startswith("@main/") else k: v for k, v in docs.items()}
    root.append(ex.model(main_id, inputs, docs))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


# --------------------------------------------------------------------------------------------
# Import
# --------------------------------------------------------------------------------------------

_IMPORT_COMPOSITES = {"Sequence": "sequence", "ReactiveSequence": "reactive_sequence", "Fallback": "fallback",
                      "ReactiveFallback": "reactive_fallback", "Parallel": "parallel"}
_IMPORT_DECORATORS = {"Inverter": "inverter", "ForceSuccess": "force_success", "ForceFailure": "force_failure"}


class _Importer:
    def __init__(self, source: str, registry: Registry[Any]) -> None:
        self.source = source
        self.registry = registry
        self.ports: dict[str, dict[str, Any]] = {}

    def fail(self, message: str) -> ConfigError:
        return ConfigError(message, Location(self.source))

    def node(self, el: ET.Element) -> dict[str, Any]:
        tag = el.tag
        if tag in ("Action", "Condition"):
            tag = el.get("ID", "")
        unknown = [a for a in el.attrib if a.startswith("_") and a != "_autoremap"]
        if unknown:
            raise self.fail(f"<{el.tag}>: {', '.join(unknown)} (BT.CPP scripting) has no pinsert equivalent")
        children = list(el)
        out: dict[str, Any]
        if tag in _IMPORT_COMPOSITES:
            out = {_IMPORT_COMPOSITES[tag]: [self.node(c) for c in children]}
            if tag == "Parallel":
                out.update(self.parallel(el))
        elif tag == "SubTree":
            out = self.subtree(el)
        elif tag in BUILTIN or tag in CUSTOM_DECORATORS:
            if len(children) != 1:
                raise self.fail(f"<{tag}> must have exactly one child, has {len(children)}")
            try:
                arg = self.decorator(tag, el)
            except ConfigError:
                raise
            except ValueError as exc:  # num_attempts="two", msec="{t}"
                raise self.fail(f"<{tag}>: {exc}") from None
            out = {**arg, "child": self.node(children[0])}
        elif tag in self.registry:
            out = self.skill(tag, el)
        else:
            raise self.fail(f"<{tag}> is no BT.CPP built-in pinsert knows, no skill and no subtree")
        if el.get("name") and "name" not in out:
            first, *rest = out.items()  # a leaf's name after its kind, a parent's before it (as trees are written)
            name = ("name", el.get("name"))
            out = dict([first, name, *rest] if first[0] in LEAVES else [name, first, *rest])
        return out

    def parallel(self, el: ET.Element) -> dict[str, Any]:
        counts = (el.get("success_count", "-1"), el.get("failure_count", "1"))
        if counts == ("-1", "1"):
            return {"policy": "success_on_all"}
        if counts == ("1", "-1"):
            return {"policy": "success_on_one"}
        raise self.fail(f"<Parallel success_count={counts[0]} failure_count={counts[1]}> has no pinsert policy")

    def decorator(self, tag: str, el: ET.Element) -> dict[str, Any]:
        if tag in _IMPORT_DECORATORS:
            return {_IMPORT_DECORATORS[tag]: None}
        if tag == "RetryUntilSuccessful":
            return {"retry": int(el.get("num_attempts", "1")) - 1}
        if tag == "Timeout":
            return {"timeout": int(el.get("msec", "0")) / 1000}
        if tag == "Repeat":
            n = el.get("num_cycles", "1")
            return {"repeat": n if key_name(n) else int(n)}
        if tag == "RunOnce":
            if el.get("then_skip", "true") != "false":
                raise self.fail('<RunOnce then_skip="true"> (skipped after its first run) has no pinsert equivalent')
            return {"run_once": None}
        if tag == "RunOnceOnSuccess":
            return {"run_once": "on_success"}
        if tag == "ForEach":
            return {"for_each": {"items": el.get("items"), "item": el.get("item")}}
        raise self.fail(f"<{tag}> is a BT.CPP node pinsert does not import")

    def skill(self, tag: str, el: ET.Element) -> dict[str, Any]:
        cls = self.registry.get(tag)
        decls = getattr(cls, "PARAMETERS", {})
        ports = {**cls.input_ports(), **cls.output_ports()}
        params, wired = {}, {}
        for attr, text in el.attrib.items():
            if attr in ("name", "ID", "_autoremap"):
                continue
            if attr in decls:
                params[attr] = _value(text, decls[attr].type)
            elif attr in ports:
                wired[attr] = _value(text, ports[attr].data_type)
            else:
                raise self.fail(f"<{tag}>: '{attr}' is no parameter or port of skill '{tag}'")
        out: dict[str, Any] = {"skill": tag}
        if params:
            out["params"] = params
        if wired:
            out["ports"] = wired
        if el.get("_autoremap") == "true":
            out["autoremap"] = True
        return out

    def subtree(self, el: ET.Element) -> dict[str, Any]:
        sub = el.get("ID", "")
        types = self.ports.get(sub, {})
        remap = {a: ("{" + a + "}" if t == "{=}" else _value(t, types.get(a, {}).get("type", object)))
                 for a, t in el.attrib.items() if a not in ("ID", "name", "_autoremap")}
        out: dict[str, Any] = {"subtree": sub}
        if el.get("name"):
            out["name"] = el.get("name")
        if el.get("_autoremap") == "true":
            out["autoremap"] = True
        if remap:
            out["remap"] = remap
        return out

    def read_model(self, root: ET.Element) -> None:
        for model in root.iter("TreeNodesModel"):
            for entry in model.iter("SubTree"):
                ports: dict[str, Any] = {}
                for port in entry:
                    direction = {v: k for k, v in _DIRECTIONS.items()}.get(port.tag)
                    if direction is None:
                        continue
                    t = _py_type(port.get("type"), self.registry)
                    spec: dict[str, Any] = {"type": t, "direction": direction}
                    if port.get("default") is not None:
                        spec["default"] = _value(str(port.get("default")), t)
                    if port.get("description"):
                        spec["doc"] = port.get("description")
                    ports[str(port.get("name"))] = spec
                self.ports[entry.get("ID", "")] = ports


def _spec(spec: dict[str, Any], with_direction: bool) -> dict[str, Any]:
    out = {"type": type_name(spec["type"])}
    if with_direction and spec["direction"] != "in":
        out["direction"] = spec["direction"]
    for key in ("default", "doc"):
        if key in spec:
            out[key] = spec[key]
    return out


def import_xml(text: str, source: str = "<xml>", registry: Registry[Any] = SKILLS) -> str:
    """BehaviorTree.CPP v4 XML (as Groot2 saves it) as the text of a pinsert tree file.

    Raises:
        ConfigError: malformed XML, or a node pinsert has no equivalent for.
    """
    imp = _Importer(source, registry)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(f"not well-formed XML: {exc}", Location(source)) from None
    if root.tag != "root" or root.get("BTCPP_format") != "4":
        raise imp.fail('not BehaviorTree.CPP v4 XML: expected <root BTCPP_format="4">')
    trees = {bt.get("ID", ""): bt for bt in root.findall("BehaviorTree")}
    if not trees:
        raise imp.fail("no <BehaviorTree> in the file")
    main_id = root.get("main_tree_to_execute") or next(iter(trees))
    if main_id not in trees:
        raise imp.fail(f"main_tree_to_execute names no BehaviorTree: '{main_id}'")
    imp.read_model(root)
    doc: dict[str, Any] = {"pinsert_tree": 1, "description": f"imported from {Path(source).name}"}
    inputs = {n: _spec(s, False) for n, s in imp.ports.get(main_id, {}).items() if s["direction"] == "in"}
    if inputs:
        doc["inputs"] = inputs
    for tid, bt in trees.items():
        if len(bt) != 1:
            raise imp.fail(f"<BehaviorTree ID=\"{tid}\"> must have exactly one child, has {len(bt)}")
    doc["root"] = imp.node(trees[main_id][0])
    subs = {}
    for tid, bt in trees.items():
        if tid != main_id:
            body: dict[str, Any] = {}
            if imp.ports.get(tid):
                body["ports"] = {n: _spec(s, True) for n, s in imp.ports[tid].items()}
            body["root"] = imp.node(bt[0])
            subs[tid] = body
    if subs:
        doc["subtrees"] = subs
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=120, default_flow_style=None)
