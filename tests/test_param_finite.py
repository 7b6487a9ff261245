"""Issue 12, section 1: numbers a typo could turn into "no limit" are refused with exit 2 and a location.

NaN is false for every comparison, so ``value < min`` and ``timeout > 0`` let it through; an
infinity passes ``min=0`` and never ends a wait. Each case here hung, crashed (exit 3) or ran
on before these checks.
"""

from __future__ import annotations

import math
import threading
from pathlib import Path

import pytest
from sim_util import SIM_YAML

from pinsert.app.cli import main
from pinsert.base.clock import SimClock
from pinsert.base.errors import ConfigError
from pinsert.bt.loader import load_tree
from pinsert.bt.runner import Runner
from pinsert.bt.skill import Param

ROOT = Path(__file__).resolve().parent.parent
DEMO = ROOT / "trees" / "demo.yaml"
CONNECTORS = SIM_YAML.parent.parent / "connectors"


def _main(args: list[str], seconds: float = 60.0) -> int:
    """``main(args)``, failing the test (instead of hanging it) when it does not return in time."""
    out: dict[str, int] = {}
    t = threading.Thread(target=lambda: out.setdefault("rc", main(args)), daemon=True)
    t.start()
    t.join(seconds)
    assert "rc" in out, f"pinsert {' '.join(args)} did not return within {seconds} s"
    return out["rc"]


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_float_param_is_finite_unless_declared_otherwise(value):
    with pytest.raises(ConfigError, match=r"parameter 'seconds' must be a finite number, got (nan|inf|-inf)"):
        Param(float, 1.0, min=0.0).check("seconds", value)


def test_nan_passes_no_bound_even_where_infinity_is_allowed():
    p = Param(float, math.inf, min=0.0, finite=False)
    assert p.check("limit", math.inf) == math.inf
    with pytest.raises(ConfigError, match=r"parameter 'limit' must be a number \(not NaN\), got nan"):
        p.check("limit", math.nan)


def test_bounds_are_still_checked():
    p = Param(float, 1.0, min=0.0, max=2.0)
    assert p.check("x", 2) == 2.0
    with pytest.raises(ConfigError, match=r"must be <= 2.0, got 2.5"):
        p.check("x", 2.5)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min": math.nan}, r"bounds must be numbers"),
        ({"min": 2.0, "max": 1.0}, r"min 2.0 is above its max 1.0"),
        ({"default": math.nan}, r"parameter 'default' must be a finite number"),
        ({"default": -1.0, "min": 0.0}, r"parameter 'default' must be >= 0.0"),
    ],
)
def test_a_declaration_that_cannot_hold_is_refused_where_it_is_written(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        Param(float, **kwargs)


def test_set_cycle_time_nan_is_exit_2_at_the_parameter_it_reaches(capsys):
    # before: the wait never ended (now < now + nan is False for ever... and Wait waited on)
    assert _main(["run", str(DEMO), "--no-cell", "--no-log", "--set", "cycle_time=.nan"]) == 2
    err = capsys.readouterr().err
    assert f"{DEMO}:55:61: parameter 'seconds' must be a finite number, got nan (skill 'wait')" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("value", [".nan", ".inf", "-.inf"])
def test_a_timeout_decorator_must_be_finite(tmp_path, value):
    p = tmp_path / "t.yaml"
    p.write_text(f"pinsert_tree: 1\nroot:\n  timeout: {value}\n  child: {{skill: succeed}}\n")
    with pytest.raises(ConfigError, match=rf"{p}:3:12: 'timeout' takes the time limit in seconds "
                                          rf"\(a finite number > 0\), got -?(nan|inf)"):
        load_tree(p)


@pytest.mark.parametrize("value", ["nan", "-1", "inf", "0", "fast"])
def test_tick_hz_on_the_command_line_is_exit_2_naming_the_option(capsys, value):
    assert _main(["run", str(DEMO), "--no-cell", "--no-log", f"--tick-hz={value}"]) == 2
    err = capsys.readouterr().err
    assert f"argument --tick-hz: a finite number of ticks a second > 0, got '{value}'" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0, 0.0])
def test_the_runner_refuses_a_rate_that_never_advances_the_clock(value):
    tree = load_tree(DEMO)
    with pytest.raises(ConfigError, match=r"tick_hz must be > 0 and finite"):
        Runner(tree.root, SimClock(), value)
    with pytest.raises(ConfigError, match=r"time limit must be a finite number > 0 s"):
        Runner(tree.root, SimClock(), 100.0, max_time=value)


def _drivers_cell(tmp_path: Path, old: str, new: str) -> Path:
    text = (SIM_YAML.parent / "sim-over-drivers.yaml").read_text()
    text = text.replace("connectors_dir: ../connectors", f"connectors_dir: {CONNECTORS}")
    assert old in text
    p = tmp_path / "cell.yaml"
    p.write_text(text.replace(old, new, 1))
    return p


@pytest.mark.parametrize(("value", "why"), [("0", "must be in (0, 1000], got 0"), ("-5", "must be in (0, 1000]"),
                                            ("nan", "finite"), ("1e9", "must be in (0, 1000]")])
def test_poll_hz_in_a_device_string_is_exit_2_at_its_line(tmp_path, capsys, value, why):
    robot = "robot: grbl://emulator/robot?map=x:X,y:Y,z:Z"
    p = _drivers_cell(tmp_path, robot, robot + f"&poll_hz={value}")
    # before: poll_hz=0 was a ZeroDivisionError (exit 3) in the status poller
    assert _main(["run", "demo", "--cell", str(p), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    line = next(i for i, t in enumerate(p.read_text().splitlines(), 1) if "poll_hz" in t)
    assert f"{p}:{line}:" in err and "'poll_hz'" in err and why in err, err
    assert "Traceback" not in err
