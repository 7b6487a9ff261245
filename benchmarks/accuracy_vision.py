"""Accuracy of pinsert.perception.vision and the strip rule against the simulated camera's ground truth.

    python -m benchmarks.accuracy_vision [--n 500] [--servo 1000] [--empty 10000] [--seed 1] [--json]
        [--shading 40] [--sections backlit,backlit_wires,backlit_wires_prior,servo,servo_tip_lit,no_pin,
                    strip_rule,tip_vs_background,x_bias_vs_light,holes_face_plane,pin_noise] [--depths 40]
        [--noise-frames 60]

Figures (issue 4):

- back-lit frames (random pose within the fixture's uncertainty, light level 25-100 %,
  gradients up to +-50 % across the frame, sensor noise): hole centroid error p99, fraction
  of frames with all holes found;
- the same with 1-4 wires inserted: error of the predicted image positions of the occluded
  holes (p95); and again with the homography of the same connector found before its wires
  went in as the prior (``backlit_wires_prior``, what ``locate_holes`` does);
- servo descents (silver and gold pins, random speed 2-10 mm/s at the camera's frame rate):
  strip entry detected within one frame of the true entry (from the projected tip), under
  the cell's front light (from 10 deg above: a rounded tip's last rows are dark) and under
  a light from below that shows the whole tip (``servo_tip_lit``);
- frames without a pin in the strip: false detections;
- the strip rule: tip position error at the hole (mm, xw and zw) with the report's rule, the
  first-order (depth-ratio) and the full correction;
- shading: how far the visible end and the shoulder (``vision.pin_shoulder``) lie from the
  true tip over the dark background and over the lit face (``tip_vs_background``), and the
  x centroid's bias by the front light's azimuth (``x_bias_vs_light``);
- the hole's optics (``holes_face_plane``): the lit opening lies below the face (at the
  chamfer's bottom or deeper); hole centroid error against the true *face-plane* hole centre
  by opening depth (0-1 mm), as seen, shifted by the opening's depth times the vertical image
  gain, and corrected by ``vision.opening_offset_px`` (the part of the opening the hole's top
  lets the camera see) with the image gains the cell measures at the LED teach;
- the pin under noise and defocus (``pin_noise``, issue 17): tip row, shoulder, band x
  centroid and ``find_pin``'s tip against the exact projection, silver and gold, read noise
  0.8-4 grey levels and defocus 0-1.5 px; and how often each measurement returns nothing.

Ground truth is the simulator's exact camera model; the vision code never sees it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Fingertips, Lights, PinState, Renderer, Scene
from pinsert.perception import geometry, vision
from pinsert.perception.connector import ConnectorLayout, load_connector

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = ROOT / "configs" / "connectors" / "circular13.yaml"


@dataclass
class Setup:
    """The random parts of one frame."""

    connector: ConnectorState
    level: float
    gradient: tuple[float, float]
    wires: tuple[int, ...]


def random_setup(rng: np.random.Generator, layout: ConnectorLayout, n_wires: int = 0) -> Setup:
    """A connector pose within the fixture's uncertainty and random lighting."""
    centre = (rng.uniform(-1, 1), 12.0 + rng.uniform(-2, 2), rng.uniform(-1, 1))
    con = ConnectorState(layout, centre=centre, rotation_deg=float(rng.uniform(-15, 15)))
    wires = tuple(int(v) for v in rng.choice(layout.numbers, size=n_wires, replace=False)) if n_wires else ()
    gradient = (float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.5, 0.5)))
    return Setup(con, float(rng.uniform(0.25, 1.0)), gradient, wires)


def backlit_scene(s: Setup, frame: int) -> Scene:
    """The back-lit scene of a setup (both lights at the setup's level)."""
    return Scene(
        connector=s.connector,
        wires=s.wires,
        lights=Lights(front_level=s.level, back_on=True, back_level=s.level),
        gradient=s.gradient,
        frame_number=frame,
        noise_seed=frame,
    )


def truth_holes(cam: CameraModel, con: ConnectorState, *, lit: bool = False) -> dict[int, np.ndarray]:
    """Exact image of every hole's face-plane centre; with ``lit``, moved down by the lit opening's
    offset (``vision.opening_offset_px`` with the exact camera's teach gains): where the hole's
    light is seen, the truth of the centroid itself."""
    lay = con.layout
    px = cam.project(con.to_world([[h.u, h.v] for h in lay.holes]))
    if lit:
        px[:, 1] += vision.opening_offset_px(lay, *teach_gains(cam, con))
    return {h.number: px[i] for i, h in enumerate(lay.holes)}


def visible_truth(cam: CameraModel, s: Setup) -> set[int]:
    """Holes with no wire in them and no wire passing in front (truth, for the statistics only)."""
    lay = s.connector.layout
    img = truth_holes(cam, s.connector)
    out = set()
    for n in lay.numbers:
        if n in s.wires:
            continue
        clear = True
        for w in s.wires:
            wx, wy = img[w]
            hx, hy = img[n]
            # a wire rises from its hole: it covers holes above it (smaller row) within its width
            if hy < wy + 6 and abs(hx - wx) < 9.5 + 6:
                clear = False
        if clear:
            out.add(n)
    return out


def run_backlit(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int, rng: np.random.Generator,
                wires: bool, prior: bool = False) -> dict[str, Any]:
    """Back-lit accuracy figures over ``n`` frames.

    With ``prior``, each wired frame is analysed with the homography of the same connector
    analysed before its wires went in (as ``locate_holes`` does when it re-locates).
    """
    errs: list[float] = []
    pred_errs: list[float] = []
    all_found = 0
    failures: list[str] = []
    wrong_number = 0
    times: list[float] = []
    for i in range(n):
        s = random_setup(rng, layout, int(rng.integers(1, 5)) if wires else 0)
        img = ren.render(backlit_scene(s, i))
        h_prior = None
        if prior:
            before = Setup(s.connector, s.level, s.gradient, ())
            first = vision.analyse_backlit(ren.render(backlit_scene(before, i)), layout)
            h_prior = first.homography if first.ok else None
        t0 = time.perf_counter()
        a = vision.analyse_backlit(img, layout, prior=h_prior)
        times.append(time.perf_counter() - t0)
        truth = truth_holes(cam, s.connector, lit=True)
        if not a.ok:
            failures.append(a.reason)
            continue
        for num, (x, y) in a.found.items():
            e = float(np.hypot(x - truth[num][0], y - truth[num][1]))
            errs.append(e)
            if e > 3.0:
                wrong_number += 1
        if not wires and len(a.found) == len(layout.holes):
            all_found += 1
        if wires:
            for num in set(layout.numbers) - set(a.found):
                p = a.predicted[num]
                pred_errs.append(float(np.hypot(p[0] - truth[num][0], p[1] - truth[num][1])))
    e = np.array(errs) if errs else np.array([np.nan])
    out: dict[str, Any] = {
        "frames": n,
        "failed": len(failures),
        "failure_reasons": sorted(set(failures))[:5],
        "centroid_err_px_p50": float(np.percentile(e, 50)),
        "centroid_err_px_p99": float(np.percentile(e, 99)),
        "centroid_err_px_max": float(e.max()),
        "misnumbered_holes": wrong_number,
        "analysis_ms_p50": 1e3 * float(np.median(times)),
    }
    if not wires:
        out["all_holes_found_fraction"] = all_found / n
    else:
        pe = np.array(pred_errs) if pred_errs else np.array([np.nan])
        out["occluded_holes"] = len(pred_errs)
        out["occluded_pred_err_px_p95"] = float(np.percentile(pe, 95))
        out["occluded_pred_err_px_max"] = float(pe.max())
    return out


CELL_LIGHT_DEG = 10.0
"""The cell's front light elevation: from above, so a rounded tip's last rows are dark."""
TIP_LIT_DEG = -60.0
"""A front light from below, under which the pin's whole tip is visible."""


def pin_scene(s: Setup, tip: np.ndarray, finish: str, protrusion: float, frame: int,
              elevation: float = CELL_LIGHT_DEG) -> Scene:
    """A front-lit scene with a vertical pin whose tip is at ``tip``."""
    return Scene(
        connector=s.connector,
        wires=s.wires,
        pin=PinState(tip=tuple(tip), diameter=0.64, length=protrusion, finish=finish),
        fingertips=Fingertips(centre=tuple(tip + np.array([0.0, protrusion + 5.0, 0.0]))),
        lights=Lights(front_level=s.level, front_elevation_deg=elevation),
        gradient=s.gradient,
        frame_number=frame,
        noise_seed=10_000_000 + frame,
    )


def run_servo(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int,
              rng: np.random.Generator, elevation: float = CELL_LIGHT_DEG) -> dict[str, Any]:
    """Simulated descents onto strip 1 (above the reference point); entry frame vs truth.

    Truth is the projected tip point. Under the cell's light (from above) a rounded tip's
    last rows are dark, so the visible end enters later than the tip point; with
    ``elevation`` = :data:`TIP_LIT_DEG` the whole tip is visible.
    """
    fps = cam.frame_rate
    ok = 0
    late: list[int] = []
    miss_info: list[dict[str, Any]] = []
    tip_errs: list[float] = []
    x_errs: list[float] = []
    frame_id = 0
    for _run in range(n):
        s = random_setup(rng, layout, int(rng.integers(0, 4)))
        ref = s.connector.to_world([layout.reference_touch])[0]
        foot = ref + np.array([rng.uniform(-0.3, 0.3), 0.0, rng.uniform(-0.3, 0.3)])
        ref_img = cam.project([foot])[0]
        # Wires in front of the descending pin would hide it (a matter for the procedure, not
        # for the vision): keep only wires clear of the pin's column.
        holes_img = truth_holes(cam, s.connector)
        s.wires = tuple(w for w in s.wires if abs(holes_img[w][0] - ref_img[0]) > 20.0)
        strip = vision.Strip(y=float(ref_img[1] - 30.0), height=4.0, x0=ref_img[0] - 150, x1=ref_img[0] + 150)
        speed = float(rng.uniform(2.0, 10.0))
        finish = "gold" if rng.random() < 0.5 else "silver"
        prot = float(rng.uniform(10, 40))
        # start 8 frames above the strip's height, at a random phase
        h_entry = _height_for_row(cam, foot, strip.y)
        step = speed / fps
        h = h_entry + step * (8 + rng.random())
        true_frame = det_frame = None
        k = 0
        while k < 20 and (true_frame is None or det_frame is None or k < max(true_frame, det_frame) + 1):
            tip = foot + np.array([0.0, h, 0.0])
            trow = float(cam.project([tip])[0][1])
            img = ren.render(pin_scene(s, tip, finish, prot, frame_id, elevation))
            frame_id += 1
            r = vision.measure_strip(img, strip)
            if true_frame is None and trow >= strip.y:
                true_frame = k
            if det_frame is None and r.entered:
                det_frame = k
            if r.tip_y is not None and abs(trow - strip.y) < 4:
                tip_errs.append(r.tip_y - trow)
                if r.x_centroid is not None:
                    x_errs.append(r.x_centroid - float(cam.project([tip + np.array([0, 2.0, 0])])[0][0]))
            h -= step
            k += 1
        if true_frame is not None and det_frame is not None and abs(det_frame - true_frame) <= 1:
            ok += 1
        else:
            late.append(-99 if det_frame is None or true_frame is None else det_frame - true_frame)
            miss_info.append({"frames_late": late[-1], "finish": finish, "speed_mm_s": round(speed, 2),
                              "level": round(s.level, 3), "wires": len(s.wires)})
    te = np.abs(np.array(tip_errs)) if tip_errs else np.array([np.nan])
    xe = np.abs(np.array(x_errs)) if x_errs else np.array([np.nan])
    return {
        "runs": n,
        "within_one_frame_fraction": ok / max(n, 1),
        "misses": miss_info[:10],
        "tip_row_err_px_p50": float(np.percentile(te, 50)),
        "tip_row_err_px_p99": float(np.percentile(te, 99)),
        "x_centroid_err_px_p50": float(np.percentile(xe, 50)),
        "x_centroid_err_px_p99": float(np.percentile(xe, 99)),
    }


def _pin_over(cam: CameraModel, con: ConnectorState, uv: Any, row_above: float) -> tuple[np.ndarray, np.ndarray]:
    """A tip ``row_above`` px above the image of face point ``uv``: (tip world, tip image)."""
    foot = con.to_world([uv])[0]
    target = float(cam.project([foot])[0][1]) - row_above
    tip = foot + np.array([0.0, _height_for_row(cam, foot, target), 0.0])
    return tip, cam.project([tip])[0]


def tip_vs_background(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int,
                      rng: np.random.Generator) -> dict[str, Any]:
    """The visible end and the shoulder against the true tip row, over the dark background
    above the reference (strip 1) and over the lit face above a hole (strip 2), by finish.

    What matters to the procedure is the difference between the two places for one pin:
    a fixed point of the pin moves by nothing.
    """
    con = ConnectorState(layout, centre=(0.0, 12.0, 0.0), rotation_deg=0.0)
    places = {"above_reference": layout.reference_touch,
              "above_hole": [[h.u, h.v] for h in layout.holes if h.number in (1, 5, 9)]}
    out: dict[str, Any] = {}
    for finish in ("silver", "gold"):
        res: dict[str, dict[str, float]] = {}
        for place, uvs in places.items():
            ends: list[float] = []
            shoulders: list[float] = []
            for i in range(n):
                uv = uvs if place == "above_reference" else uvs[i % len(uvs)]
                tip, t = _pin_over(cam, con, uv, 30.0 + float(rng.uniform(-0.5, 0.5)))
                s = Setup(con, float(rng.uniform(0.25, 1.0)), (0.0, 0.0), ())
                scene = pin_scene(s, tip, finish, 25.0, i)
                scene = replace(scene, lights=replace(scene.lights, front_azimuth_deg=float(rng.uniform(-30, 30))))
                img = ren.render(scene)
                r = vision.measure_strip(img, vision.Strip(y=t[1] - 4.0, height=8.0, x0=t[0] - 12.0, x1=t[0] + 12.0))
                if r.tip_y is None or r.x_centroid is None:
                    continue
                ends.append(r.tip_y - t[1])
                sh = vision.pin_shoulder(img, r.x_centroid, r.tip_y)
                if sh is not None:
                    shoulders.append(sh - t[1])
            res[place] = {"end_minus_tip_px": float(np.mean(ends)), "shoulder_minus_tip_px": float(np.mean(shoulders)),
                          "frames": len(ends)}
        out[finish] = {
            **{f"{p}_{k}": v for p, d in res.items() for k, v in d.items()},
            "end_moves_px": res["above_hole"]["end_minus_tip_px"] - res["above_reference"]["end_minus_tip_px"],
            "shoulder_moves_px": res["above_hole"]["shoulder_minus_tip_px"]
            - res["above_reference"]["shoulder_minus_tip_px"],
        }
    return out


def x_bias_vs_light(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int,
                    rng: np.random.Generator) -> dict[str, Any]:
    """The strip's x centroid against the pin axis's image, by the front light's azimuth.

    The pin is over the face above holes 5 and 9, the band just above its tip (as in the
    sidestep); the axis's image is the projection of a point on it at the band's height.
    """
    con = ConnectorState(layout, centre=(0.0, 12.0, 0.0), rotation_deg=0.0)
    uvs = [[h.u, h.v] for h in layout.holes if h.number in (5, 9)]
    out: dict[str, Any] = {}
    for finish in ("silver", "gold"):
        for az in (-30.0, -15.0, 0.0, 15.0, 30.0):
            errs = []
            for i in range(n):
                tip, t = _pin_over(cam, con, uvs[i % 2], 30.0)
                tip = tip + np.array([float(rng.uniform(-0.05, 0.05)), 0.0, 0.0])
                t = cam.project([tip])[0]
                axis_x = float(cam.project([tip + np.array([0.0, 0.6, 0.0])])[0][0])
                s = Setup(con, 0.8, (0.0, 0.0), ())
                scene = pin_scene(s, tip, finish, 25.0, i)
                img = ren.render(replace(scene, lights=replace(scene.lights, front_azimuth_deg=az)))
                r = vision.measure_strip(img, vision.Strip(y=t[1] - 9.0, height=4.0, x0=0.0, x1=cam.width - 1.0))
                if r.x_centroid is not None:
                    errs.append(r.x_centroid - axis_x)
            out[f"{finish}_azimuth_{az:+.0f}_px"] = float(np.mean(errs)) if errs else float("nan")
    return out


def _height_for_row(cam: CameraModel, foot: np.ndarray, row: float) -> float:
    lo, hi = 0.0, 30.0
    for _ in range(60):
        m = 0.5 * (lo + hi)
        if cam.project([foot + np.array([0.0, m, 0.0])])[0][1] > row:
            lo = m
        else:
            hi = m
    return 0.5 * (lo + hi)


def run_empty(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int,
              rng: np.random.Generator) -> dict[str, Any]:
    """Frames with no pin tip in the strip (no pin, or the pin well above): false detections."""
    false = 0
    setups = [random_setup(rng, layout, int(rng.integers(0, 5))) for _ in range(max(n // 200, 1))]
    for i in range(n):
        s = setups[i % len(setups)]
        ref = s.connector.to_world([layout.reference_touch])[0]
        ref_img = cam.project([ref])[0]
        y = float(ref_img[1] - rng.uniform(5.0, 120.0))
        strip = vision.Strip(y=y, height=4.0, x0=10.0, x1=cam.width - 11.0)
        if i % 2 == 0:
            scene = Scene(connector=s.connector, wires=s.wires, lights=Lights(front_level=s.level),
                          gradient=s.gradient, frame_number=i, noise_seed=20_000_000 + i)
        else:
            foot = ref + np.array([rng.uniform(-6, 6), 0.0, 0.0])
            h = _height_for_row(cam, foot, y - vision.MARGIN_ABOVE - 2.0) + float(rng.uniform(0.0, 10.0))
            scene = pin_scene(s, foot + np.array([0.0, h, 0.0]), "silver" if i % 4 == 1 else "gold",
                              25.0, 20_000_000 + i)
        img = ren.render(scene)
        r = vision.measure_strip(img, strip)
        if r.entered or r.tip_in:
            false += 1
    return {"frames": n, "false_detections": false}


def strip_rule_study(cam: CameraModel, layout: ConnectorLayout, n: int, rng: np.random.Generator,
                     noise_px: float = 0.05) -> dict[str, Any]:
    """Tip position error at the hole (mm) for the report's rule and the two corrections."""
    res: dict[str, list[tuple[float, float]]] = {"report_rule": [], "depth_ratio": [], "full": []}
    for _ in range(n):
        s = random_setup(rng, layout)
        con = s.connector
        uv = np.array([[h.u, h.v] for h in layout.holes])
        world = con.to_world(uv)
        px = cam.project(world)
        hmat = geometry.fit_homography(uv, px + rng.normal(0.0, noise_px, px.shape))
        ref = con.to_world([layout.reference_touch])[0]
        h0 = _height_for_row(cam, ref, float(cam.project([ref])[0][1]) - 30.0)
        for i, hole in enumerate(layout.holes):
            full = geometry.strip_target(hmat, layout.reference_touch, (hole.u, hole.v), 30.0,
                                         principal_point=cam.principal_point)
            first = geometry.strip_offset(hmat, layout.reference_touch, (hole.u, hole.v), 30.0)
            for name, (dy, dx) in (("report_rule", (30.0, 0.0)), ("depth_ratio", (first, 0.0)),
                                   ("full", (full.offset_px, full.x_shift_px))):
                target = px[i] + np.array([dx, -dy])
                xz = _solve_xz(cam, world[i, 1] + h0, target, world[i, [0, 2]])
                res[name].append((float(xz[0] - world[i, 0]), float(xz[1] - world[i, 2])))
    out: dict[str, Any] = {"connectors": n, "hole_noise_px": noise_px}
    for name, v in res.items():
        a = np.abs(np.array(v))
        out[name] = {"xw_mm_max": float(a[:, 0].max()), "xw_mm_rms": float(np.sqrt((a[:, 0] ** 2).mean())),
                     "zw_mm_max": float(a[:, 1].max()), "zw_mm_rms": float(np.sqrt((a[:, 1] ** 2).mean()))}
    return out


def _solve_xz(cam: CameraModel, y: float, target: np.ndarray, guess: np.ndarray) -> np.ndarray:
    p = np.array(guess, dtype=float)
    for _ in range(8):
        pt = np.array([p[0], y, p[1]])
        f0 = cam.project([pt])[0] - target
        jac = np.zeros((2, 2))
        for k, dv in enumerate(([1e-4, 0, 0], [0, 0, 1e-4])):
            jac[:, k] = (cam.project([pt + np.array(dv)])[0] - cam.project([pt])[0]) / 1e-4
        p = p - np.linalg.solve(jac, f0)
    return p


DEPTHS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
"""Opening depths (mm) of ``holes_face_plane``; the chamfer is the brief's 0.2 mm (none at 0)."""


def teach_gains(cam: CameraModel, con: ConnectorState) -> tuple[float, float]:
    """The image gains the LED teach measures (rows per mm down, rows per mm toward the camera), at the reference."""
    led = con.to_world([con.layout.reference_touch])[0] + np.array([0.0, 0.8, 0.0])
    dy, dz = np.array([0.0, 0.5, 0.0]), np.array([0.0, 0.0, 0.5])
    rows = cam.project(np.array([led - dy, led + dy, led - dz, led + dz]))[:, 1]
    return float(rows[0] - rows[1]), float(rows[2] - rows[3])


def holes_face_plane(cam: CameraModel, ren: Renderer, layout: ConnectorLayout, n: int,
                     rng: np.random.Generator) -> dict[str, Any]:
    """Hole centroids against the true face-plane centres, by opening depth: as seen and corrected."""
    out: dict[str, Any] = {}
    for depth in DEPTHS:
        lay = replace(layout, chamfer=min(layout.chamfer, depth), opening_depth=depth)
        seen: list[float] = []
        fixed: list[float] = []
        naive: list[float] = []
        failed = 0
        for i in range(n):
            s = random_setup(rng, lay)
            on = ren.render(backlit_scene(s, 2 * i))
            off = ren.render(replace(backlit_scene(s, 2 * i + 1), lights=Lights(front_level=s.level)))
            diff = np.clip(on.astype(np.int16) - off.astype(np.int16), 0, 255).astype(np.uint8)
            a = vision.analyse_backlit(diff, lay)
            if not a.ok:
                failed += 1
                continue
            gains = teach_gains(cam, s.connector)
            shift = vision.opening_offset_px(lay, *gains)
            truth = truth_holes(cam, s.connector)
            for k, (x, y) in a.found.items():
                seen.append(float(np.hypot(x - truth[k][0], y - truth[k][1])))
                fixed.append(float(np.hypot(x - truth[k][0], y - shift - truth[k][1])))
                naive.append(float(np.hypot(x - truth[k][0], y - depth * gains[0] - truth[k][1])))
        tag = f"depth_{depth:.1f}mm"
        out[f"{tag}_seen_p99_px"] = float(np.percentile(seen, 99)) if seen else float("nan")
        out[f"{tag}_depth_x_gain_p99_px"] = float(np.percentile(naive, 99)) if naive else float("nan")
        out[f"{tag}_corrected_p50_px"] = float(np.median(fixed)) if fixed else float("nan")
        out[f"{tag}_corrected_p99_px"] = float(np.percentile(fixed, 99)) if fixed else float("nan")
        out[f"{tag}_holes"] = len(seen)
        out[f"{tag}_frames_not_analysed"] = failed
    return out


NOISE_CASES = ((0.8, 0.0), (2.0, 0.75), (4.0, 0.0), (0.0, 1.5), (4.0, 1.5))
"""(read noise sigma, defocus sigma px) of ``pin_noise``: the cell's default, then the trials' range."""


def _err_stats(errs: list[float], tried: int, tag: str) -> dict[str, float]:
    a = np.array(errs) if errs else np.array([np.nan])
    return {f"{tag}_p50_px": float(np.median(a)), f"{tag}_abs_p99_px": float(np.percentile(np.abs(a), 99)),
            f"{tag}_spread_p99_px": float(np.percentile(np.abs(a - np.median(a)), 99)),
            f"{tag}_missed": float(1.0 - len(errs) / max(tried, 1))}


def pin_noise(cam: CameraModel, layout: ConnectorLayout, n: int, rng: np.random.Generator) -> dict[str, Any]:
    """The pin's tip, shoulder and band x centroid against the exact projection, by finish, noise and defocus.

    Per case ``n`` frames of a vertical pin whose tip is 30 px (+-0.5) above the image of a
    point, over the dark background above the reference (strip 1) and over the lit face
    above a hole (strip 2, the sidestep's band): front light level 0.25-1, azimuth +-30 deg.
    ``tip``: the strip's tip row minus the projected tip's row; ``shoulder``: the shoulder
    plus the tip-to-shoulder offset measured in the same frame over the dark background
    (strip 1; the servo's strip-2 reading) minus the tip's row; ``band_x``: the x centroid of
    the band :data:`SIDESTEP_GAP_PX` rows above the tip minus the projected axis at the
    band's centre; ``find_pin``: its tip row minus the projected one. ``missed``: frames in
    which the measurement returned nothing (the servo counts those as a lost feature).
    """
    con = ConnectorState(layout, centre=(0.0, 12.0, 0.0), rotation_deg=0.0)
    holes_uv = [[h.u, h.v] for h in layout.holes if h.number in (1, 3, 5, 7, 9, 11)]
    out: dict[str, Any] = {}
    gap = 3.0  # skills.servo.SIDESTEP_GAP_PX (the benchmarks do not import the skills)
    band = 4.0
    for noise, blur in NOISE_CASES:
        ren = Renderer(cam, {"read_noise": noise, "blur": blur})
        for finish in ("silver", "gold"):
            tip_e: dict[str, list[float]] = {"dark": [], "face": []}
            sh_e: list[float] = []
            band_e: list[float] = []
            find_e: list[float] = []
            for i in range(n):
                level = float(rng.uniform(0.25, 1.0))
                az = float(rng.uniform(-30.0, 30.0))
                offsets: list[float] = []
                for place in ("dark", "face"):
                    uv = layout.reference_touch if place == "dark" else holes_uv[i % len(holes_uv)]
                    tip, t = _pin_over(cam, con, uv, 30.0 + float(rng.uniform(-0.5, 0.5)))
                    tip = tip + np.array([float(rng.uniform(-0.05, 0.05)), 0.0, 0.0])
                    t = cam.project([tip])[0]
                    s = Setup(con, level, (0.0, 0.0), ())
                    scene = pin_scene(s, tip, finish, 25.0, 2 * i + (place == "face"))
                    img = ren.render(replace(scene, lights=replace(scene.lights, front_azimuth_deg=az)))
                    r = vision.measure_strip(img, vision.Strip(y=t[1] - 4.0, height=8.0, x0=t[0] - 12.0,
                                                               x1=t[0] + 12.0))
                    if r.tip_y is not None:
                        tip_e[place].append(r.tip_y - t[1])
                    end = r.tip_y if r.tip_y is not None else t[1]
                    xc = r.x_centroid if r.x_centroid is not None else t[0]
                    sh = vision.pin_shoulder(img, xc, end, below=6.0)
                    if place == "dark" and sh is not None and r.tip_y is not None:
                        offsets.append(r.tip_y - sh)
                    if place == "face":
                        if sh is not None and offsets:
                            sh_e.append(sh + offsets[0] - t[1])
                        axis_x = float(cam.project([tip + np.array([0.0, 0.6, 0.0])])[0][0])
                        rb = vision.measure_strip(img, vision.Strip(y=t[1] - band - gap, height=band, x0=0.0,
                                                                    x1=cam.width - 1.0))
                        if rb.x_centroid is not None:
                            band_e.append(rb.x_centroid - axis_x)
                        obs = vision.find_pin(img, roi=vision.Window(t[0] - 12.0, 0.0, t[0] + 12.0, t[1] + 25.0))
                        if obs is not None:
                            find_e.append(obs.tip[1] - t[1])
            tag = f"noise_{noise:g}_blur_{blur:g}_{finish}"
            out[tag] = {**_err_stats(tip_e["dark"], n, "tip_dark"), **_err_stats(tip_e["face"], n, "tip_face"),
                        **_err_stats(sh_e, n, "shoulder_face"), **_err_stats(band_e, n, "band_x"),
                        **_err_stats(find_e, n, "find_pin_face")}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500, help="back-lit frames (each: without and with wires)")
    ap.add_argument("--servo", type=int, default=1000, help="simulated descents")
    ap.add_argument("--empty", type=int, default=10000, help="frames without a pin in the strip")
    ap.add_argument("--study", type=int, default=200, help="connector poses for the strip-rule study")
    ap.add_argument("--shading", type=int, default=40, help="frames per case of the shading studies")
    ap.add_argument("--depths", type=int, default=40, help="frames per opening depth of holes_face_plane")
    ap.add_argument("--noise-frames", type=int, default=60, help="frames per finish and case of pin_noise")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true", help="print JSON")
    ap.add_argument("--sections", default="", help="comma-separated sections to run (default: all)")
    args = ap.parse_args(argv)
    layout = load_connector(LAYOUT)
    cam = CameraModel()
    ren = Renderer(cam)
    rng = np.random.default_rng(args.seed)
    t0 = time.time()
    sections: list[tuple[str, Any]] = [
        ("backlit", lambda: run_backlit(cam, ren, layout, args.n, rng, wires=False)),
        ("backlit_wires", lambda: run_backlit(cam, ren, layout, args.n, rng, wires=True)),
        ("backlit_wires_prior", lambda: run_backlit(cam, ren, layout, args.n, rng, wires=True, prior=True)),
        ("servo", lambda: run_servo(cam, ren, layout, args.servo, rng)),
        ("servo_tip_lit", lambda: run_servo(cam, ren, layout, args.servo, rng, TIP_LIT_DEG)),
        ("no_pin", lambda: run_empty(cam, ren, layout, args.empty, rng)),
        ("strip_rule", lambda: strip_rule_study(cam, layout, args.study, rng)),
        ("tip_vs_background", lambda: tip_vs_background(cam, ren, layout, args.shading, rng)),
        ("x_bias_vs_light", lambda: x_bias_vs_light(cam, ren, layout, args.shading, rng)),
        ("holes_face_plane", lambda: holes_face_plane(cam, ren, layout, args.depths, rng)),
        ("pin_noise", lambda: pin_noise(cam, layout, args.noise_frames, rng)),
    ]
    wanted = {v.strip() for v in args.sections.split(",") if v.strip()}
    unknown = wanted - {name for name, _ in sections}
    if unknown:
        ap.error(f"unknown sections {sorted(unknown)}; choose from {', '.join(name for name, _ in sections)}")
    out: dict[str, Any] = {}
    for name, fn in sections:
        if wanted and name not in wanted:
            continue
        out[name] = fn()
        if not args.json:
            print(f"[{name}]")
            for k, v in out[name].items():
                if isinstance(v, dict):
                    print(f"  {k}:")
                    for k2, v2 in v.items():
                        print(f"    {k2}: {v2:.4g}" if isinstance(v2, float) else f"    {k2}: {v2}", flush=True)
                else:
                    print(f"  {k}: {v:.4g}" if isinstance(v, float) else f"  {k}: {v}", flush=True)
    out["seconds"] = round(time.time() - t0, 1)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"seconds: {out['seconds']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
