"""Throughput of the vision step (frames per second at 640x480), and of what feeds it.

    .venv/bin/python benchmarks/bench_vision.py

Measures, in one process on the same frames: measuring λ and κ in a frame
(`pdmap.vision.measure`), adding the seeded camera noise of a replay, rendering
a synthetic frame, and loss-free playback of the shipped recording. Reported
as frames per second and as a multiple of the D435's 30 frames per second.
"""

from __future__ import annotations

import time

import numpy as np

from pdmap import vision
from pdmap._repo import paths
from pdmap.hardware import render
from pdmap.hardware.camera import Frameset, play_recording
from pdmap.physics import kinematics

CAMERA_FPS = 30.0


def rate(fn, items) -> float:
    start = time.perf_counter()
    count = sum(1 for item in items if fn(item) is not None)
    return count / (time.perf_counter() - start)


def main() -> None:
    scene = render.Scene()
    calibration = vision.Calibration(base_px=scene.base_pixel)
    poses = [(lam, k) for lam in np.linspace(120, 145, 10) for k in np.linspace(-0.009, 0.009, 10)]
    backbones = [kinematics.backbone(lam, abs(k), np.pi if k > 0 else 0.0, 80) for lam, k in poses]
    rendered = [render.render(scene, b) for b in backbones]
    rng = np.random.default_rng(0)
    noisy = [render.add_camera_noise(c, d, rng) for c, d in rendered]
    frames = [Frameset(i + 1, 0.0, c, d, scene.intrinsics) for i, (c, d) in enumerate(noisy)]
    results = {
        "measure λ, κ in a frame (vision.measure)": rate(
            lambda f: vision.measure(f, calibration), frames
        ),
        "add camera noise (render.add_camera_noise)": rate(
            lambda cd: render.add_camera_noise(*cd, rng), rendered
        ),
        "render a synthetic frame (render.render)": rate(
            lambda b: render.render(scene, b), backbones
        ),
        "play back the shipped recording (camera.play_recording)": rate(
            lambda f: f, play_recording(paths.RAW / "babbling_planar" / "camera.db3")
        ),
    }
    print("| step, 640x480 | frames/s | x real time (30 fps) |")
    print("|---|---|---|")
    for name, fps in results.items():
        print(f"| {name} | {fps:.0f} | {fps / CAMERA_FPS:.1f} |")


if __name__ == "__main__":
    main()
