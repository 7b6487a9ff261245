"""Groot2 live: serve BehaviorTree.CPP's ``Groot2Publisher`` protocol from a running pinsert tree.

Groot2 (and other clients of the protocol, such as ``btview``) watch a running BT.CPP tree
through two ZeroMQ sockets that ``BT::Groot2Publisher`` binds (BehaviorTree.CPP 4.10,
``include/behaviortree_cpp/loggers/groot2_protocol.h`` and ``src/loggers/groot2_publisher.cpp``):

* a REP socket on ``PORT``: every request is a multipart message whose first part is a
  6-byte header (``uint8`` protocol id 2, ``uint8`` request type, ``uint32`` request id,
  little-endian). A reply starts with a 22-byte header (the request's header echoed, with the
  protocol id set to 2, then the 16-byte UUID of the tree) and, for some requests, one more
  part. An error reply is two parts: ``b"error"`` and the message.
* a PUB socket on ``PORT + 1``, on which the C++ publisher announces a breakpoint reached.

The requests answered here, as the C++ publisher answers them:

``FULLTREE`` (``T``)
    The tree as BT.CPP v4 XML: :func:`pinsert.bt.btcpp.export_xml` of the tree file, with
    every subtree *instance* written out as a ``<BehaviorTree ID=... _fullpath=...>`` of its
    own (BT.CPP's ``WriteTreeToXML``) and every node given its ``_uid``.
``STATUS`` (``S``)
    The status buffer: 3 bytes a node (``uint16`` UID little-endian, ``uint8`` status), the
    nodes of each subtree instance in turn (main tree first) in the order BT.CPP creates them.
``BLACKBOARD`` (``B``)
    Part 2 names subtree instances separated by ``;`` (the main tree by its ID); the reply is
    MessagePack of ``{instance: {key: value}}`` (``null`` for an instance with no entries, an
    unknown name left out), the values of the keys in that instance's blackboard namespace.
``HOOK_INSERT`` (``I``), ``HOOK_REMOVE`` (``R``), ``BREAKPOINT_UNLOCK`` (``U``), ``HOOKS_DUMP``
(``D``), ``REMOVE_ALL_HOOKS`` (``A``), ``DISABLE_ALL_HOOKS`` (``X``)
    Breakpoints are not supported: inserting one is answered with an error reply (the form
    the C++ publisher uses when a request fails), removing or unlocking one with the C++
    publisher's ``Node ID not found``, the dump with ``[]``, removing or disabling them all with
    the bare header. A request that needs a second part and lacks it gets
    ``must be 2 parts message``, as in C++.
``TOGGLE_RECORDING`` (``r``), ``GET_TRANSITIONS`` (``t``)
    Recording of transitions: ``start`` answers the wall time in microseconds; transitions
    are 9 bytes each (48-bit microseconds since the start, ``uint16`` UID, ``uint8`` status),
    at most the last 1000.

UIDs are numbered from 1 in the order BT.CPP's XML parser creates the nodes: depth first
through the main tree as the XML lists it, entering each ``<SubTree>`` instance where it is met
(the SubTree node itself takes a UID, then its tree's nodes follow). A subtree in pinsert is
built into the tree it is used in, so a ``<SubTree>`` and its tree's root share one py_trees
behaviour and show the same status.

Statuses are BT.CPP's: py_trees RUNNING, SUCCESS, FAILURE are 1, 2, 3; INVALID (not ticked
yet, or halted, or reset) is IDLE: 0, or ``10 + the status it had`` once the node had one (BT.CPP's
``IDLE_FROM_SUCCESS`` etc., which Groot2 draws faded). py_trees has no SKIPPED (4).

The publisher keeps the status buffer in a post-tick handler of the
:class:`~pinsert.bt.runner.Runner` (a list comparison a tick, the buffer rewritten only where a
status changed) and serves requests on a thread of its own, so a client never blocks the tick
loop. It binds the loopback interface unless told otherwise, and closes its sockets when the
run ends however it ends (use it as a context manager).
"""

from __future__ import annotations

import contextlib
import json
import logging
import operator
import struct
import threading
import time
import uuid
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from pinsert.base.errors import PinsertError

log = logging.getLogger(__name__)

__all__ = [
    "DEFAULT_PORT", "PROTOCOL_ID", "Groot2Error", "Groot2Publisher", "LiveNode", "LiveTree",
    "bind_behaviours", "instantiate", "parse_address", "serving",
]

PROTOCOL_ID = 2
"""``BT::Monitor::kProtocolID``."""
DEFAULT_PORT = 1667
"""``Groot2Publisher``'s default server port (the PUB socket is the next one)."""

FULLTREE, STATUS, BLACKBOARD = ord("T"), ord("S"), ord("B")
HOOK_INSERT, HOOK_REMOVE, BREAKPOINT_REACHED, BREAKPOINT_UNLOCK = ord("I"), ord("R"), ord("N"), ord("U")
HOOKS_DUMP, REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS = ord("D"), ord("A"), ord("X")
TOGGLE_RECORDING, GET_TRANSITIONS = ord("r"), ord("t")

IDLE, RUNNING, SUCCESS, FAILURE, SKIPPED = 0, 1, 2, 3, 4
"""``BT::NodeStatus`` values."""
_CODES = {Status.RUNNING: RUNNING, Status.SUCCESS: SUCCESS, Status.FAILURE: FAILURE, Status.INVALID: IDLE}

_HEADER = struct.Struct("<BBI")
_STATUS = operator.attrgetter("status")
_MAX_TRANSITIONS = 1000


class Groot2Error(PinsertError):
    """The publisher cannot start (a bad address, a port in use, a tree it cannot map)."""


def parse_address(text: str) -> tuple[str, int]:
    """``PORT`` or ``HOST:PORT`` as (host, port); the host defaults to the loopback interface.

    Raises:
        Groot2Error: not that form, or the port (and the next one, for the PUB socket) out of range.
    """
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host = "127.0.0.1"
    try:
        port = int(port_text)
    except ValueError:
        raise Groot2Error(f"--groot2 takes PORT or HOST:PORT (e.g. 1667 or 0.0.0.0:1667), got '{text}'") from None
    if not 1 <= port <= 65534:
        raise Groot2Error(f"--groot2: the port must be 1-65534 (the PUB socket takes the next one), got {port}")
    if not host:
        raise Groot2Error(f"--groot2 takes PORT or HOST:PORT, got '{text}' (no host before ':')")
    return host, port


# --------------------------------------------------------------------------------------------
# The tree as BT.CPP instantiates it
# --------------------------------------------------------------------------------------------


@dataclass
class LiveNode:
    """One node of the instantiated tree.

    Attributes:
        uid: Its UID (from 1, in BT.CPP's creation order).
        element: Its element in the served XML.
        instance: The name of the subtree instance it belongs to (the main tree: its ID).
        children: Its children: a composite's or decorator's child elements; a ``<SubTree>``'s
            one child is the root of its instance's tree.
    """

    uid: int
    element: ET.Element
    instance: str
    children: list[LiveNode] = field(default_factory=list)

    def walk(self) -> Iterator[LiveNode]:
        """This node and every node under it, depth first."""
        yield self
        for c in self.children:
            yield from c.walk()


@dataclass
class LiveTree:
    """The tree as BT.CPP's ``Groot2Publisher`` serves it.

    Attributes:
        xml: The ``FULLTREE`` reply: one ``<BehaviorTree>`` per subtree instance, nodes with ``_uid``.
        root: The main tree's root node.
        order: The UIDs in status-buffer order (each instance's nodes, instances in creation order).
        instances: Each instance's name and tree ID, in creation order.
    """

    xml: str
    root: LiveNode
    order: list[int]
    instances: list[tuple[str, str]]

    def nodes(self) -> dict[int, LiveNode]:
        """Every node by UID."""
        return {n.uid: n for n in self.root.walk()}


def instantiate(export: str) -> LiveTree:
    """The BT.CPP v4 XML ``export`` (from :func:`pinsert.bt.btcpp.export_xml`) as BT.CPP instantiates it.

    Raises:
        Groot2Error: the XML has no main tree, or uses a tree it does not define.
    """
    src = ET.fromstring(export)
    defs = {str(bt.get("ID")): bt for bt in src.findall("BehaviorTree")}
    if not defs:
        raise Groot2Error("the tree's XML has no <BehaviorTree>")
    main_id = src.get("main_tree_to_execute") or next(iter(defs))
    if main_id not in defs:
        raise Groot2Error(f"the tree's XML has no <BehaviorTree ID=\"{main_id}\">")
    out = ET.Element("root", BTCPP_format="4")
    blocks: list[ET.Element] = []
    groups: list[list[int]] = []
    instances: list[tuple[str, str]] = []
    paths: set[str] = set()
    uid = 0

    def tree(tree_id: str, path: str, stack: tuple[str, ...]) -> LiveNode:
        if tree_id not in defs:
            raise Groot2Error(f"<SubTree ID=\"{tree_id}\">: the XML defines no such tree")
        if tree_id in stack:
            raise Groot2Error(f"subtree '{tree_id}' uses itself")
        block = ET.Element("BehaviorTree", ID=tree_id, _fullpath=path)
        blocks.append(block)
        name = path or tree_id  # BT.CPP names the main tree's blackboard by the tree's ID
        instances.append((name, tree_id))
        mine: list[int] = []
        groups.append(mine)  # BT.CPP lists an instance when it starts building it, before those it uses
        body = [c for c in defs[tree_id] if isinstance(c.tag, str)]
        if len(body) != 1:
            raise Groot2Error(f"<BehaviorTree ID=\"{tree_id}\"> must have exactly one child, has {len(body)}")
        return element(body[0], block, name, path, mine, (*stack, tree_id))

    def element(src_el: ET.Element, parent: ET.Element, instance: str, path: str, mine: list[int],
                stack: tuple[str, ...]) -> LiveNode:
        nonlocal uid
        uid += 1
        mine.append(uid)
        rest = {k: v for k, v in src_el.attrib.items() if k not in ("ID", "name")}
        if src_el.tag == "SubTree":
            sub_id = str(src_el.get("ID"))
            label = src_el.get("name")
            sub_path = (f"{path}/" if path else "") + (label or f"{sub_id}::{uid}")
            if sub_path in paths:  # BT.CPP refuses such a tree; pinsert's loader numbers the namespaces
                sub_path += f"::{uid}"
            paths.add(sub_path)
            el = ET.SubElement(parent, "SubTree", ID=sub_id, _fullpath=sub_path, _uid=str(uid))
            if label:
                el.set("name", label)
            for k, v in rest.items():
                el.set(k, v)
            node = LiveNode(uid, el, instance)
            node.children.append(tree(sub_id, sub_path, stack))
            return node
        el = ET.SubElement(parent, src_el.tag, name=src_el.get("name") or src_el.tag, _uid=str(uid))
        for k, v in rest.items():
            el.set(k, v)
        node = LiveNode(uid, el, instance)
        node.children = [element(c, el, instance, path, mine, stack) for c in src_el if isinstance(c.tag, str)]
        return node

    root = tree(main_id, "", ())
    order = [u for group in groups for u in group]
    out.extend(blocks)
    model = src.find("TreeNodesModel")
    if model is not None:
        out.append(model)
    ET.indent(out)
    return LiveTree(ET.tostring(out, encoding="unicode"), root, order, instances)


def bind_behaviours(live: LiveTree, root: py_trees.behaviour.Behaviour) -> dict[int, py_trees.behaviour.Behaviour]:
    """Each UID of ``live`` -> the py_trees behaviour it shows (a SubTree and its tree's root share one).

    Raises:
        Groot2Error: the tree's shape differs from the XML's (not the tree the XML was written from).
    """
    out: dict[int, py_trees.behaviour.Behaviour] = {}

    def walk(node: LiveNode, b: py_trees.behaviour.Behaviour) -> None:
        out[node.uid] = b
        if node.element.tag == "SubTree":
            walk(node.children[0], b)
            return
        kids = list(b.children)
        if len(kids) != len(node.children):
            raise Groot2Error(
                f"the running tree does not match its XML: <{node.element.tag} name=\"{node.element.get('name')}\"> "
                f"has {len(node.children)} children, the behaviour '{b.name}' has {len(kids)}"
            )
        for n, c in zip(node.children, kids, strict=True):
            walk(n, c)

    walk(live.root, root)
    return out


# --------------------------------------------------------------------------------------------
# The publisher
# --------------------------------------------------------------------------------------------


def _jsonable(value: Any) -> Any:
    """A blackboard value as BT.CPP's JSON export would give it: JSON types as they are, else text."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if hasattr(value, "__dataclass_fields__"):
        return {"__type": type(value).__name__, **{k: _jsonable(getattr(value, k)) for k in value.__dataclass_fields__}}
    return {"__type": type(value).__name__, "value": repr(value)}


class Groot2Publisher:
    """Serve Groot2's protocol for a pinsert tree; attach it to a Runner by ``post_tick``.

    Args:
        xml: The tree file's BT.CPP v4 XML (:func:`pinsert.bt.btcpp.export_xml`).
        port: The REP socket's port; the PUB socket takes ``port + 1``.
        host: The interface to bind (default: loopback only).

    Raises:
        Groot2Error: pyzmq is not installed, the ports cannot be bound, or the XML has no main tree.
    """

    def __init__(self, xml: str, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> None:
        try:
            import zmq
        except ImportError:
            raise Groot2Error("--groot2 needs pyzmq: pip install 'pinsert[groot2]'") from None
        self._zmq = zmq
        self.live = instantiate(xml)
        self.tree_uuid = uuid.uuid4().bytes
        self.host, self.port = host, port
        self._behaviours: list[py_trees.behaviour.Behaviour] = []
        self._offsets: list[list[int]] = []  # per behaviour, the status bytes it writes
        self._uids: list[list[int]] = []
        self._last: list[Status] = []
        self._namespaces: dict[str, str] = {}
        self._root: py_trees.behaviour.Behaviour | None = None
        self._lock = threading.Lock()
        self._buffer = bytearray(b"".join(struct.pack("<HB", u, IDLE) for u in self.live.order))
        self._recording = False
        self._record_t0 = 0
        self._transitions: deque[bytes] = deque(maxlen=_MAX_TRANSITIONS)
        self._stop = threading.Event()
        self._ctx = zmq.Context()
        self._server = self._ctx.socket(zmq.REP)
        self._pub = self._ctx.socket(zmq.PUB)
        for s in (self._server, self._pub):
            s.setsockopt(zmq.LINGER, 0)
            s.setsockopt(zmq.SNDTIMEO, 1000)
        try:
            self._server.bind(f"tcp://{host}:{port}")
            self._pub.bind(f"tcp://{host}:{port + 1}")
        except zmq.ZMQError as exc:
            self._close_sockets()
            raise Groot2Error(f"--groot2: cannot serve on {host}:{port} and {port + 1}: {exc}") from None
        self._thread = threading.Thread(target=self._serve, name=f"groot2:{port}", daemon=True)
        self._thread.start()
        log.info("Groot2 publisher on tcp://%s:%d (PUB %d), %d nodes", host, port, port + 1, len(self.live.order))

    # -- the tick side ----------------------------------------------------------------------

    def attach(self, root: py_trees.behaviour.Behaviour) -> None:
        """Map the UIDs to the behaviours of ``root`` (the tree the XML was written from).

        Raises:
            Groot2Error: the tree's shape differs from the XML's.
        """
        by_uid = bind_behaviours(self.live, root)
        index: dict[int, int] = {}
        behaviours: list[py_trees.behaviour.Behaviour] = []
        offsets: list[list[int]] = []
        uids: list[list[int]] = []
        for pos, u in enumerate(self.live.order):
            b = by_uid[u]
            j = index.setdefault(id(b), len(behaviours))
            if j == len(behaviours):
                behaviours.append(b)
                offsets.append([])
                uids.append([])
            offsets[j].append(3 * pos + 2)
            uids[j].append(u)
        namespaces: dict[str, str] = {}
        nodes = self.live.nodes()
        for u, b in by_uid.items():
            ns = getattr(b, "_subtree_namespace", None)
            if isinstance(ns, str) and nodes[u].element.tag != "SubTree":
                namespaces.setdefault(nodes[u].instance, ns)
        with self._lock:
            self._behaviours, self._offsets, self._uids, self._namespaces = behaviours, offsets, uids, namespaces
            self._last = [Status.INVALID] * len(behaviours)
            self._root = root
        self.update()

    def on_tick(self, runner: Any) -> None:
        """A post-tick handler for :class:`~pinsert.bt.runner.Runner`: attach on the first tick, then update."""
        if runner.root is not self._root:
            self.attach(runner.root)
        self.update()

    def update(self) -> None:
        """Bring the status buffer up to the behaviours' statuses (cheap when nothing changed)."""
        now = list(map(_STATUS, self._behaviours))
        last = self._last
        if now == last:
            return
        changed = [j for j, new, old in zip(range(len(now)), now, last, strict=True) if new is not old]
        t = time.time_ns() // 1000
        with self._lock:
            buf = self._buffer
            for j in changed:
                new, old = now[j], last[j]
                code = 10 + _CODES[old] if new is Status.INVALID and old is not Status.INVALID else _CODES[new]
                for off in self._offsets[j]:
                    buf[off] = code
                if self._recording:
                    stamp = (t - self._record_t0).to_bytes(8, "little", signed=True)[:6]
                    for u in self._uids[j]:
                        self._transitions.append(stamp + struct.pack("<HB", u, _CODES[new]))
        self._last = now

    def status_buffer(self) -> bytes:
        """The ``STATUS`` reply's payload as it is now."""
        with self._lock:
            return bytes(self._buffer)

    # -- the server side --------------------------------------------------------------------

    def _serve(self) -> None:
        zmq = self._zmq
        poller = zmq.Poller()
        poller.register(self._server, zmq.POLLIN)
        while not self._stop.is_set():
            try:
                if not poller.poll(100):
                    continue
                request = self._server.recv_multipart()
                try:
                    frames = self.reply(request)
                except Exception as exc:  # a bug here must not leave the client without a reply
                    log.exception("Groot2 publisher: answering a request")
                    frames = [b"error", (str(exc) or "Unknown error while processing request").encode()]
                self._server.send_multipart(frames)
            except zmq.ZMQError as exc:
                if not self._stop.is_set():
                    log.error("Groot2 publisher stopped serving: %s", exc)
                break

    def reply(self, request: list[bytes]) -> list[bytes]:
        """The reply to one request (its parts), as ``Groot2Publisher::serverLoop`` forms it."""
        if not request or len(request[0]) != _HEADER.size:
            return [b"error", b"wrong request header"]
        _, kind, unique_id = _HEADER.unpack(request[0])
        head = _HEADER.pack(PROTOCOL_ID, kind, unique_id) + self.tree_uuid
        two_parts = (BLACKBOARD, HOOK_INSERT, BREAKPOINT_UNLOCK, HOOK_REMOVE, TOGGLE_RECORDING)
        if kind in two_parts and len(request) != 2:
            return [b"error", b"must be 2 parts message"]
        try:
            if kind == FULLTREE:
                return [head, self.live.xml.encode()]
            if kind == STATUS:
                return [head, self.status_buffer()]
            if kind == BLACKBOARD:
                return [head, self.blackboards(request[1].decode())]
            if kind == HOOK_INSERT:
                json.loads(request[1])
                return [b"error", b"pinsert's Groot2 publisher has no breakpoints or node substitution"]
            if kind in (BREAKPOINT_UNLOCK, HOOK_REMOVE):
                json.loads(request[1])
                return [b"error", b"Node ID not found"]  # there is never a hook to find
            if kind == HOOKS_DUMP:
                return [head, b"[]"]
            if kind in (REMOVE_ALL_HOOKS, DISABLE_ALL_HOOKS):
                return [head]
            if kind == TOGGLE_RECORDING:
                return self._toggle(head, request[1])
            if kind == GET_TRANSITIONS:
                with self._lock:
                    out, self._transitions = b"".join(self._transitions), deque(maxlen=_MAX_TRANSITIONS)
                return [head, out]
        except ValueError as exc:  # bad JSON, bad UTF-8: C++ answers the exception's message
            return [b"error", str(exc).encode()]
        return [b"error", b"Request not recognized"]

    def _toggle(self, head: bytes, command: bytes) -> list[bytes]:
        if command == b"start":
            with self._lock:
                self._record_t0 = time.time_ns() // 1000
                self._transitions.clear()
                self._recording = True
            return [head, str(time.time_ns() // 1000).encode()]
        if command == b"stop":
            with self._lock:
                self._recording = False
        return [head]

    def blackboards(self, names: str) -> bytes:
        """The ``BLACKBOARD`` reply's payload: MessagePack of ``{instance: {key: value} or None}``."""
        import msgpack

        storage = dict(py_trees.blackboard.Blackboard.storage)  # one copy: the tick loop may write meanwhile
        with self._lock:
            namespaces = dict(self._namespaces)
        known = {name for name, _ in self.live.instances}
        out: dict[str, Any] = {}
        for name in names.split(";"):
            if name not in known:
                continue
            ns = namespaces.get(name)
            prefix = "/" if ns in (None, "/") else f"{ns}/"
            entries = {k[len(prefix):]: _jsonable(v) for k, v in storage.items()
                       if ns is not None and k.startswith(prefix) and "/" not in k[len(prefix):]}
            out[name] = entries or None
        return bytes(msgpack.packb(out, use_bin_type=True))

    # -- the end ----------------------------------------------------------------------------

    def close(self) -> None:
        """Stop serving and close both sockets (safe twice)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_sockets()
        log.info("Groot2 publisher on port %d closed", self.port)

    def _close_sockets(self) -> None:
        self._stop.set()
        for s in (self._server, self._pub):
            s.close(linger=0)
        self._ctx.term()

    def __enter__(self) -> Groot2Publisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @classmethod
    def for_tree(cls, path: str | Path, port: int = DEFAULT_PORT, host: str = "127.0.0.1") -> Groot2Publisher:
        """A publisher for the tree file ``path`` (exported to BT.CPP XML first).

        Raises:
            ConfigError: the tree has errors, or uses what BT.CPP XML cannot express.
            Groot2Error: as the constructor.
        """
        from pinsert.bt.btcpp import export_xml

        return cls(export_xml(path), port, host)


@contextlib.contextmanager
def serving(address: str | None, tree: str | Path, announce: Callable[[str], None] = log.info) -> Iterator[list[Any]]:
    """``pinsert run --groot2 [HOST:]PORT``: the post-tick handlers that publish the run (none without an address).

    The publisher serves from before the first tick and is closed when the block ends, however it ends;
    ``announce`` is given the line that says where to connect.

    Raises:
        Groot2Error: a bad address, a port in use, pyzmq missing.
        ConfigError: the tree cannot be written as BT.CPP XML.
    """
    if address is None:
        yield []
        return
    host, port = parse_address(address)
    with Groot2Publisher.for_tree(tree, port, host) as pub:
        announce(f"Groot2: connect to {host} port {port} ({len(pub.live.order)} nodes); served until the run ends")
        yield [pub.on_tick]
