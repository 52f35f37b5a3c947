"""Speed of pdmap.SOM against MiniSom and xpysom, in one process, on the same data.

    make bench              # installs benchmarks/requirements.txt into .venv, then runs this
    .venv/bin/python benchmarks/bench_som.py [--quick] [--only online|batch]

Prints a Markdown table (times are medians over repeats; ratios = peer / pdmap)
and the peak memory of a 1,000,000-sample batch run. Errors (QE, TE) are
computed for every library by the same pdmap functions on the same scaled data.
The data are synthetic ramps like the paper's 734 samples, min-max scaled,
seed 0.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import platform
import subprocess
import sys
from importlib.metadata import version

import numpy as np
from timing import timed

from pdmap import SOM
from pdmap.som import schedule, time_constant_for


def PAPER_RULE(**options) -> SOM:
    """pdmap's map on the schedule the peers run: σ 30 -> 1 and γ 0.5 -> 0.01 by equation 8,
    training only (no read-out smoothing, which no peer has)."""
    return SOM(
        60,
        60,
        seed=0,
        sigma=30.0,
        sigma_final=1.0,
        gamma=0.5,
        gamma_final=0.01,
        smoothing=None,
        **options,
    )


def ramp_data(n: int, seed: int = 0) -> np.ndarray:
    """Triangular pressure ramps (periods 97 and 367 samples per 734) and smooth λ, κ, scaled."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)

    def tri(period):
        return 1 - np.abs((k % period) / period * 2 - 1)

    p1 = tri(97 * n / 734) + 0.02 * rng.standard_normal(n)
    p23 = tri(367 * n / 734) + 0.02 * rng.standard_normal(n)
    lam = 1 + 0.25 * (p1 + p23) - 0.1 * (p1 - p23) ** 2 + 0.01 * rng.standard_normal(n)
    kap = np.tanh(2 * (p1 - p23)) * (1 + 0.5 * (p1 + p23)) + 0.01 * rng.standard_normal(n)
    x = np.column_stack([p1, p23, lam, kap])
    return (x - x.min(0)) / (x.max(0) - x.min(0))


def errors(weights: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """QE and TE of any codebook, by pdmap's definitions (data already in [0, 1])."""
    som = SOM(weights.shape[0], weights.shape[1])
    som.weights_ = np.asarray(weights, dtype=float)
    som.offset_, som.scale_ = np.zeros(x.shape[1]), np.ones(x.shape[1])
    return som.quantization_error(x), som.topographic_error(x)


def initial_codebook(x: np.ndarray, rows: int, cols: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return x[rng.choice(len(x), rows * cols)].reshape(rows, cols, x.shape[1]).copy()


def bench_online(x, epochs, repeats):
    """The paper's rule: pdmap's compiled loop against MiniSom with the same schedule."""
    from minisom import MiniSom

    w0 = initial_codebook(x, 60, 60)
    n_steps = epochs * len(x)

    def run_pdmap():
        return PAPER_RULE(init=w0).fit(x, epochs=epochs).weights_

    eta = time_constant_for(n_steps)
    sig, gam = schedule(30.0, 1.0, eta, n_steps), schedule(0.5, 0.01, eta, n_steps)

    def run_minisom():
        ref = MiniSom(
            60,
            60,
            x.shape[1],
            sigma=30.0,
            learning_rate=0.5,
            neighborhood_function="gaussian",
            random_seed=0,
            decay_function=lambda _lr, t, _max: gam[t],
        )
        ref._sigma_decay_function = lambda _s, t, _max: sig[t]
        ref._weights = w0.copy()
        ref.train(x, n_steps, random_order=True)
        return ref._weights

    run_pdmap()  # compile the kernel
    ours, peer = timed(run_pdmap, repeats), timed(run_minisom, 1)
    t_ours, w_ours, t_peer, w_peer = ours.median, ours.result, peer.median, peer.result
    return t_ours, errors(w_ours, x), t_peer, errors(w_peer, x)


def bench_batch(x, epochs, repeats, peer_repeats):
    """Kohonen's batch map: pdmap against xpysom (numpy backend), σ 30 -> 1."""
    with contextlib.redirect_stdout(io.StringIO()):  # its "CuPy could not be imported"
        from xpysom import XPySom

    w0 = initial_codebook(x, 60, 60)

    # the same last σ as xpysom's exponential schedule, 30 (1/30)^((T-1)/T), for equal errors
    last_sigma = 30.0 * (1.0 / 30.0) ** ((epochs - 1) / epochs)
    eta = time_constant_for(epochs, final_gap=(last_sigma - 1.0) / 29.0)

    def run_pdmap():
        som = PAPER_RULE(eta=eta, init=w0)
        return som.fit(x, "batch", epochs).weights_

    def run_xpysom():
        peer = XPySom(
            60,
            60,
            x.shape[1],
            sigma=30.0,
            sigmaN=1.0,
            learning_rate=0.5,
            neighborhood_function="gaussian",
            std_coeff=1.0,  # exp(-d²/2σ²) as in equation 6; xpysom's default 0.5 halves σ
            random_seed=0,
            xp=np,
        )
        peer._weights = w0.astype(np.float32)
        peer.train(x, epochs)
        return np.asarray(peer._weights)

    ours, peer = timed(run_pdmap, repeats), timed(run_xpysom, peer_repeats)
    t_ours, w_ours, t_peer, w_peer = ours.median, ours.result, peer.median, peer.result
    return t_ours, errors(w_ours, x), t_peer, errors(w_peer, x)


MILLION = """
import resource, time, numpy as np, sys
sys.path.insert(0, {here!r})
from bench_som import ramp_data
from pdmap import SOM
x = ramp_data(1_000_000)
start = time.perf_counter()
SOM(60, 60, seed=0, smoothing=None).fit(x, mode="batch", epochs=10)
print(time.perf_counter() - start, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def bench_million() -> tuple[float, float]:
    """Time and peak resident memory [MB] of 10 batch epochs on 1,000,000 x 4 samples."""
    from pathlib import Path

    code = MILLION.format(here=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    seconds, rss_kb = out.stdout.split()
    return float(seconds), float(rss_kb) / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer epochs, for a smoke run")
    parser.add_argument(
        "--only", choices=("online", "batch"), help="run only the online or the batch rows"
    )
    options = parser.parse_args()
    quick = options.quick
    small, large = ramp_data(734), ramp_data(100_000)
    rows = []
    if options.only != "batch":
        for online_epochs in (10,) if quick else (30, 100):
            t, e, tp, ep = bench_online(small, online_epochs, repeats=3)
            rows.append(("online, 60x60, 734 samples", online_epochs, "MiniSom", t, e, tp, ep))
    if options.only != "online":
        batch_epochs = 10 if quick else 100
        t, e, tp, ep = bench_batch(small, batch_epochs, repeats=5, peer_repeats=3)
        rows.append(("batch, 60x60, 734 samples", batch_epochs, "xpysom", t, e, tp, ep))
        t, e, tp, ep = bench_batch(large, 2 if quick else 10, repeats=3, peer_repeats=1)
        rows.append(("batch, 60x60, 100,000 samples", 2 if quick else 10, "xpysom", t, e, tp, ep))
    print(
        f"Python {platform.python_version()}, numpy {np.__version__}, numba {version('numba')}, "
        f"MiniSom {version('minisom')}, xpysom {version('xpysom')}, "
        f"{platform.machine()} ({platform.processor() or 'cpu'})\n"
    )
    print(
        "| workload | epochs | peer | pdmap s | pdmap QE / TE | peer s | peer QE / TE | speed-up |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, epochs, peer, t, (qe, te), tp, (qep, tep) in rows:
        print(
            f"| {name} | {epochs} | {peer} | {t:.3f} | {qe:.4f} / {te:.3f} | {tp:.3f} | "
            f"{qep:.4f} / {tep:.3f} | **{tp / t:.1f}x** |"
        )
    if not quick and options.only != "online":
        seconds, peak_mb = bench_million()
        print(
            f"\n1,000,000 x 4 samples, 60x60, 10 batch epochs: {seconds:.1f} s, "
            f"peak resident memory {peak_mb:.0f} MB"
        )


if __name__ == "__main__":
    main()
