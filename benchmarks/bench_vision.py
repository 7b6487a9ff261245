"""Speed of pinsert.perception.vision on 320 x 244 frames of the simulated camera.

    python -m benchmarks.bench_vision [--repeat 2000] [--json]

Prints, per function, the best and the median time per frame over several batches (the best
is the machine's speed, the median includes what else is running). Targets (issue 4): strip
test with centroid <= 50 us per frame; full hole analysis of a back-lit frame <= 5 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Fingertips, LedPinState, Lights, PinState, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import load_connector

ROOT = Path(__file__).resolve().parents[1]


def _time(fn: Callable[[], Any], n: int, batches: int = 7) -> dict[str, float]:
    fn()
    per = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        per.append((time.perf_counter() - t0) / n)
    per.sort()
    return {"best_us": per[0] * 1e6, "median_us": per[len(per) // 2] * 1e6}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2000, help="calls per batch for the strip test")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    cam = CameraModel()
    ren = Renderer(cam)
    lay = load_connector(ROOT / "configs" / "connectors" / "circular13.yaml")
    con = ConnectorState(lay, centre=(0.4, 12.3, -0.2), rotation_deg=8.0)
    ref = con.to_world([lay.reference_touch])[0]
    tip = ref + np.array([-2.0, 3.1, 0.0])
    t = cam.project([tip])[0]
    pin = ren.render(Scene(connector=con, wires=(3, 9), pin=PinState(tip=tuple(tip)),
                           fingertips=Fingertips(centre=tuple(tip + np.array([0, 30.0, 0])))))
    back = ren.render(Scene(connector=con, wires=(3, 9), lights=Lights(back_on=True), gradient=(0.3, -0.2)))
    led = ren.render(Scene(connector=con, led_pin=LedPinState(tip=tuple(ref))))
    a = vision.analyse_backlit(back, lay)
    assert a.ok and a.window is not None
    strip_in = vision.Strip.around(a.window, float(t[1]) - 2.0)
    strip_empty = vision.Strip.around(a.window, float(t[1]) + 40.0)
    out = {
        "measure_strip_tip_in": _time(lambda: vision.measure_strip(pin, strip_in), args.repeat),
        "measure_strip_no_pin": _time(lambda: vision.measure_strip(pin, strip_empty), args.repeat),
        "analyse_backlit": _time(lambda: vision.analyse_backlit(back, lay), max(args.repeat // 40, 10)),
        "find_pin": _time(lambda: vision.find_pin(pin), max(args.repeat // 20, 10)),
        "find_led": _time(lambda: vision.find_led(led), max(args.repeat // 20, 10)),
        "lighting_quality": _time(lambda: vision.lighting_quality(pin), max(args.repeat // 20, 10)),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for name, v in out.items():
            print(f"{name:24s} best {v['best_us']:9.1f} us   median {v['median_us']:9.1f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
