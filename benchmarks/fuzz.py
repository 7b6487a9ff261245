"""Fuzz the readers of every file a user gives pinsert (issue 12): trees, cells, connectors, jobs, tick logs.

    python -m benchmarks.fuzz [--n 2000] [--seed 0] [--timeout 10] [--memory-mb 2048] [--save DIR] [--json]

Each case takes one file of the corpus -- the shipped trees (``trees/``, ``trees/lib/``),
configs (``configs/cells``, ``configs/connectors``, ``configs/jobs``) and a tick log recorded
from ``trees/demo.yaml`` -- and mutates it one to three times, in its structure (drop,
duplicate, rename or retype a key, swap two values, nest a value ~50-250 deep, put an alias
bomb, a recursive alias or an unusual YAML tag in a value) or in its bytes (flip a bit,
truncate, insert a YAML-ish or binary snippet, delete or duplicate a span, duplicate or swap
lines). The case is then read as a user would: ``pinsert validate`` for trees and jobs, the
cell config reader (:func:`pinsert.hal.cellconfig.read_cell_config` and ``cell_values``),
:func:`pinsert.perception.connector.load_connector`, ``pinsert show`` (and ``--tick N``).

Every outcome must be exit 0, 1 or 2 with a message: never 3 (a bug), never a traceback,
never longer than ``--timeout`` seconds, never more memory than ``--memory-mb`` (the cases
run in a worker process under ``RLIMIT_AS``; a worker that hangs or dies is replaced and
the case recorded). Anything else is a *finding*, printed with its mutations (``--save DIR``
writes each finding's file for a rerun). ``tests/test_fuzz.py`` drives the same mutations
from hypothesis with a small count.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import io
import json
import os
import random
import re
import selectors
import subprocess
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
KINDS = ("tree", "job", "cell", "connector", "ticklog", "results")
RESULTS = {"job": "demo", "wires": [
    {"wire": "W1", "hole": 1, "entered_hole": 1, "inserted": True, "outcome": "inserted"},
    {"wire": "W2", "hole": 5, "entered_hole": None, "inserted": False, "outcome": "not attempted"},
]}
"""A job's ``results.json`` as ``pinsert show`` reads it beside a tick log (the fields it shows)."""


@dataclass(frozen=True)
class Seed:
    """One file of the corpus: its kind and its path relative to a project folder."""

    kind: str
    name: str
    data: bytes


@dataclass(frozen=True)
class Case:
    """A mutated file, and the mutations that made it."""

    seed: Seed
    data: bytes
    mutations: tuple[str, ...]

    def label(self) -> str:
        """``tree trees/demo.yaml: flip@120, drop:root.sequence``."""
        return f"{self.seed.kind} {self.seed.name}: {', '.join(self.mutations)}"


@dataclass
class Outcome:
    """How reading one case ended."""

    status: int
    message: str
    seconds: float
    problem: str = ""
    """Empty when the outcome is acceptable; else what is wrong (exit 3, traceback, hang, ...)."""

    @property
    def ok(self) -> bool:
        """Exit 0, 1 or 2 with a message, in time, in memory."""
        return not self.problem


# -- the corpus ---------------------------------------------------------------------------------


def record_ticklog(folder: Path) -> bytes:
    """A tick log of ``trees/demo.yaml`` run with no cell (recorded in-process)."""
    from pinsert.app.cli import main

    out = folder / "recorded"
    with contextlib.redirect_stdout(io.StringIO()):
        status = main(["run", str(ROOT / "trees" / "demo.yaml"), "--no-cell", "--out", str(out)])
    if status != 0:
        raise RuntimeError(f"recording the demo tree's tick log failed (exit {status})")
    return (out / "ticks.jsonl").read_bytes()


def corpus(folder: Path) -> list[Seed]:
    """The shipped trees and configs, and a freshly recorded tick log."""
    seeds: list[Seed] = []
    for kind, sub in (("tree", "trees"), ("cell", "configs/cells"), ("connector", "configs/connectors"),
                      ("job", "configs/jobs")):
        for path in sorted((ROOT / sub).rglob("*.yaml")):
            seeds.append(Seed(kind, str(path.relative_to(ROOT)), path.read_bytes()))
    seeds.append(Seed("ticklog", "ticks.jsonl", record_ticklog(folder)))
    seeds.append(Seed("results", "results.json", json.dumps(RESULTS, indent=1).encode()))
    return seeds


# -- mutations ----------------------------------------------------------------------------------

SNIPPETS = [b"{", b"}", b"[", b"]", b": ", b"- ", b"&a ", b"*a ", b"*nowhere", b"!!python/object/apply:os.system [x]",
            b"\t", b"\x00", b"\xff\xfe", b"\n  - ", b"'", b'"', b"%YAML 1.1\n", b"---\n", b"...\n", b"<<: *a\n",
            b"? ", b"|\n", b">-\n", b"#", b"\\u0000", b"\r", b"\xe2\x80\xae", b"NaN", b"Infinity", b"1" * 5000]
YAML_VALUES = ["!!binary aGVsbG8=", "!!timestamp 2001-12-14t21:59:43.10-05:00", "!!set {a: null, b: null}",
               "!!omap [a: 1, b: 2]", "!!python/name:os.system", "!!int x", "!!float nan", "!!str 3", ".nan",
               ".inf", "-.inf", "0x1F", "1e400", "~", "'{x}'", '"{}"', "*nowhere", "!!null x", "1" * 5000,
               "[a, {b: [c, {d: e}]}]", "{x: 1, x: 2}", "'/dev/zero'", "'../../../../../etc/passwd'", "-1",
               "99999999999999999999999999", "''", "'" + "x" * 20000 + "'", "{<<: [1, 2]}", "? [a]\n  : b"]
PLAIN_VALUES: list[Any] = [None, True, False, 0, -1, 2**70, 1e308, 0.5, "", "x", "{key}", "{}", [], {}, [1, [2]],
                           {"a": 1}, "sequence", "skill", "root", "nan"]


def _paths(value: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every (container path, key) in a loaded document, outermost first."""
    out: list[tuple[Any, ...]] = []
    if isinstance(value, dict):
        items: Sequence[tuple[Any, Any]] = list(value.items())
    elif isinstance(value, list):
        items = list(enumerate(value))
    else:
        return out
    for k, v in items:
        out.append((*prefix, k))
        out.extend(_paths(v, (*prefix, k)))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _bomb(rng: random.Random, tag: str) -> str:
    if rng.random() < 0.2:
        return f"&{tag}r [*{tag}r]"  # an alias inside its own anchor
    levels = [f"&{tag}0 [1,1,1,1,1,1,1,1,1]"]
    levels += [f"&{tag}{i} [{','.join([f'*{tag}{i - 1}'] * 9)}]" for i in range(1, rng.randint(1, 9))]
    return "[" + ", ".join(levels) + "]"


def _snippet(rng: random.Random, n: int) -> tuple[str, str]:
    """Text to put in a value, and what it is."""
    roll = rng.random()
    if roll < 0.25:
        depth = rng.randint(50, 250)
        open_, close = ("[", "]") if rng.random() < 0.5 else ("{a: ", "}")
        return open_ * depth + "1" + close * depth, f"nest{depth}"
    if roll < 0.5:
        return _bomb(rng, f"b{n}x"), "alias"
    value = rng.choice(YAML_VALUES)
    return value, f"yaml:{value[:20]}"


def mutate_structure(rng: random.Random, text: str) -> tuple[str, str] | None:
    """One structural mutation of a YAML document, or None when it does not parse."""
    try:
        doc = yaml.safe_load(text)
    except (yaml.YAMLError, ValueError, RecursionError):
        return None
    paths = _paths(doc)
    if not paths:
        return None
    path = rng.choice(paths)
    parent, key = _get(doc, path[:-1]), path[-1]
    op = rng.choice(["drop", "retype", "swap", "rename", "snippet", "snippet", "duplicate"])
    where = ".".join(str(p) for p in path)[:60]
    sentinels: dict[str, str] = {}
    if op == "drop":
        del parent[key]
    elif op == "retype":
        parent[key] = rng.choice(PLAIN_VALUES)
    elif op == "swap":
        other = rng.choice(paths)
        with contextlib.suppress(KeyError, IndexError, TypeError):
            a, b = _get(doc, other[:-1]), other[-1]
            parent[key], a[b] = a[b], parent[key]
    elif op == "rename" and isinstance(parent, dict):
        new = rng.choice([str(key) + "x", str(key)[:-1], "name", "child", "params", "root", "type", "1"])
        parent[new] = parent.pop(key)
    elif op == "duplicate" and isinstance(parent, list):
        parent.insert(key, parent[key])
    else:
        snippet, what = _snippet(rng, len(sentinels))
        sentinels["__S0__"] = snippet
        parent[key] = "__S0__"
        op = what
    try:
        out = yaml.safe_dump(doc, sort_keys=False, allow_unicode=True, width=10_000)
    except (yaml.YAMLError, RecursionError, ValueError):
        return None
    for s, snippet in sentinels.items():
        out = out.replace(s, snippet)
    return out, f"{op}:{where}"


def mutate_bytes(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    """One byte-level mutation."""
    n = len(data)
    pos = rng.randint(0, max(n - 1, 0))
    op = rng.choice(["flip", "truncate", "insert", "insert", "delete", "dup_span", "dup_line", "swap_lines"])
    if op == "flip" and n:
        return data[:pos] + bytes([data[pos] ^ (1 << rng.randint(0, 7))]) + data[pos + 1 :], f"flip@{pos}"
    if op == "truncate":
        return data[:pos], f"truncate@{pos}"
    if op == "insert":
        snippet = rng.choice(SNIPPETS) if rng.random() < 0.8 else bytes(rng.randrange(256) for _ in range(8))
        return data[:pos] + snippet + data[pos:], f"insert@{pos}:{snippet[:12]!r}"
    if op in ("delete", "dup_span"):
        end = min(n, pos + rng.randint(1, 200))
        rest = data[end:] if op == "delete" else data[pos:]
        return data[:pos] + rest, f"{op}@{pos}-{end}"
    lines = data.splitlines(keepends=True)
    if not lines:
        return data, "nothing"
    i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
    if op == "dup_line":
        lines.insert(j, lines[i])
    else:
        lines[i], lines[j] = lines[j], lines[i]
    return b"".join(lines), f"{op}:{i},{j}"


JSON_VALUES: list[Any] = [None, True, 0, -1, 2**70, 1e308, "", "x", "RUNNING", [], {}, [1, [2]], {"a": 1}, [[["x"]]],
                          {"0": "SUCCESS"}, ["WARNING", "x", "y"], float("nan"), float("inf")]


def mutate_ticklog_line(rng: random.Random, data: bytes) -> tuple[bytes, str] | None:
    """One structural mutation of one JSON line of a tick log, or None when the line is not JSON."""
    lines = data.splitlines(keepends=True)
    if not lines:
        return None
    i = 0 if rng.random() < 0.3 else rng.randrange(len(lines))
    try:
        rec = json.loads(lines[i])
    except ValueError:
        return None
    paths = _paths(rec)
    if rng.random() < 0.1 or not paths:
        del lines[i]
        return b"".join(lines), f"drop_line:{i}"
    path = rng.choice(paths)
    parent, key = _get(rec, path[:-1]), path[-1]
    op = rng.choice(["drop", "retype", "retype", "swap", "deep"])
    if op == "drop":
        del parent[key]
    elif op == "retype":
        parent[key] = rng.choice(JSON_VALUES)
    elif op == "swap":
        other = rng.choice(paths)
        with contextlib.suppress(KeyError, IndexError, TypeError):
            a, b = _get(rec, other[:-1]), other[-1]
            parent[key], a[b] = a[b], parent[key]
    else:
        parent[key] = "__DEEP__"
    text = json.dumps(rec)
    if op == "deep":
        depth = rng.choice([50, 500, 5000, 100_000])
        text = text.replace('"__DEEP__"', "[" * depth + "]" * depth)
        op = f"deep{depth}"
    lines[i] = text.encode() + b"\n"
    return b"".join(lines), f"{op}:{i}:{'.'.join(str(p) for p in path)[:40]}"


def mutate(rng: random.Random, seed: Seed) -> Case:
    """Apply one to three mutations (structure or bytes) to ``seed``."""
    data = seed.data
    done: list[str] = []
    for step in range(rng.choice([1, 1, 1, 2, 3])):
        result: tuple[Any, str] | None = None
        if step == 0 and rng.random() < 0.6:  # parsing a mutated file here could expand its alias bomb
            if seed.kind in ("ticklog", "results"):
                result = mutate_ticklog_line(rng, data)
            else:
                with contextlib.suppress(UnicodeDecodeError):
                    got = mutate_structure(rng, data.decode("utf-8"))
                    result = (got[0].encode("utf-8", "surrogatepass"), got[1]) if got else None
        if result is None:
            result = mutate_bytes(rng, data)
        data, what = result
        done.append(what)
    return Case(seed, data, tuple(done))


# -- reading one case (in the worker) ---------------------------------------------------------


def _cli(argv: list[str]) -> tuple[int, str]:
    from pinsert.app.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        status = main(argv)
    return status, err.getvalue()


def _call(fn: Callable[[], Any]) -> tuple[int, str]:
    from pinsert.base.errors import PinsertError

    try:
        fn()
    except PinsertError as exc:
        return 2, str(exc)
    except Exception as exc:
        return 3, f"pinsert: internal error: {type(exc).__name__}: {exc}"[:2000]
    return 0, ""


def read_case(kind: str, path: Path, tick: int) -> tuple[int, str]:
    """Read the file at ``path`` as a user would; the exit status and the message.

    Two kinds check the harness itself: ``selftest-hang`` sleeps for a minute, ``selftest-memory``
    allocates without end (the worker's limit makes that a MemoryError).
    """
    if kind == "selftest-hang":
        time.sleep(60)
    if kind == "selftest-memory":
        hog = [bytearray(1 << 24) for _ in range(1 << 20)]
        return 0, str(len(hog))
    if kind in ("tree", "job"):
        return _cli(["validate", str(path)])
    if kind == "cell":
        from pinsert.hal.cellconfig import cell_values, read_cell_config

        return _call(lambda: cell_values(read_cell_config(path)))
    if kind == "connector":
        from pinsert.perception.connector import load_connector

        return _call(lambda: load_connector(path))
    status, message = _cli(["show", str(path)])
    if status == 0:
        status, message = _cli(["show", str(path), "--tick", str(tick)])
    return status, message


_TICKLOG = b""
"""The intact tick log a ``results`` case is shown with (sent once to the worker)."""


def _place(case_dir: Path, kind: str, name: str, data: bytes) -> Path:
    """Write the case where it belongs; the file to read (a library tree is read through a tree that includes it)."""
    target = case_dir / name
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data)
    if kind == "results":  # read by pinsert show beside an intact tick log
        log = case_dir / "ticks.jsonl"
        log.write_bytes(_TICKLOG)
        return log
    if kind == "tree" and name.startswith("trees/lib/"):
        main = case_dir / "trees" / "harness.yaml"
        main.write_bytes((ROOT / "trees" / "harness.yaml").read_bytes())
        return main
    return target


def worker(memory_mb: int) -> None:
    """Read cases from stdin (one JSON line each) and answer each with its outcome, under a memory limit."""
    import logging
    import resource
    import shutil

    limit = memory_mb << 20
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    logging.disable(logging.CRITICAL)  # the reader's warnings are part of the outcome only through stderr
    import pinsert.app.cli  # noqa: F401  (imported before the first case: its cost is not a case's)

    base = Path(tempfile.mkdtemp(prefix="pinsert-fuzz-"))
    os.chdir(base)
    sys.stdout.write("ready\n")
    sys.stdout.flush()
    try:
        global _TICKLOG
        for line in sys.stdin:
            req = json.loads(line)
            if "ticklog" in req:
                _TICKLOG = base64.b64decode(req["ticklog"])
            case_dir = base / f"case{req['n']}"
            path = _place(case_dir, req["kind"], req["name"], base64.b64decode(req["data"]))
            start = time.perf_counter()
            try:
                status, message = read_case(req["kind"], path, req["tick"])
            except MemoryError:
                status, message = 3, "MemoryError"
            reply = {"status": status, "length": len(message), "seconds": time.perf_counter() - start,
                     "message": message if len(message) <= 4000 else message[:2000] + " [...] " + message[-2000:]}
            shutil.rmtree(case_dir, ignore_errors=True)
            sys.stdout.write(json.dumps(reply) + "\n")
            sys.stdout.flush()
    finally:
        shutil.rmtree(base, ignore_errors=True)


# -- the parent: a worker with a time limit -----------------------------------------------------


@dataclass
class Worker:
    """A worker process that reads cases; replaced when a case hangs it or kills it."""

    timeout: float = 10.0
    memory_mb: int = 2048
    grace: float = 5.0
    """Seconds allowed beyond ``timeout`` before the worker counts as hung (a module a case imports first)."""
    ticklog: bytes = b""
    """The intact tick log ``results`` cases are shown with (sent to each new worker with its first case)."""
    proc: subprocess.Popen[str] | None = None
    count: int = 0
    restarts: int = field(default=0)
    sent_ticklog: bool = False

    def start(self) -> None:
        """Start (or restart) the worker process."""
        env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
        self.sent_ticklog = False
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.fuzz", "--worker", "--memory-mb", str(self.memory_mb)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
        )
        assert self.proc.stdout is not None
        with selectors.DefaultSelector() as sel:  # wait for its imports: they are no case's time
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            ready = sel.select(120.0)
        if not ready or self.proc.stdout.readline() != "ready\n":
            self._kill()
            raise RuntimeError("the fuzz worker did not start")

    def close(self) -> None:
        """Stop the worker."""
        if self.proc is not None:
            with contextlib.suppress(OSError):
                assert self.proc.stdin is not None
                self.proc.stdin.close()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc = None

    def _kill(self) -> int | None:
        assert self.proc is not None
        self.proc.kill()
        code = self.proc.wait()
        self.proc = None
        self.restarts += 1
        return code

    def run(self, case: Case, tick: int = 5) -> Outcome:
        """Read one case in the worker; the outcome, with ``problem`` set when it is not acceptable."""
        if self.proc is None:
            self.start()
        assert self.proc is not None and self.proc.stdin is not None and self.proc.stdout is not None
        self.count += 1
        req = {"n": self.count, "kind": case.seed.kind, "name": case.seed.name, "tick": tick,
               "data": base64.b64encode(case.data).decode()}
        if not self.sent_ticklog:
            req["ticklog"] = base64.b64encode(self.ticklog).decode()
            self.sent_ticklog = True
        start = time.perf_counter()
        try:
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            code = self._kill()
            return Outcome(-1, "", 0.0, f"the worker died before the case (exit {code})")
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            ready = sel.select(self.timeout + self.grace)
        line = self.proc.stdout.readline() if ready else ""
        seconds = time.perf_counter() - start
        if not ready:
            self._kill()
            return Outcome(-1, "", seconds, f"no answer in {self.timeout + self.grace:.0f} s (a hang)")
        if not line:
            code = self._kill()
            return Outcome(-1, "", seconds, f"the worker died (exit {code}: out of memory past the limit?)")
        reply = json.loads(line)
        return judge(reply["status"], reply["message"], reply["seconds"], self.timeout, reply["length"])


_LOCATED = re.compile(r"^(\S+?):(\d+)(:\d+)?: |^pinsert: |^\S+: ")


MAX_MESSAGE = 20_000
"""The longest message accepted: a message that echoes a value whole (an alias bomb's) is a finding."""


def judge(status: int, message: str, seconds: float, timeout: float, length: int | None = None) -> Outcome:
    """Whether an outcome is acceptable: exit 0, 1 or 2 with a located message of bounded size, in time."""
    length = len(message) if length is None else length
    problem = ""
    if status not in (0, 1, 2):
        problem = f"exit {status}"
    elif "Traceback" in message:
        problem = "a traceback"
    elif status == 2 and not message.strip():
        problem = "exit 2 without a message"
    elif status == 2 and not _LOCATED.match(message.strip().splitlines()[0]):
        problem = "exit 2 without a location (FILE:LINE: or 'pinsert: ')"
    elif length > MAX_MESSAGE:
        problem = f"a message of {length} characters (a value echoed whole?)"
    elif seconds > timeout:
        problem = f"took {seconds:.1f} s (limit {timeout:g} s)"
    return Outcome(status, message, seconds, problem)


# -- the benchmark --------------------------------------------------------------------------------


def run(n: int, seed: int, timeout: float, memory_mb: int, save: Path | None) -> dict[str, Any]:
    """Fuzz ``n`` cases; the figures and the findings."""
    rng = random.Random(seed)
    with tempfile.TemporaryDirectory() as tmp:
        seeds = corpus(Path(tmp))
    w = Worker(timeout=timeout, memory_mb=memory_mb, ticklog=next(s.data for s in seeds if s.kind == "ticklog"))
    w.start()
    w.run(Case(seeds[0], seeds[0].data, ()))  # warm up: the worker's imports are no case's cost
    statuses: Counter[str] = Counter()
    kinds: Counter[str] = Counter()
    findings: list[dict[str, Any]] = []
    slowest = (0.0, "")
    start = time.perf_counter()
    try:
        by_kind = {k: [s for s in seeds if s.kind == k] for k in KINDS}
        for i in range(n):
            case = mutate(rng, rng.choice(by_kind[rng.choice(KINDS)]))  # each kind as often, whatever its files
            out = w.run(case, tick=rng.randint(0, 700))
            kinds[case.seed.kind] += 1
            statuses[str(out.status)] += 1
            if out.seconds > slowest[0]:
                slowest = (out.seconds, case.label())
            if (i + 1) % 100 == 0:
                print(f"{i + 1} cases, {len(findings)} findings", file=sys.stderr, flush=True)
            if not out.ok:
                findings.append({"case": i, "what": case.label(), "problem": out.problem,
                                 "message": out.message.strip()[-300:]})
                if save is not None:
                    save.mkdir(parents=True, exist_ok=True)
                    (save / f"finding{i}-{Path(case.seed.name).name}").write_bytes(case.data)
    finally:
        w.close()
    wall = time.perf_counter() - start
    return {"cases": n, "seed": seed, "seconds": round(wall, 2), "cases_per_s": round(n / wall, 1),
            "by_kind": dict(kinds), "by_exit_status": dict(statuses), "worker_restarts": w.restarts,
            "slowest_case_s": round(slowest[0], 3), "slowest_case": slowest[1],
            "findings": findings}


def main(argv: list[str] | None = None) -> int:
    """Command line: run the benchmark (or, with ``--worker``, be the worker)."""
    p = argparse.ArgumentParser(prog="python -m benchmarks.fuzz", description=__doc__.split("\n\n")[0])
    p.add_argument("--n", type=int, default=2000, help="cases (default 2000)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--timeout", type=float, default=10.0, help="seconds a case may take (default 10)")
    p.add_argument("--memory-mb", type=int, default=2048, help="the worker's address-space limit (default 2048)")
    p.add_argument("--save", type=Path, help="write each finding's file into this folder")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        worker(args.memory_mb)
        return 0
    r = run(args.n, args.seed, args.timeout, args.memory_mb, args.save)
    if args.json:
        print(json.dumps(r, indent=2))
        return 0
    print(f"cases: {r['cases']} in {r['seconds']} s ({r['cases_per_s']} cases/s), seed {r['seed']}")
    print(f"by kind: {r['by_kind']}; by exit status: {r['by_exit_status']}; worker restarts: {r['worker_restarts']}")
    print(f"slowest case: {r['slowest_case_s']} s ({r['slowest_case']})")
    print(f"findings: {len(r['findings'])}")
    for f in r["findings"]:
        print(f"  case {f['case']}: {f['problem']}: {f['what']}\n      {f['message'][-200:]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
