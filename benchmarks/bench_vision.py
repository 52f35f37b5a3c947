"""Throughput of the vision step (frames per second at 640x480), and of what feeds it.

    .venv/bin/python benchmarks/bench_vision.py

Measures, in one process on the same frames: measuring λ and κ in a frame
(`pdmap.vision.measure`), adding the seeded camera noise of a replay (and, as its
peer, noise drawn fresh for every frame), rendering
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


def fresh_noise(color, depth_mm, rng, grey_sigma=4.0, depth_sigma_mm=1.0):
    """The peer: a million new Gaussian deviates per frame, as pdmap drew them until this benchmark was written."""
    noisy = color.astype(np.float32) + rng.normal(0.0, grey_sigma, color.shape).astype(np.float32)
    noisy_depth = depth_mm.astype(np.float32) + rng.normal(0.0, depth_sigma_mm, depth_mm.shape)
    return (
        np.clip(np.round(noisy), 0, 255).astype(np.uint8),
        np.clip(np.round(noisy_depth), 0, 65535).astype(np.uint16),
    )


def main() -> None:
    scene = render.Scene()
    calibration = vision.Calibration(base_px=scene.base_pixel)
    poses = [(lam, k) for lam in np.linspace(120, 145, 10) for k in np.linspace(-0.009, 0.009, 10)]
    backbones = [kinematics.backbone(lam, abs(k), np.pi if k > 0 else 0.0, 80) for lam, k in poses]
    rendered = [render.render(scene, b) for b in backbones]
    noise = render.CameraNoise(seed=0)
    noisy = [noise(c, d, i) for i, (c, d) in enumerate(rendered)]
    frames = [Frameset(i + 1, 0.0, c, d, scene.intrinsics) for i, (c, d) in enumerate(noisy)]
    rng = np.random.default_rng(0)
    results = {
        "measure λ, κ in a frame (vision.measure)": rate(
            lambda f: vision.measure(f, calibration), frames
        ),
        "add camera noise (render.CameraNoise, a seeded bank)": rate(
            lambda cd: noise(*cd, 0), rendered
        ),
        "add camera noise drawn fresh per frame (the previous way)": rate(
            lambda cd: fresh_noise(*cd, rng), rendered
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
