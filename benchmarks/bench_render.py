"""Benchmark and accuracy report of the simulated camera's renderer.

Run from the repository root::

    python -m benchmarks.bench_render [--frames 600] [--images docs/img]

It prints, for the default cell (320 x 244, report optics):

- the median (and 10/90 percentile) time to render a frame for typical scenes: a pin moving
  every frame over the back-lit or front-lit connector, a tilted pin, the LED touch;
- the time to rebuild the cached static layer (a new connector pose or a new wire);
- the hole-centroid error against the exact projection (back-lit, background-subtracted);
- the rendered lower end of a vertical pin against its projected tip (the bias);
- the report's linearised model against the exact projection over the holes.

With ``--images DIR`` it also writes example frames (backlit connector, pin above a hole,
LED touch) as PNG.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import cv2
import numpy as np

from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Fingertips, LedPinState, Lights, PinState, Renderer, Scene
from pinsert.perception.connector import load_connector

ROOT = Path(__file__).resolve().parents[1]
CAM = CameraModel()


def _time_frames(renderer: Renderer, scenes: list[Scene], frames: int) -> list[float]:
    renderer.render(scenes[0])  # build the caches
    times = []
    for i in range(frames):
        scene = scenes[i % len(scenes)]
        t0 = time.perf_counter()
        renderer.render(scene)
        times.append((time.perf_counter() - t0) * 1000.0)
    return times


def _stats(times: list[float]) -> str:
    q = statistics.quantiles(times, n=10)
    return f"median {statistics.median(times):6.3f} ms   p10 {q[0]:6.3f}   p90 {q[-1]:6.3f}"


def _moving_pin(state: ConnectorState, lights: Lights, axis: tuple[float, float, float], n: int = 50) -> list[Scene]:
    hole = state.hole_world(2)
    scenes = []
    for k in range(n):
        tip = hole + np.array([0.02 * k, 3.5 - 0.01 * k, -0.03 * k])
        a = np.asarray(axis) / np.linalg.norm(axis)
        scenes.append(
            Scene(
                connector=state,
                wires=[8, 11],
                pin=PinState(tip=tip, axis=a, length=25.0),
                fingertips=Fingertips(centre=tip + 25.0 * a + np.array([0.0, 5.0, 0.0]), gap=0.64),
                lights=lights,
                frame_number=k,
            )
        )
    return scenes


def _centroid_errors(renderer: Renderer, layout_name: str, poses: int) -> list[float]:
    layout = load_connector(ROOT / "configs" / "connectors" / f"{layout_name}.yaml")
    rng = np.random.default_rng(2024)
    errors = []
    for _ in range(poses):
        centre = (rng.uniform(-6, 6), 12.0 + rng.uniform(-2, 2), rng.uniform(-6, 6))
        state = ConnectorState(layout, centre, rng.uniform(-180, 180))
        lit = renderer.render(Scene(connector=state, lights=Lights(back_on=True))).astype(float)
        dark = renderer.render(Scene(connector=state, lights=Lights())).astype(float)
        diff = (lit - dark).clip(min=0)
        for hole in layout.holes:
            col, row = CAM.project(state.hole_world(hole.number))[0]
            if not (12 <= col <= CAM.width - 13 and 9 <= row <= CAM.height - 10):
                continue
            c0, r0 = round(col), round(row)
            ys, xs = np.mgrid[r0 - 6 : r0 + 7, c0 - 9 : c0 + 10]
            win = diff[r0 - 6 : r0 + 7, c0 - 9 : c0 + 10]
            mc, mr = (win * xs).sum() / win.sum(), (win * ys).sum() / win.sum()
            errors.append(float(np.hypot(mc - col, mr - row)))
    return errors


def _tip_bias(renderer: Renderer) -> list[float]:
    out = []
    for k in range(40):
        tip = np.array([0.3 + 0.011 * k, 10.0 - 0.0137 * k, -2.0])
        img = renderer.render(Scene(pin=PinState(tip=tip, length=15.0))).astype(float)
        col, row = CAM.project(tip)[0]
        prof = img[:, round(col)]
        bg = img[5, 5]
        half = bg + 0.5 * (prof.max() - bg)
        i = int(np.nonzero(prof > half)[0].max())
        end = i + (prof[i] - half) / (prof[i] - prof[i + 1])
        out.append(float(end - row))
    return out


def _examples(renderer: Renderer, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    layout = load_connector(ROOT / "configs" / "connectors" / "circular13.yaml")
    state = ConnectorState(layout, (0.4, 12.0, -0.6), 12.0)
    cv2.imwrite(str(folder / "sim_backlit.png"),
                renderer.render(Scene(connector=state, wires=[8, 11], lights=Lights(back_on=True))))
    hole = state.hole_world(5)
    tip = hole + np.array([0.0, 3.0, 0.0])
    pin_scene = Scene(connector=state, wires=[8, 11], pin=PinState(tip=tip, length=22.0),
                      fingertips=Fingertips(centre=tip + np.array([0.0, 27.0, 0.0]), gap=0.64))
    cv2.imwrite(str(folder / "sim_pin_above_hole.png"), renderer.render(pin_scene))
    touch = state.to_world(layout.reference_touch)[0]
    led_scene = Scene(connector=state, wires=[8, 11], led_pin=LedPinState(tip=touch, length=22.0),
                      fingertips=Fingertips(centre=touch + np.array([0.0, 27.0, 0.0]), gap=1.5))
    cv2.imwrite(str(folder / "sim_led_touch.png"), renderer.render(led_scene))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--images", type=Path, default=None, help="write example PNGs to this folder")
    args = ap.parse_args()

    layout = load_connector(ROOT / "configs" / "connectors" / "circular13.yaml")
    state = ConnectorState(layout, (0.4, 12.0, -0.6), 12.0)
    renderer = Renderer(CAM, rng=np.random.default_rng(1))
    print(f"camera {CAM.width}x{CAM.height}, q = {CAM.q} mm, p = {CAM.p} mm, Q = {CAM.elevation_deg} deg")
    print("frame time (noise on, static layer cached):")
    cases = {
        "pin moving, front light": _moving_pin(state, Lights(), (0, 1, 0)),
        "pin moving, back light on": _moving_pin(state, Lights(back_on=True), (0, 1, 0)),
        "pin tilted 30 deg to camera": _moving_pin(state, Lights(), (0.0, 0.866, -0.5)),
        "pin tilted 30 deg sideways": _moving_pin(state, Lights(), (0.5, 0.866, 0.0)),
        "empty fixture, lights only": [Scene(lights=Lights())],
    }
    touch = state.to_world(layout.reference_touch)[0]
    cases["LED touch"] = [Scene(connector=state, led_pin=LedPinState(tip=touch + np.array([0, 0.01 * k, 0])),
                                fingertips=Fingertips(centre=touch + np.array([0, 35.0, 0])), frame_number=k)
                          for k in range(20)]
    for name, scenes in cases.items():
        print(f"  {name:28s} {_stats(_time_frames(renderer, scenes, args.frames))}")

    rebuild = []
    for k in range(6):
        fresh = ConnectorState(layout, (0.1 * k, 12.0, 0.0), 3.0 * k)
        t0 = time.perf_counter()
        renderer.static_layer(Scene(connector=fresh, wires=list(range(1, k + 1))))
        rebuild.append((time.perf_counter() - t0) * 1000.0)
    print(f"static layer rebuild (new pose or wire): median {statistics.median(rebuild):.1f} ms")

    clean = Renderer(CAM, {"noise": False})
    for name in ("circular13", "circular7", "rect2x6"):
        errs = _centroid_errors(clean, name, 20)
        print(f"hole centroid error {name:10s}: n = {len(errs):3d}, mean {np.mean(errs):.4f} px, "
              f"max {np.max(errs):.4f} px")
    bias = _tip_bias(clean)
    print(f"pin lower end (half-level, central column) - projected tip row: mean {np.mean(bias):+.3f} px, "
          f"std {np.std(bias):.3f} px (positive = below)")
    pts = np.array([state.hole_world(h.number) for h in layout.holes])
    lin = np.linalg.norm(CAM.project(pts) - CAM.project_linear(pts), axis=1)
    print(f"linearised model vs exact over the holes: max {lin.max():.2f} px, mean {lin.mean():.2f} px")
    if args.images is not None:
        _examples(renderer, args.images)
        print(f"example frames written to {args.images}")


if __name__ == "__main__":
    main()
