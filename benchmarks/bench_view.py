"""pinsert view's open and scrub times on a run, and the live overhead of ``pinsert run --view``.

    python -m benchmarks.bench_view RUN_DIR [--scrubs N] [--shots DIR]
    python -m benchmarks.bench_view --live JOB [--repeat N]

1. open: ``pinsert view RUN_DIR`` from its start to the printed address (the log indexed), and
   from the browser's request of the page to the page ready (the outline fetched, the tree
   drawn, the first tick's state shown), in headless Chromium;
2. scrub: ``N`` random ticks, each set on the scrubber in the page and timed until every panel
   shows it (the state fetched, the tree, details, timeline, camera and plots redrawn);
3. live: the wall time the job reports (``wall time S s`` of its table) with and without
   ``--view``, the page open in Chromium and following the run, the runs alternated.

Needs chromium, chromedriver and selenium (as tests/test_view_browser.py). Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import random
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

CLI = [sys.executable, "-c", "import sys; from pinsert.app.cli import main; sys.exit(main(sys.argv[1:]))"]


def browser(width: int = 1600, height: int = 1500) -> Any:
    """A headless Chromium driven by Selenium."""
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = shutil.which("chromium") or "chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                f"--window-size={width},{height}"):
        options.add_argument(arg)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver") or "chromedriver"), options=options)


def wait_for(driver: Any, script: str, timeout: float = 60.0) -> Any:
    """Poll ``script`` in the page until it returns something true."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.01)
    raise TimeoutError(script)


_SCRUB = """
const [ticks, done] = [arguments[0], arguments[arguments.length - 1]];
(async () => {
  const out = [];
  const s = document.getElementById('scrubber');
  for (const t of ticks) {
    const t0 = performance.now();
    s.value = t; s.dispatchEvent(new Event('input', {bubbles: true}));
    while (S.inflight || document.body.dataset.tick !== String(t)) await new Promise(r => setTimeout(r, 0));
    await new Promise(r => requestAnimationFrame(() => r()));
    out.push(performance.now() - t0);
  }
  done(out);
})();
"""


def open_and_scrub(run_dir: Path, scrubs: int, shots: Path | None) -> None:
    """Figures 1 and 2, and screenshots of the page when asked."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([*CLI, "view", str(run_dir), "--port", "0"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    listening = time.perf_counter() - t0
    url = line.split()[2]
    driver = browser()
    try:
        t1 = time.perf_counter()
        driver.get(url)
        wait_for(driver, "return document.body.dataset.ready === '1'")
        ready = time.perf_counter() - t1
        print(f"open: {line.strip()}")
        print(f"open: address printed {listening:.2f} s after start; page ready {ready:.2f} s after the request")
        last = int(driver.execute_script("return S.meta.last_tick"))
        first = int(driver.execute_script("return S.meta.first_tick"))
        rng = random.Random(0)
        ticks = [rng.randint(first, last) for _ in range(scrubs)]
        driver.set_script_timeout(600)
        times = driver.execute_async_script(_SCRUB, ticks)
        times.sort()
        print(f"scrub: {len(times)} random ticks of {last}: median {statistics.median(times):.1f} ms, "
              f"p90 {times[int(0.9 * len(times)) - 1]:.1f} ms, max {times[-1]:.1f} ms "
              "(scrubber set to every panel drawn)")
        if shots is not None:
            shots.mkdir(parents=True, exist_ok=True)
            wait_for(driver, "return S.meta.details_ready")
            failures = driver.execute_script("return S.meta.failures.length")
            if failures:
                driver.execute_script("gotoFailure(0)")
                name = "view-faulted-first-failure.png"
            else:
                driver.execute_script(f"seek({int(last * 0.62)})")
                name = "view-replay.png"
            time.sleep(1.5)
            driver.save_screenshot(str(shots / name))
            print(f"wrote {shots / name}")
    finally:
        driver.quit()
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()


def _cpu(pid: int) -> float:
    """User plus system CPU seconds of a live process (Linux /proc)."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _children(pid: int) -> list[int]:
    """The children of every thread of ``pid`` (a thread's ``children`` lists only those it started)."""
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(p) for p in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def _descendants(pid: int) -> list[int]:
    out = []
    for child in _children(pid):
        out += [child, *_descendants(child)]
    return out


def _job(job: str, out: Path, view: bool, page: bool = True) -> tuple[float, float, float, float]:
    cmd = [*CLI, "run", job, "--out", str(out), "-q", *(["--view", "0"] if view else [])]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    driver = None
    wall = None
    run_cpu = viewer_cpu = browser_cpu = 0.0
    try:
        for line in proc.stdout:
            if view and page and line.startswith("view: http") and driver is None:
                driver = browser()
                driver.get(line.split()[1])
            found = re.search(r"wall time ([0-9.]+) s", line)
            if found:
                wall = float(found.group(1))
            if line.startswith("wrote "):
                run_cpu = _cpu(proc.pid)
                viewer_cpu = sum(_cpu(c) for c in _children(proc.pid))
                if driver is not None:
                    browser_cpu = sum(_cpu(c) for c in _descendants(driver.service.process.pid))
                break
        if driver is not None:
            wait_for(driver, "return document.getElementById('outcome').dataset.end", timeout=120)
    finally:
        if driver is not None:
            driver.quit()
        proc.send_signal(signal.SIGTERM)
        proc.wait(30)
        proc.stdout.close()
    if wall is None:
        raise RuntimeError(f"{' '.join(cmd)}: no wall time in its output")
    return wall, run_cpu, viewer_cpu, browser_cpu


def live_overhead(job: str, repeat: int, page: bool = True) -> None:
    """Figure 3 (``page`` False: the viewer follows the run with no browser on it)."""
    rows: dict[bool, list[tuple[float, float, float, float]]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(repeat):
            for view in (False, True):
                wall, cpu, viewer, chromium = _job(job, Path(tmp) / f"{k}-{int(view)}", view, page)
                rows[view].append((wall, cpu, viewer, chromium))
                print(f"live: {job} run {k + 1} {'with' if view else 'without'} --view: wall time {wall:.1f} s, "
                      f"the run's CPU {cpu:.1f} s" + (f", the viewer's CPU {viewer:.1f} s" if view else "")
                      + (f", Chromium's CPU {chromium:.1f} s" if view and page else ""))
    for i, what in ((0, "wall time"), (1, "the run's own CPU time")):
        off, on = (statistics.median(r[i] for r in rows[v]) for v in (False, True))
        how = "with --view and the page following" if page else "with --view, no page open"
        print(f"live: median {what} without --view {off:.1f} s, {how} {on:.1f} s "
              f"({100 * (on - off) / off:+.1f} %)")
    print(f"live: median CPU time of the viewer process {statistics.median(r[2] for r in rows[True]):.1f} s")


def main() -> None:
    """Parse the arguments and measure."""
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", nargs="?", type=Path)
    p.add_argument("--scrubs", type=int, default=50)
    p.add_argument("--shots", type=Path)
    p.add_argument("--live", metavar="JOB")
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--no-page", action="store_true", help="--live: open no browser on the viewer")
    args = p.parse_args()
    if args.run_dir is not None:
        open_and_scrub(args.run_dir, args.scrubs, args.shots)
    if args.live:
        live_overhead(args.live, args.repeat, not args.no_page)


if __name__ == "__main__":
    main()
