"""``pinsert run ... --view``: the run followed in the browser while it ticks.

The viewer runs in a process of its own (``pinsert view RUN_DIR --live``), so that indexing
the growing tick log and answering the page never take the run's interpreter lock: the run
only writes its log, as it always does. The viewer is started in a session of its own (a
Ctrl-C that stops the run does not stop the page), stays up when the run is over so that the
person can look at the result, and is stopped by Ctrl-C then.

The run's controller (:mod:`pinsert.app.view.control`: pause, step, breakpoints, faults on a
simulated cell) is started here, in the run's process, on a loopback port of its own, before
the viewer, which is told that port (``--control``) and forwards the page's requests to it; its
handler reaches the runner through ``args.view_control``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import logging
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType

from pinsert.app.commands.base import UsageError, fresh_dir

log = logging.getLogger(__name__)

_MAIN = "import sys; from pinsert.app.cli import main; sys.exit(main(sys.argv[1:]))"


def _stop(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[None]:
    """SIGTERM and SIGHUP stop the wait for the page as Ctrl-C does (the viewer is then stopped too)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def run_dir(target: Path, args: argparse.Namespace) -> Path:
    """The directory the run will write to, fixed now (``args.out`` is set to it) so the viewer can watch it."""
    if getattr(args, "resume", None):
        return Path(args.resume)
    if args.out:
        return Path(args.out)
    from pinsert.app.commands.validate import is_job

    if is_job(target):
        from pinsert.app.jobs import load_job

        default = Path("runs") / f"{load_job(target).name}-seed{args.seed}"
    else:
        default = Path("runs") / f"{target.stem}-{datetime.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    out = fresh_dir(None, default)
    args.out = str(out)
    return out


def follow_run(target: Path, args: argparse.Namespace, run: Callable[[], int], say: Callable[[str], None]) -> int:
    """Start the viewer on the run's directory, run, then keep the page up until Ctrl-C.

    Args:
        target: The tree or job file.
        args: The parsed ``pinsert run`` arguments (``args.view`` is the port).
        run: Runs the tree or job; returns its exit status.
        say: Tells the user a line (the page's address).

    Raises:
        UsageError: ``--no-log`` (the viewer follows the tick log), or the viewer could not start.
    """
    if args.no_log:
        raise UsageError("--view follows the run's tick log: leave out --no-log")
    out = run_dir(target, args)
    from pinsert.app.view.control import ControlServer, RunController

    control = ControlServer(RunController(out)).start()  # pause, step, breakpoints: the page's requests, forwarded
    args.view_control = control.controller  # the run's post-tick handlers (pinsert.app.commands.run)
    cmd = [sys.executable, "-c", _MAIN, "view", str(out), "--live", "--port", str(args.view),
           "--control", str(control.port)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, start_new_session=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if not line.startswith("pinsert view: "):
        code = proc.wait()
        control.stop()
        raise UsageError(f"--view {args.view}: the viewer did not start (exit status {code})")
    url = line.split()[2]
    say(f"view: {url} (follows the run as it ticks; pause, step and breakpoints on a simulated cell)")
    status: int | None = None
    try:
        try:
            status = run()
        finally:
            control.stop()  # the run is over: nothing to pause any more
        say(f"view: {url} stays up to look at the run; Ctrl-C to stop it")
        with _stopped_by_signals():
            proc.wait()
    except KeyboardInterrupt:
        pass
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()
    return 130 if status is None else status
