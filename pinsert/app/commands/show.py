"""``pinsert show LOG``: what went wrong in a run, in causal order; or the tree at one tick; or a run as it goes."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from pinsert.app.commands.base import EXIT_OK, Command, UsageError

_TIME = re.compile(r"\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*(s?)\s*")


def when(text: str) -> int | float:
    """``--from`` / ``--to``: a tick (``1200``) or cell seconds (``12.5s``).

    Raises:
        argparse.ArgumentTypeError: neither (argparse makes it exit status 2).
    """
    m = _TIME.fullmatch(text)
    if m is None or (not m.group(2) and not m.group(1).isdigit()):
        raise argparse.ArgumentTypeError(
            f"a tick (a whole number, 1200) or seconds of cell time with an 's' (12.5s), got '{text}'")
    return float(m.group(1)) if m.group(2) else int(m.group(1))


def run(args: argparse.Namespace) -> int:
    """Summarise a tick log, print the tree at one tick, or follow a log as it is written (``| head``: cli.main)."""
    from pinsert.app.logheader import writer_gone
    from pinsert.bt.show import Filters, follow_lines, render_tree, summary
    from pinsert.bt.ticklog import follow, read

    if args.start is not None and args.stop is not None and type(args.start) is type(args.stop) \
            and args.start > args.stop:
        raise UsageError(f"--from {args.start} is after --to {args.stop}: nothing could be shown")
    filters = Filters(wire=args.wire, node=args.node, start=args.start, stop=args.stop, errors=args.errors)
    if args.follow:
        if args.tick is not None:
            raise UsageError("--follow and --tick: choose one (the tree at a tick is shown of a log that is written)")
        try:
            events = follow(args.log, give_up=args.give_up, writer_gone=writer_gone)
            for line in follow_lines(events, args.log, filters):
                print(line, flush=True)
        except LookupError as exc:
            raise UsageError(str(exc)) from None
        return EXIT_OK
    data = read(args.log)
    if args.tick is None:
        try:
            print(summary(data, filters))
        except LookupError as exc:
            raise UsageError(str(exc)) from None
        return EXIT_OK
    if not data.records:
        raise UsageError(f"{args.log} holds no ticks")
    first, last = data.records[0]["tick"], data.records[-1]["tick"]
    if not first <= args.tick <= last:
        raise UsageError(f"--tick {args.tick} is outside the log (ticks {first} to {last})")
    print(render_tree(data, args.tick))
    return EXIT_OK


def _seconds(text: str) -> float:
    """``--give-up``: a finite number of seconds > 0 (argparse turns the error into exit status 2)."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"a finite number of seconds > 0, got '{text}'")
    return value


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", metavar="LOG", type=Path, help="a tick log (ticks.jsonl)")
    p.add_argument("--tick", type=int, metavar="N", help="print the tree as it stood after tick N")
    p.add_argument("--follow", action="store_true",
                   help="follow a run in progress: print what goes wrong as the log is written, "
                   "and the summary when the run ends, or when its process is found ended without an end record "
                   "(same machine; Ctrl-C stops)")
    p.add_argument("--give-up", type=_seconds, metavar="S",
                   help="with --follow: stop after S seconds with nothing new (a log of another machine's run)")
    p.add_argument("--wire", metavar="N", help="only wire N: its place in the job's order (1 = the first wire "
                   "worked on) or its name in the job (W3)")
    p.add_argument("--node", metavar="NAME_OR_PATH", help="only failures of (or taken by) this node: a name, "
                   "a skill id, or part of a path ('Reach strip 1 > retract'); and what was logged while it ran")
    p.add_argument("--from", dest="start", type=when, metavar="T",
                   help="from T: a tick (1200) or seconds of cell time with an 's' suffix (12.5s)")
    p.add_argument("--to", dest="stop", type=when, metavar="T",
                   help="to T, included: a tick (1200) or seconds of cell time with an 's' suffix (12.5s)")
    p.add_argument("--errors", action="store_true", help="errors only: the failures and the errors logged "
                   "(no warnings, no skills of each wire)")


COMMAND = Command(
    name="show",
    help="what went wrong in a run (in causal order), or the tree at one tick",
    description="Summarise a tick log: the outcome, then what went wrong in causal order (the first failure "
    "with its tick, node, FILE:LINE, message and input values, what the tree did about it, then the next), "
    "each wire of a job with the skills it went through, and every warning and error. --tick N prints the "
    "tree and blackboard after tick N; --follow follows a run as its log is written.",
    arguments=_arguments,
    run=run,
)
