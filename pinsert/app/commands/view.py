"""``pinsert view RUN_DIR_OR_LOG``: the run in the browser (tree, timeline, camera, signals), on loopback."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command, UsageError


def run(args: argparse.Namespace) -> int:
    """Index the run's tick log and serve the viewer until Ctrl-C."""
    from pinsert.app.view.server import View, ViewServer

    source = Path(args.source)
    if not args.live and not source.exists():
        raise UsageError(f"{source}: no such file or directory (give a run directory or its ticks.jsonl)")
    t0 = time.perf_counter()
    view = View(source, live=args.live, control=args.control)
    try:
        server = ViewServer(view, args.port)
    except OSError as exc:
        raise UsageError(f"--port {args.port}: cannot listen on it: {exc.strerror or exc}") from None
    with server:
        ix = view.index
        what = f"{ix.last_tick} ticks indexed in {time.perf_counter() - t0:.2f} s" if ix else "waiting for its tick log"
        print(f"pinsert view: {server.url} ({source}: {what}; Ctrl-C to stop)", flush=True)
        server.wait()
    return EXIT_OK


def port_number(text: str) -> int:
    """A port number 0-65535 (argparse turns the error into exit status 2)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"a port number 0-65535 (0: any free port), got '{text}'")
    return value


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("source", metavar="RUN_DIR_OR_LOG", help="a run directory (its newest ticks*.jsonl) or a tick log")
    p.add_argument("--port", type=port_number, default=8765, metavar="N", help="the port on 127.0.0.1 (default 8765; "
                   "0: any free port)")
    p.add_argument("--live", action="store_true", help="follow a run in progress (the log may not exist yet)")
    p.add_argument("--control", type=port_number, metavar="PORT", help="the run's controller on 127.0.0.1:PORT "
                   "(pause, step, breakpoints, faults; set by pinsert run --view)")


COMMAND = Command(
    name="view",
    help="view a run in the browser: tree, timeline, camera, signals",
    description="Serve a page on 127.0.0.1 that shows a run (a run directory or a tick log): the tree coloured "
    "at the selected tick, one timeline lane per wire, the frame the skills used, the signals the log records, "
    "the nodes running and the status transitions. Prints the page's address; Ctrl-C stops it.",
    arguments=_arguments,
    run=run,
)
