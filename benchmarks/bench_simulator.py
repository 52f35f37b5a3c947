"""Speed of the simulated rig: steady states, and one babbling sample end to end.

    .venv/bin/python benchmarks/bench_simulator.py

In one process: the simulator's steady states q*(p) for the shipped babbling's
734 planar pressure points and for 2,400 random 3-D pressure points, solved
at once (``SimulatedSegment.equilibrium`` on an ``(n, 3)`` array) and one
point after another (the same solver called per point, as the simulator did
before it was vectorised); then one babbling sample of the simulated rig,
step by step (advance through valve, hysteresis and creep; render colour and
depth; seeded camera noise; vision), over the first 200 samples of the shipped
babbling run (4 samples a second): the mean and the median of each step per sample.
"""

from __future__ import annotations

import time

import numpy as np
from timing import timed

from pdmap import vision
from pdmap.acquisition import babbling
from pdmap.hardware import render
from pdmap.hardware.rig import SimulatedRig
from pdmap.physics.robot import SimulatedSegment


def steady_states() -> None:
    segment = SimulatedSegment.with_fabrication_errors(0)
    _, planar = babbling.planar_babbling(734, 4.0, 100.0)
    spatial = np.random.default_rng(0).uniform(0.0, 100.0, (2400, 3))
    print("| steady states | points | at once s | one by one s | speed-up |")
    print("|---|---|---|---|---|")
    for name, points in (("planar babbling", planar), ("3-D, random", spatial)):
        batched = timed(lambda p=points: segment.equilibrium(p)).median
        sample = points[:: max(1, len(points) // 200)]  # the per-point loop on a subset, scaled
        single = timed(lambda s=sample: [segment.equilibrium(p) for p in s]).median
        single *= len(points) / len(sample)
        print(
            f"| {name} | {len(points)} | {batched:.3f} | {single:.2f} | {single / batched:.0f}x |"
        )


def rig_sample(n_samples: int = 200) -> None:
    times, commands = babbling.planar_babbling(734, 4.0, 100.0)  # the shipped run, 4 Hz
    times, commands = times[:n_samples], commands[:n_samples]
    steps = np.diff(times, append=times[-1] + times[1] - times[0])
    noise = render.CameraNoise(seed=0)
    parts = {key: [] for key in ("advance", "render", "camera noise", "vision")}
    with SimulatedRig() as rig:
        for k, (command, step) in enumerate(zip(commands, steps, strict=True)):
            t0 = time.perf_counter()
            rig.command(command)
            rig.advance(float(step))
            t1 = time.perf_counter()
            capture = rig.capture()
            t2 = time.perf_counter()
            frames = capture.frames
            frames.color_bgr, frames.depth_raw = noise(frames.color_bgr, frames.depth_raw, k)
            t3 = time.perf_counter()
            vision.measure(frames, rig.calibration)
            t4 = time.perf_counter()
            for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                parts[key].append(dt)
    # the first sample also draws the camera noise's banks (once a run); the mean of the
    # others is what each further sample costs, the median leaves out the samples another
    # process on the machine interrupted
    totals = np.sum(list(parts.values()), axis=0)
    print(f"first sample, with the noise banks drawn once a run: {1e3 * totals[0]:.1f} ms")
    print()
    print(
        "| one babbling sample of the simulated rig, 640x480 (samples 2-200) | mean ms | median ms |"
    )
    print("|---|---|---|")
    for key, spent in (*parts.items(), ("**in all**", totals)):
        print(f"| {key} | {1e3 * np.mean(spent[1:]):.2f} | {1e3 * np.median(spent[1:]):.2f} |")


if __name__ == "__main__":
    steady_states()
    print()
    rig_sample()
