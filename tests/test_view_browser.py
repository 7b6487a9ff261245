"""pinsert view in a real browser: headless Chromium (Debian's package) driven by Selenium.

Against a recorded job whose front light fails (the first wire's descent to strip 1 then fails:
the pin is not seen) and against a job followed live. What the page shows is
checked against what pinsert's other tools say of the same run: ``pinsert show --tick N``
for the statuses, the run's black box for the first failure, the tick log for the end.
Without chromium, chromedriver or selenium these tests skip, unless ``PINSERT_BROWSER_TESTS``
is ``required`` (``.ci/run`` sets it): then they fail.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from pinsert.bt.ticklog import read

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-c", "import sys; from pinsert.app.cli import main; sys.exit(main(sys.argv[1:]))"]
SYMBOLS = {py_trees.display.unicode_symbols[st]: st.value for st in (Status.SUCCESS, Status.FAILURE, Status.RUNNING)}


def _need_browser() -> None:
    missing = [p for p in ("chromium", "chromedriver") if shutil.which(p) is None]
    try:
        import selenium  # noqa: F401
    except ImportError:
        missing.append("selenium (pip install 'pinsert[test]')")
    if missing:
        text = "the browser tests need " + ", ".join(missing) + " (apt-get install chromium chromium-driver)"
        if os.environ.get("PINSERT_BROWSER_TESTS") == "required":
            pytest.fail(text)
        pytest.skip(text)


@pytest.fixture(scope="module")
def driver() -> Iterator[Any]:
    _need_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    options = Options()
    options.binary_location = shutil.which("chromium") or "chromium"
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1600,1200"):
        options.add_argument(arg)
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver") or "chromedriver"), options=options)
    try:
        yield d
    finally:
        d.quit()


def faulted_cell(tmp: Path) -> Path:
    """The default simulated cell whose front light fails (reads on, gives no light) before the first wire's servo."""
    text = (REPO / "configs" / "cells" / "sim.yaml").read_text()
    text = text.replace("connectors_dir: ../connectors", f"connectors_dir: {REPO / 'configs' / 'connectors'}")
    fault = "    faults: [{kind: light_failure, light: front, start: 13.0}]"
    lines = [fault if ln.strip().startswith("faults:") else ln for ln in text.splitlines()]
    cell = tmp / "front_light_fails.yaml"
    cell.write_text("\n".join(lines) + "\n")
    return cell


@pytest.fixture(scope="module")
def faulted_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    _need_browser()
    tmp = tmp_path_factory.mktemp("view")
    out = tmp / "run"
    done = subprocess.run([*CLI, "run", "demo", "--cell", str(faulted_cell(tmp)), "--out", str(out), "--ticks", "30000",
                           "-q"], capture_output=True, text=True, timeout=600)
    assert (out / "ticks.jsonl").is_file(), done.stderr
    return out


@pytest.fixture(scope="module")
def served(faulted_run: Path) -> Iterator[str]:
    proc = subprocess.Popen([*CLI, "view", str(faulted_run), "--port", "0"], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    try:
        assert line.startswith("pinsert view: "), line
        yield line.split()[2]
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()


def wait_for(driver: Any, script: str, timeout: float = 30.0) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = driver.execute_script(script)
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"the page never answered {script!r}")


def open_page(driver: Any, url: str) -> None:
    driver.get(url)
    wait_for(driver, "return document.body.dataset.ready === '1'")
    driver.find_element("id", "expand-all").click()


def page_statuses(driver: Any) -> dict[int, str]:
    nodes = driver.execute_script(
        "return [...document.querySelectorAll('#tree .node')].map(g => [+g.dataset.id, g.dataset.status])")
    return dict(nodes)


def shown_statuses(log: Path, tick: int, names: list[str]) -> dict[int, str]:
    """The statuses ``pinsert show LOG --tick N`` prints, one line per node in the log's order."""
    out = subprocess.run([*CLI, "show", str(log), "--tick", str(tick)], capture_output=True, text=True, timeout=120)
    assert out.returncode in (0, 1), out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith(f"tick {tick} ")
    statuses = {}
    for i, (name, line) in enumerate(zip(names, lines[1:], strict=False)):
        head = line.split(" -- ")[0]
        assert name in head, (i, name, line)
        mark = head.rstrip()[-2:-1] if head.rstrip().endswith("]") else ""
        statuses[i] = SYMBOLS.get(mark, Status.INVALID.value)
    assert len(statuses) == len(names)
    return statuses


def seek(driver: Any, tick: int) -> None:
    driver.execute_script(
        "const s = document.getElementById('scrubber'); s.value = arguments[0];"
        "s.dispatchEvent(new Event('input', {bubbles: true}));", tick)
    wait_for(driver, f"return document.body.dataset.tick === '{tick}' && !S.inflight")


def test_the_tree_renders_every_node(driver: Any, served: str, faulted_run: Path) -> None:
    open_page(driver, served)
    nodes = read(faulted_run / "ticks.jsonl").nodes
    drawn = driver.execute_script(
        "return [...document.querySelectorAll('#tree .node')]"
        ".map(g => [+g.dataset.id, g.querySelector('title').textContent])")
    assert sorted(i for i, _ in drawn) == list(range(len(nodes)))
    assert all(title.split("\n")[0] == nodes[i]["name"] for i, title in drawn)
    # folding a subtree hides its nodes, unfolding brings them back
    parent = next(n["parent"] for n in nodes if n["parent"] not in (None, 0))
    below = sum(1 for n in nodes if n["parent"] == parent)
    driver.execute_script(f"toggleFold({parent})")
    assert len(page_statuses(driver)) <= len(nodes) - below
    driver.execute_script(f"toggleFold({parent})")
    assert len(page_statuses(driver)) == len(nodes)


def test_the_scrubber_shows_the_statuses_pinsert_show_prints(driver: Any, served: str, faulted_run: Path) -> None:
    open_page(driver, served)
    log = faulted_run / "ticks.jsonl"
    data = read(log)
    names = [n["name"] for n in data.nodes]
    box = [json.loads(line) for line in (faulted_run / "blackbox" / "index.jsonl").read_text().splitlines()]
    for tick in (data.records[len(data.records) // 3]["tick"], box[0]["tick"] - 3, box[0]["tick"]):
        seek(driver, tick)
        assert page_statuses(driver) == shown_statuses(log, tick, names), tick
        assert driver.find_element("id", "tick").text == str(tick)
    # a key steps one tick, and every panel follows
    driver.find_element("tag name", "body").send_keys("\ue014")  # ArrowRight
    wait_for(driver, f"return document.body.dataset.tick === '{box[0]['tick'] + 1}'")


def test_the_first_failure_selects_the_failing_node_and_shows_its_frame(driver: Any, served: str,
                                                                       faulted_run: Path) -> None:
    box = [json.loads(line) for line in (faulted_run / "blackbox" / "index.jsonl").read_text().splitlines()]
    assert box, "the faulted run has no failure"
    first = box[0]
    open_page(driver, served)
    driver.find_element("css selector", ".fail-mark[data-index='0']").click()
    wait_for(driver, f"return document.body.dataset.tick === '{first['tick']}'")
    selected = wait_for(driver, "return document.getElementById('details').dataset.node")
    assert int(selected) == first["node_id"]
    assert driver.find_element("id", "detail-status").text == "FAILURE"
    assert driver.execute_script(f"return document.querySelector('#tree .node[data-id=\"{first['node_id']}\"]')"
                                 ".classList.contains('selected')")
    src = driver.find_element("id", "frame").get_attribute("data-file")
    pngs = [f for f in first["files"] if f.endswith(".png")]
    assert pngs, "the black box kept no frame"
    assert src == f"{first['dir']}/{pngs[-1]}"  # the newest frame the failing skill used
    assert driver.execute_script("const i = document.getElementById('frame'); return i.complete && i.naturalWidth > 0")


def test_the_live_view_reaches_the_runs_final_state(driver: Any, tmp_path: Path) -> None:
    out = tmp_path / "live"
    proc = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--ticks", "12000", "--view", "0", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("view: http://127.0.0.1:"), line + (proc.stderr.read() if proc.stderr else "")
        driver.get(line.split()[1])
        wait_for(driver, "return document.body.dataset.ready === '1'", timeout=120)
        seen = wait_for(driver, "return document.body.dataset.tick", timeout=60)
        wait_for(driver, "return document.getElementById('outcome').dataset.end", timeout=300)
        data = read(out / "ticks.jsonl")
        last = data.records[-1]["tick"]
        wait_for(driver, f"return document.body.dataset.tick === '{last}' && !S.inflight", timeout=30)
        assert int(seen) < last  # it followed the run: the page had a tick before the last
        assert data.end is not None and data.end["reason"] in driver.find_element("id", "outcome").text
        driver.find_element("id", "expand-all").click()
        assert page_statuses(driver) == shown_statuses(out / "ticks.jsonl", last, [n["name"] for n in data.nodes])
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


def test_play_moves_in_cell_time_and_pauses(driver: Any, served: str, faulted_run: Path) -> None:
    open_page(driver, served)
    seek(driver, 1)
    driver.execute_script("document.getElementById('speed').value = '10'")
    driver.find_element("id", "play").click()
    time.sleep(1.0)
    driver.find_element("id", "play").click()  # pause
    wait_for(driver, "return !S.inflight && !S.playing")
    moved = int(driver.execute_script("return S.tick"))
    time.sleep(0.5)
    assert int(driver.execute_script("return S.tick")) == moved  # paused: nothing moves
    # 10x cell time for about a second at 1 kHz: some thousands of ticks (a busy machine draws fewer
    # frames), not yet the end of the run
    assert 1_000 < moved < read(faulted_run / "ticks.jsonl").records[-1]["tick"]


def test_a_breakpoint_set_on_the_page_pauses_a_live_run_then_it_steps_and_resumes(driver: Any, tmp_path: Path) -> None:
    """A live demo job: a cell-time breakpoint typed into the page pauses the run at the log's first tick at
    that time; the banner says so and the page shows that tick; step tick is one tick; resume runs to the end."""
    out = tmp_path / "paused"
    proc = subprocess.Popen([*CLI, "run", "demo", "--out", str(out), "--ticks", "40000", "--view", "0", "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert line.startswith("view: http://127.0.0.1:"), line + (proc.stderr.read() if proc.stderr else "")
        driver.get(line.split()[1])
        wait_for(driver, "return document.body.dataset.ready === '1'", timeout=120)
        wait_for(driver, "return C.status && C.status.state === 'running'", timeout=60)
        at = round(float(driver.execute_script("return C.status.t")) + 10.0, 1)  # well ahead (the job takes ~50 s)
        field = driver.find_element("id", "ctl-time")
        field.clear()
        field.send_keys(str(at))
        driver.find_element("id", "ctl-time-add").click()
        banner = wait_for(driver, "const b = document.getElementById('ctl-banner');"
                                  "return b.classList.contains('paused') && b.textContent", timeout=120)
        tick = int(driver.execute_script("return C.status.tick"))
        assert banner == f"paused at tick {tick} (breakpoint: cell time {at:g} s)"
        wait_for(driver, f"return document.body.dataset.pausedTick === '{tick}' && !S.inflight", timeout=30)
        assert driver.find_element("id", "tick").text == str(tick)
        driver.find_element("id", "ctl-step-tick").click()
        wait_for(driver, f"return document.getElementById('ctl-banner').textContent === "
                         f"'paused at tick {tick + 1} (step: one tick)'", timeout=30)
        driver.find_element("id", "ctl-resume").click()
        wait_for(driver, "return document.getElementById('outcome').dataset.end", timeout=300)
        data = read(out / "ticks.jsonl")
        first_at = next(r["tick"] for r in data.records if r["t"] >= at - 1e-12)
        assert tick == first_at  # the breakpoint stopped the run at the first tick at that cell time
        pauses = [r["tick"] for r in data.records for lg in r.get("log", []) if "operator: paused" in lg[2]]
        assert pauses == [tick + 1, tick + 2]  # each pause noted in the log record of the tick after it
        assert data.end is not None and data.end["reason"] in ("success", "failure", "tick limit")
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        for stream in (proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()
