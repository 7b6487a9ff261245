"""What ``pinsert run --groot2`` costs the tick loop: wall time of the demo job without it, with it,
and with it while a client polls the status at 20 Hz (and the whole tree once a second); then
the time spent in the publisher's post-tick handler, tick by tick.

    nice -n 10 .venv/bin/python tests/measure_groot2.py [ROUNDS]

Not a test (slow, and the figures depend on the machine): a measurement to quote.
"""

from __future__ import annotations

import random
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import zmq

ROOT = Path(__file__).resolve().parents[1]
PINSERT = [sys.executable, "-m", "pinsert.app.cli"] if not (ROOT / ".venv/bin/pinsert").exists() else [
    str(ROOT / ".venv/bin/pinsert")]


def poll(port: int, stop: threading.Event, counts: dict[str, int]) -> None:
    """A client: STATUS at 20 Hz, FULLTREE once a second, until ``stop``."""
    ctx = zmq.Context()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.RCVTIMEO, 1000)
    s.setsockopt(zmq.LINGER, 0)
    s.connect(f"tcp://127.0.0.1:{port}")
    i = 0
    while not stop.is_set():
        kind = b"T" if i % 20 == 0 else b"S"
        try:
            s.send_multipart([struct.pack("<BBI", 2, kind[0], i)])
            s.recv_multipart()
            counts[kind.decode()] = counts.get(kind.decode(), 0) + 1
        except zmq.Again:  # not up yet, or gone: a fresh socket (REQ is lock-step)
            s.close()
            s = ctx.socket(zmq.REQ)
            s.setsockopt(zmq.RCVTIMEO, 1000)
            s.setsockopt(zmq.LINGER, 0)
            s.connect(f"tcp://127.0.0.1:{port}")
        i += 1
        time.sleep(0.05)
    s.close()
    ctx.term()


def one(mode: str, out: Path) -> tuple[float, dict[str, int]]:
    port = random.randrange(30000, 60000, 2)
    argv = [*PINSERT, "run", "-q", "--out", str(out)] + (["--groot2", str(port)] if mode != "plain" else [])
    counts: dict[str, int] = {}
    stop = threading.Event()
    client = threading.Thread(target=poll, args=(port, stop, counts)) if mode == "groot2+client" else None
    if client:
        client.start()
    t0 = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    stop.set()
    if client:
        client.join()
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed: {done.stdout[-500:]} {done.stderr[-500:]}")
    return wall, counts


def handler_cost(tmp: Path) -> tuple[int, float, float]:
    """One demo job in process with the publisher's handler timed: (ticks, total s, max s)."""
    from pinsert.app.groot2 import Groot2Publisher
    from pinsert.app.jobs import load_job, run_job
    from pinsert.base import resources

    job_file = resources.find("job", "demo")
    pub = Groot2Publisher.for_tree(load_job(job_file).tree, random.randrange(30000, 60000, 2))
    spent: list[float] = []

    def timed(runner: Any) -> None:
        t = time.perf_counter()
        pub.on_tick(runner)
        spent.append(time.perf_counter() - t)

    try:
        run_job(job_file, None, 0, tmp / "inproc", progress=False, post_tick=[timed])
    finally:
        pub.close()
    return len(spent), sum(spent), max(spent)


def main() -> None:
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    walls: dict[str, list[float]] = {"plain": [], "groot2": [], "groot2+client": []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for r in range(rounds):
            for mode in walls:
                wall, counts = one(mode, tmp / f"{mode}-{r}")
                walls[mode].append(wall)
                extra = f" (client got {counts.get('S', 0)} STATUS, {counts.get('T', 0)} FULLTREE)" if counts else ""
                print(f"round {r + 1} {mode:14s} {wall:6.2f} s{extra}", flush=True)
        for mode, w in walls.items():
            med = statistics.median(w)
            print(f"{mode:14s} median {med:6.2f} s  min {min(w):6.2f}  max {max(w):6.2f}  (n={len(w)})")
        ticks, total, worst = handler_cost(tmp)
        print(f"post-tick handler: {ticks} ticks, {total:.3f} s in all, {1e6 * total / ticks:.1f} us a tick, "
              f"worst {1e6 * worst:.0f} us")


if __name__ == "__main__":
    main()
