"""Hole centroids in a back-lit frame alone vs in back-lit minus front-lit (what locate_holes uses).

    python -m benchmarks.accuracy_holes_difference [--frames 150] [--seed 3]

Random connector poses within the fixture's uncertainty, back and front light levels drawn
independently in 25-100 %; errors against the exact projection of each hole's centre.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from pinsert.hal.sim.optics import CameraModel
from pinsert.hal.sim.render import ConnectorState, Lights, Renderer, Scene
from pinsert.perception import vision
from pinsert.perception.connector import load_connector


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--seed", type=int, default=3)
    a = p.parse_args(argv)
    lay = load_connector("configs/connectors/circular13.yaml")
    cam = CameraModel()
    rng = np.random.default_rng(a.seed)
    renderer = Renderer(cam, rng=np.random.default_rng(0))
    errors: dict[str, list[float]] = {"back-lit frame": [], "difference": []}
    failed = dict.fromkeys(errors, 0)
    for i in range(a.frames):
        c = ConnectorState(lay, centre=(rng.uniform(-1, 1), 12 + rng.uniform(-2, 2), rng.uniform(-1, 1)),
                           rotation_deg=rng.uniform(-15, 15))
        back, front = rng.uniform(0.25, 1.0), rng.uniform(0.25, 1.0)
        on = renderer.render(Scene(connector=c, lights=Lights(back_on=True, back_level=back, front_level=front),
                                   frame_number=2 * i, noise_seed=2 * i))
        off = renderer.render(Scene(connector=c, lights=Lights(back_on=False, front_level=front),
                                    frame_number=2 * i + 1, noise_seed=2 * i + 1))
        diff = np.clip(on.astype(np.int16) - off.astype(np.int16), 0, 255).astype(np.uint8)
        truth = {h.number: cam.project(c.to_world([[h.u, h.v]]))[0] for h in lay.holes}
        for name, img in (("back-lit frame", on), ("difference", diff)):
            res = vision.analyse_backlit(img, lay)
            if not res.ok:
                failed[name] += 1
                continue
            errors[name] += [float(np.hypot(*(np.array(res.found[k]) - truth[k]))) for k in res.found]
    for name, e in errors.items():
        v = np.array(e)
        print(f"{name:15s}: {len(v)} holes, {failed[name]} frames not analysed; centroid error "
              f"p50 {np.median(v):.3f} px, p99 {np.percentile(v, 99):.3f} px, max {v.max():.3f} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
