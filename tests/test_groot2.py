"""Groot2 live (pinsert.app.groot2), checked against two parties that are not pinsert.

* ``behaviortreepy``: BehaviorTree.CPP 4 itself (a binding), whose own ``Groot2Publisher`` serves
  a BT.CPP tree of the same shape (pinsert's export with every skill a simple action). Both
  are asked the same requests; the replies must have the same framing, the same UIDs in the
  same buffer order, the same subtree instances, and, after both trees ran, the same outcome
  for every node -- BT.CPP computes its composites' outcomes itself, so a UID mapped to the
  wrong behaviour shows. It cannot check RUNNING statuses (its simple actions end at once) nor
  blackboard values (its actions take no ports).
* ``btview``: a Python client of the Groot2 protocol (its own codec and XML parser, and its CLI
  run as a separate process) must show the tree of a running pinsert run and its statuses,
  while the run is held between two ticks.
"""

from __future__ import annotations

import json
import os
import random
import struct
import subprocess
import sys
import threading
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import py_trees
import pytest

zmq = pytest.importorskip("zmq", reason="pyzmq (pinsert[groot2]) not installed")
msgpack = pytest.importorskip("msgpack", reason="msgpack (pinsert[groot2]) not installed")

from pinsert.app import groot2  # noqa: E402
from pinsert.app.cli import main  # noqa: E402
from pinsert.app.groot2 import Groot2Error, Groot2Publisher, bind_behaviours, serving  # noqa: E402
from pinsert.base.clock import SimClock  # noqa: E402
from pinsert.bt.btcpp import export_xml  # noqa: E402
from pinsert.bt.loader import load_tree  # noqa: E402
from pinsert.bt.runner import Runner  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHAPES = ROOT / "tests" / "fixtures" / "groot2" / "shapes.yaml"
DEMO = ROOT / "trees" / "demo.yaml"


@pytest.fixture(autouse=True)
def _clean_blackboard() -> Iterator[None]:
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def publisher(path: Path | str, xml: str | None = None) -> Groot2Publisher:
    """A publisher of the tree file ``path`` on a free pair of ports."""
    xml = xml if xml is not None else export_xml(path)
    for _ in range(50):
        try:
            return Groot2Publisher(xml, random.randrange(20000, 60000, 2))
        except Groot2Error:
            continue
    raise AssertionError("no free pair of ports")


def free_port() -> int:
    pub = publisher(SHAPES)
    pub.close()
    return pub.port


def ask(port: int, kind: str, *parts: bytes, uid: int = 0x01020304, header: bytes | None = None) -> list[bytes]:
    """One request to the Groot2 server on ``port``; its reply's frames."""
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.RCVTIMEO, 3000)
    s.connect(f"tcp://127.0.0.1:{port}")
    try:
        code = ord(kind)
        s.send_multipart([header if header is not None else struct.pack("<BBI", 2, code, uid), *parts])
        return list(s.recv_multipart())
    finally:
        s.close()


def run_tree(path: Path, pub: Groot2Publisher, pre_tick: list[Callable[[Runner], None]] | None = None) -> Any:
    tree = load_tree(path)
    return Runner(tree.root, SimClock(), 1000.0, pre_tick=pre_tick or [], post_tick=[pub.on_tick]).run()


# --------------------------------------------------------------------------------------------
# BehaviorTree.CPP's own publisher (behaviortreepy)
# --------------------------------------------------------------------------------------------


def equivalent_btcpp(xml: str) -> tuple[str, set[str]]:
    """pinsert's export as a tree BT.CPP can build from simple actions: skills keep their tag and
    name but no ports, subtrees their ID and name; no model (its ports would be mandatory)."""
    root = ET.fromstring(xml)
    model = root.find("TreeNodesModel")
    assert model is not None
    skills = {str(e.get("ID")) for e in model if e.tag in ("Action", "Condition")}
    custom = {str(e.get("ID")) for e in model if e.tag == "Decorator"}  # ForEach, RunOnceOnSuccess
    root.remove(model)
    for el in root.iter():
        if el.tag in skills or el.tag in custom or el.tag == "SubTree":
            keep = ("name", "ID") if el.tag == "SubTree" else ("name",)
            el.attrib = {k: v for k, v in el.attrib.items() if k in keep}
    return ET.tostring(root, encoding="unicode"), skills


@pytest.fixture
def btcpp() -> Iterator[tuple[Any, Any, int]]:
    """BT.CPP's Groot2Publisher serving the shapes tree after one tick (tree, publisher, port)."""
    bt = pytest.importorskip("behaviortreepy", reason="behaviortreepy (BT.CPP 4's binding) not installed")
    if not bt.GROOT2_AVAILABLE:
        pytest.skip("behaviortreepy built without Groot2")
    xml, skills = equivalent_btcpp(export_xml(SHAPES))
    outcome = {"succeed": bt.NodeStatus.SUCCESS, "fail": bt.NodeStatus.FAILURE}
    factory = bt.BehaviorTreeFactory()
    for skill in skills:
        factory.register_simple_action(skill, lambda node, s=outcome[skill]: s)
    factory.register_behavior_tree_from_text(xml)
    tree = factory.create_tree(ET.fromstring(xml).get("main_tree_to_execute"))
    port = free_port()
    pub = bt.Groot2Publisher(tree, port)
    assert tree.tick_once() == bt.NodeStatus.FAILURE  # "Last" fails the tree, as in pinsert
    yield tree, pub, port
    del pub


@pytest.fixture
def ours() -> Iterator[Groot2Publisher]:
    """pinsert's publisher of the shapes tree after it ran."""
    pub = publisher(SHAPES)
    try:
        result = run_tree(SHAPES, pub)
        assert result.status == py_trees.common.Status.FAILURE and result.ticks == 1
        yield pub
    finally:
        pub.close()


def blocks(xml: str) -> list[tuple[str | None, str | None, list[tuple[str, str | None, str | None, str | None]]]]:
    """A FULLTREE reply's trees: (ID, _fullpath, every element's (tag, name, _uid, _fullpath))."""
    root = ET.fromstring(xml)
    out = []
    for bt in root.findall("BehaviorTree"):
        nodes = [(e.tag, e.get("name") if e.tag != "SubTree" else None, e.get("_uid"), e.get("_fullpath"))
                 for e in bt.iter() if e is not bt]
        out.append((bt.get("ID"), bt.get("_fullpath"), nodes))
    return out


def statuses(buf: bytes) -> list[tuple[int, int]]:
    assert len(buf) % 3 == 0
    return [struct.unpack_from("<HB", buf, i) for i in range(0, len(buf), 3)]


def test_the_same_tree_as_btcpp_serves_it(ours: Groot2Publisher, btcpp: tuple[Any, Any, int]) -> None:
    theirs = ask(btcpp[2], "T", uid=77)
    mine = ask(ours.port, "T", uid=77)
    assert len(mine) == len(theirs) == 2
    assert mine[0][:6] == theirs[0][:6] == struct.pack("<BBI", 2, ord("T"), 77)
    assert len(mine[0]) == len(theirs[0]) == 22
    assert blocks(mine[1].decode()) == blocks(theirs[1].decode())  # instances, paths, UIDs, names
    paths = [p for _, p, _ in blocks(mine[1].decode())]
    assert paths[0] == "" and "try_a" in paths and any(p and p.endswith("/inner") for p in paths)


def test_the_same_status_buffer_as_btcpp(ours: Groot2Publisher, btcpp: tuple[Any, Any, int]) -> None:
    theirs = statuses(ask(btcpp[2], "S")[1])
    mine = statuses(ask(ours.port, "S")[1])
    assert [u for u, _ in mine] == [u for u, _ in theirs]  # the same UIDs in the same order
    # BT.CPP resets a finished branch to IDLE_FROM_<status> (10 + status); py_trees keeps the
    # status: the outcome is the status modulo 10, and a node never ticked is IDLE in both.
    assert [(u, s % 10) for u, s in mine] == [(u, s % 10) for u, s in theirs]
    assert {s % 10 for _, s in mine} == {0, 2, 3}
    never = [u for u, s in theirs if s == 0]
    assert len(never) == 1  # "Never", after the failing "Last"


def test_blackboard_names_as_btcpp_answers_them(ours: Groot2Publisher, btcpp: tuple[Any, Any, int]) -> None:
    instances = [p or "top_main" for _, p, _ in blocks(ask(btcpp[2], "T")[1].decode())]
    names = ";".join([*instances, "no_such_tree"]).encode()
    theirs = ask(btcpp[2], "B", names)
    mine = ask(ours.port, "B", names)
    assert len(mine) == len(theirs) == 2
    assert mine[0][:6] == theirs[0][:6]
    a, b = msgpack.unpackb(mine[1]), msgpack.unpackb(theirs[1])
    assert sorted(a) == sorted(b) == sorted(instances)  # an unknown name is left out by both
    assert all(v is None or isinstance(v, dict) for v in a.values())


SHIPPED = sorted((ROOT / "trees").glob("*.yaml"))


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_tree_laid_out_as_btcpp_lays_it_out(path: Path) -> None:
    """BT.CPP instantiates the same tree (skills as simple actions): the same trees in the same
    order, the same nodes with the same UIDs, the same status buffer. One difference, on
    purpose: where a subtree is used twice under one parent with the same name, BT.CPP 4.10
    refuses the tree (this older BT.CPP gives both instances one path, which Groot2 cannot tell
    apart); pinsert keeps the tree and gives the second instance's path its UID."""
    bt = pytest.importorskip("behaviortreepy", reason="behaviortreepy (BT.CPP 4's binding) not installed")
    xml = export_xml(path)
    equivalent, skills = equivalent_btcpp(xml)
    factory = bt.BehaviorTreeFactory()
    for skill in skills:
        factory.register_simple_action(skill, lambda node: bt.NodeStatus.SUCCESS)
    for tag in ("ForEach", "RunOnceOnSuccess"):
        factory.register_simple_decorator(tag, lambda status, node: status)
    factory.register_behavior_tree_from_text(equivalent)
    tree = factory.create_tree(ET.fromstring(equivalent).get("main_tree_to_execute"))
    port = free_port()
    theirs_pub = bt.Groot2Publisher(tree, port)
    ours = publisher(path, xml)
    try:
        theirs, mine = blocks(ask(port, "T")[1].decode()), blocks(ask(ours.port, "T")[1].decode())
        assert ask(ours.port, "S")[1] == ask(port, "S")[1]  # UIDs, order, all IDLE
    finally:
        ours.close()
        del theirs_pub

    def same_path(t: str | None, m: str | None) -> bool:
        return t == m or (t is not None and m is not None and m.startswith(t + "::") and m in renamed)

    renamed = {p for _, p, _ in mine} - {p for _, p, _ in theirs}
    assert len(mine) == len(theirs)
    for (tid, tpath, tnodes), (mid, mpath, mnodes) in zip(theirs, mine, strict=True):
        assert tid == mid and same_path(tpath, mpath)
        assert [n[:3] for n in tnodes] == [n[:3] for n in mnodes]
        assert all(same_path(t[3], m[3]) for t, m in zip(tnodes, mnodes, strict=True))
    theirs_paths = [p for _, p, _ in theirs]
    for m in renamed:  # only the second of two instances BT.CPP gave one path
        assert theirs_paths.count(m.rpartition("::")[0]) >= 2, m
    paths = [p for _, p, _ in mine]
    assert len(paths) == len(set(paths))  # every instance told apart


REQUESTS: list[tuple[str, str, tuple[bytes, ...]]] = [
    ("hooks dump", "D", ()),
    ("remove all hooks", "A", ()),
    ("disable all hooks", "X", ()),
    ("remove a hook there is not", "R", (b'{"uid": 2, "position": 0}',)),
    ("unlock a breakpoint there is not", "U", (b'{"uid": 2, "position": 0, "desired_status": "SUCCESS", '
                                               b'"remove_when_done": true}',)),
    ("blackboard without names", "B", ()),
    ("hook insert without the hook", "I", ()),
    ("an unknown request", "Q", ()),
    ("start recording", "r", (b"start",)),
    ("transitions", "t", ()),
    ("stop recording", "r", (b"stop",)),
    ("a status request with a stray part", "S", (b"stray",)),
]


@pytest.mark.parametrize(("what", "kind", "parts"), REQUESTS, ids=[r[0] for r in REQUESTS])
def test_every_request_answered_in_btcpps_form(
    ours: Groot2Publisher, btcpp: tuple[Any, Any, int], what: str, kind: str, parts: tuple[bytes, ...]
) -> None:
    theirs = ask(btcpp[2], kind, *parts, uid=0xDEADBEEF)
    mine = ask(ours.port, kind, *parts, uid=0xDEADBEEF)
    assert len(mine) == len(theirs), what
    if theirs[0] == b"error":
        assert mine == theirs  # the C++ publisher's own message
        return
    assert mine[0][:6] == theirs[0][:6] and len(mine[0]) == len(theirs[0]) == 22
    assert mine[0][6:] == ours.tree_uuid
    if kind == "D":
        assert json.loads(mine[1]) == json.loads(theirs[1]) == []
    if kind == "r" and parts == (b"start",):
        assert mine[1].isdigit() and theirs[1].isdigit()
        assert abs(int(mine[1]) - int(theirs[1])) < 60_000_000  # both the wall clock in microseconds
    if kind == "S":
        assert [u for u, _ in statuses(mine[1])] == [u for u, _ in statuses(theirs[1])]


def test_a_wrong_header_answered_as_btcpp(ours: Groot2Publisher, btcpp: tuple[Any, Any, int]) -> None:
    for header in (b"\x02S", b"\x02S\x00\x00\x00\x00\x00"):
        assert ask(ours.port, "S", header=header) == ask(btcpp[2], "S", header=header) == [
            b"error", b"wrong request header"]


def test_breakpoints_are_refused_where_btcpp_accepts_them(
    ours: Groot2Publisher, btcpp: tuple[Any, Any, int]
) -> None:
    """The one request answered differently, on purpose: pinsert has no breakpoints, so a hook is
    refused with an error reply (the form BT.CPP uses for a failed request) rather than
    accepted and never hit."""
    hook = json.dumps({"enabled": True, "uid": 2, "mode": 0, "once": False, "desired_status": "SKIPPED",
                       "position": 0}).encode()
    theirs = ask(btcpp[2], "I", hook)
    assert len(theirs) == 1 and len(theirs[0]) == 22
    ask(btcpp[2], "A")  # BT.CPP would stop at the breakpoint: take it away again
    mine = ask(ours.port, "I", hook)
    assert mine[0] == b"error" and b"breakpoint" in mine[1]
    assert json.loads(ask(ours.port, "D")[1]) == []


# --------------------------------------------------------------------------------------------
# btview, a client of the protocol, watching a running pinsert tree
# --------------------------------------------------------------------------------------------


class Held:
    """A run of ``path`` on a thread, held before tick ``at`` until released."""

    def __init__(self, path: Path, at: int) -> None:
        self.pub = publisher(path)
        self.tree = load_tree(path)
        self.reached, self.go = threading.Event(), threading.Event()
        self.result: Any = None

        def hold(r: Runner) -> None:
            if r.ticks == at - 1:
                self.reached.set()
                self.go.wait(30)

        self.runner = Runner(self.tree.root, SimClock(), 1000.0, pre_tick=[hold], post_tick=[self.pub.on_tick])
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()
        assert self.reached.wait(30)

    def _run(self) -> None:
        try:
            self.result = self.runner.run()
        finally:
            self.pub.close()

    def release(self) -> Any:
        self.go.set()
        self.thread.join(30)
        assert not self.thread.is_alive()
        return self.result


@pytest.fixture
def held() -> Iterator[Held]:
    h = Held(DEMO, 60)  # cycle 1 of the demo at work: a wait RUNNING under a parallel
    yield h
    h.release()


def test_btview_shows_the_running_tree_and_its_statuses(held: Held) -> None:
    client_mod = pytest.importorskip("btview.client", reason="btview not installed")
    from btview.model import NodeStatus

    client = client_mod.Groot2Client(port=held.pub.port, timeout_ms=3000)
    try:
        model = client.fetch_tree()
        polled = client.poll()
    finally:
        client.close()
    assert polled is not None
    nodes = list(model.walk())
    by_uid = bind_behaviours(held.pub.live, held.tree.root)
    assert sorted(n.uid for n in nodes) == sorted(by_uid)  # every node, each UID once
    expected = {u: {"RUNNING": NodeStatus.RUNNING, "SUCCESS": NodeStatus.SUCCESS, "FAILURE": NodeStatus.FAILURE,
                    "INVALID": NodeStatus.IDLE}[b.status.name] for u, b in by_uid.items()}
    assert {u: s.status for u, s in polled.statuses.items()} == expected
    running = {n.name for n in nodes if polled.statuses[n.uid].status == NodeStatus.RUNNING}
    assert {"Work", "Cycles", "demo"} <= running
    skills = {n.name: n.registration for n in nodes if n.name in ("Work", "Report", "Count")}
    assert skills == {"Work": "wait", "Report": "log_message", "Count": "count"}


def test_btview_cli_snapshot_of_a_running_tree(held: Held) -> None:
    pytest.importorskip("btview", reason="btview not installed")
    env = {**os.environ, "COLUMNS": "140", "NO_COLOR": "1", "TERM": "dumb"}
    out = subprocess.run([sys.executable, "-m", "btview", "snapshot", "--port", str(held.pub.port), "--uid",
                          "--no-legend"], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = {line.split("#")[0].split()[-2]: line for line in out.stdout.splitlines() if "#" in line and "[" in line}
    assert "RUNNING" in lines["Work"] and "SUCCESS" in lines["Report"] and "IDLE" in lines["Count"]
    assert "IDLE" in lines["Recover"]


def test_btview_reads_the_blackboard_of_a_running_tree(held: Held) -> None:
    client_mod = pytest.importorskip("btview.client", reason="btview not installed")
    client = client_mod.Groot2Client(port=held.pub.port, timeout_ms=3000)
    try:
        names = [p or str(tid) for tid, p, _ in blocks(client.fetch_tree_xml())]
        got = client.fetch_blackboard(names)
    finally:
        client.close()
    assert names == ["demo_main", "cycle::5"]
    assert got == {"demo_main": {"cycles": 3, "cycle_time": 0.2, "armed": True}, "cycle::5": None}
    # pinsert's constants (/_const/...) and other namespaces are not the main tree's entries


def test_statuses_change_as_the_run_goes_on_and_end_with_it(held: Held) -> None:
    before = statuses(ask(held.pub.port, "S")[1])
    result = held.release()
    assert result.ok
    after = statuses(held.pub.status_buffer())
    assert [u for u, _ in before] == [u for u, _ in after]
    assert before != after and dict(after)[1] == groot2.SUCCESS
    with pytest.raises(zmq.ZMQError):  # the server is gone: nothing answers
        ctx = zmq.Context.instance()
        s = ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVTIMEO, 300)
        try:
            s.connect(f"tcp://127.0.0.1:{held.pub.port}")
            s.send_multipart([struct.pack("<BBI", 2, ord("S"), 1)])
            s.recv_multipart()
        finally:
            s.close()


# --------------------------------------------------------------------------------------------
# Hostile requests, the ends of a run, the command line
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("kind", "parts"), [
    ("B", (b"\xff\xfe",)),  # not UTF-8
    ("U", (b"not json",)),
    ("R", (b"{",)),
    ("I", (b"[1, 2",)),
    ("B", (b"a", b"b")),  # three parts
])
def test_hostile_requests_get_an_error_reply_and_the_server_goes_on(
    ours: Groot2Publisher, kind: str, parts: tuple[bytes, ...]
) -> None:
    reply = ask(ours.port, kind, *parts)
    assert reply[0] == b"error" and len(reply) == 2 and reply[1]
    assert len(ask(ours.port, "S")[1]) == 3 * len(ours.live.order)


def test_a_blackboard_value_that_cannot_be_shown_gets_an_error_reply(ours: Groot2Publisher) -> None:
    class Hostile:
        def __repr__(self) -> str:
            raise RuntimeError("no repr for you")

    py_trees.blackboard.Blackboard.set("/hostile", Hostile())
    assert ask(ours.port, "B", b"top_main") == [b"error", b"no repr for you"]
    assert len(ask(ours.port, "S")[1]) == 3 * len(ours.live.order)  # still serving


def test_transitions_recorded_while_recording(ours: Groot2Publisher) -> None:
    assert ask(ours.port, "r", b"start")[1].isdigit()
    tree = load_tree(SHAPES)
    Runner(tree.root, SimClock(), 1000.0, post_tick=[ours.on_tick]).run()  # a second run: attaches anew
    raw = ask(ours.port, "t")[1]
    assert len(raw) % 9 == 0 and raw
    got = [(struct.unpack_from("<H", raw, i + 6)[0], raw[i + 8]) for i in range(0, len(raw), 9)]
    assert {u for u, _ in got} <= set(ours.live.order)
    assert {s for _, s in got} <= {groot2.IDLE, groot2.RUNNING, groot2.SUCCESS, groot2.FAILURE}
    assert ask(ours.port, "t")[1] == b""  # taken once
    assert len(ask(ours.port, "r", b"stop")) == 1


def test_watching_changes_nothing_in_the_run() -> None:
    def run(watch: bool) -> tuple[Any, list[str]]:
        py_trees.blackboard.Blackboard.clear()
        tree = load_tree(DEMO)
        pub = publisher(DEMO) if watch else None
        try:
            result = Runner(tree.root, SimClock(), 1000.0, post_tick=[pub.on_tick] if pub else []).run()
        finally:
            if pub is not None:
                pub.close()
        return result, [f"{b.name}:{b.status.name}" for b in tree.root.iterate()]

    assert run(True) == run(False)


def test_without_pyzmq_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "zmq", None)
    with pytest.raises(Groot2Error, match=r"pip install 'pinsert\[groot2\]'"):
        Groot2Publisher(export_xml(SHAPES), 1667)


def test_a_tree_of_another_shape_is_refused() -> None:
    pub = publisher(DEMO)
    try:
        with pytest.raises(Groot2Error, match="does not match its XML"):
            pub.attach(load_tree(SHAPES).root)
    finally:
        pub.close()


def test_the_sockets_close_however_the_run_ends() -> None:
    port = free_port()

    def boom(r: Runner) -> None:
        if r.ticks == 3:
            raise RuntimeError("a bug in a handler")

    with pytest.raises(RuntimeError), serving(str(port), DEMO) as handlers:
        tree = load_tree(DEMO)
        Runner(tree.root, SimClock(), 1000.0, pre_tick=[boom], post_tick=handlers).run()
    Groot2Publisher(export_xml(SHAPES), port).close()  # both ports free again
    with serving(None, SHAPES) as none:
        assert none == []


def test_cli_run_groot2_serves_the_tree_while_it_runs(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    port = free_port()
    fetched: list[bytes] = []
    real = Groot2Publisher.on_tick

    def on_tick(self: Groot2Publisher, runner: Runner) -> None:
        real(self, runner)
        if runner.ticks == 5:
            fetched.extend(ask(self.port, "T"))
            fetched.extend(ask(self.port, "S"))

    monkeypatch.setattr(Groot2Publisher, "on_tick", on_tick)
    assert main(["run", str(DEMO), "--no-cell", "--groot2", str(port), "--out", str(tmp_path / "run")]) == 0
    assert len(fetched) == 4 and b"_uid" in fetched[1] and statuses(fetched[3])[0] == (1, groot2.RUNNING)
    Groot2Publisher(export_xml(DEMO), port).close()  # released


@pytest.mark.parametrize("arg", ["x:y", "70000", ":1667", "0"])
def test_cli_bad_groot2_address_exits_2(arg: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert main(["run", str(DEMO), "--no-cell", "--groot2", arg, "--out", str(tmp_path / "run")]) == 2
    assert "--groot2" in capsys.readouterr().err


def test_cli_port_in_use_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pub = publisher(DEMO)
    try:
        assert main(["run", str(DEMO), "--no-cell", "--groot2", str(pub.port), "--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert f"cannot serve on 127.0.0.1:{pub.port}" in err and "Traceback" not in err
    finally:
        pub.close()
