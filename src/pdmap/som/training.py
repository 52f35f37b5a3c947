"""Training a map: the schedule of equation 8 and the epochs of the online and batch rules.

The compiled loops are in :mod:`pdmap.som.kernels`; this module runs them
epoch by epoch, with the schedule, the sample order and a callback.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm.auto import tqdm

from pdmap import checks
from pdmap.som import kernels
from pdmap.som.grid import Lattice

if TYPE_CHECKING:
    from pdmap.som.estimator import SOM

#: Default share of the initial σ - σ̃ (and γ - γ̃) gap left at the last update.
FINAL_GAP = 0.01


def time_constant_for(n_steps: int, final_gap: float = FINAL_GAP) -> float:
    """η such that equation 8 shrinks the gap to ``final_gap`` over ``n_steps`` steps.

    Equation 8 gives σ_t - σ̃ = (σ_0 - σ̃)(1 - 1/η)^t, so the value used at the
    last step, t = n_steps - 1, is σ̃ + final_gap (σ_0 - σ̃) when
    η = 1 / (1 - final_gap^(1/(n_steps - 1))).
    """
    if n_steps < 2:
        return 1.0
    return 1.0 / (1.0 - final_gap ** (1.0 / (n_steps - 1)))


def schedule(start: float, final: float, eta: float, n_steps: int) -> NDArray[np.float64]:
    """The values of equation 8, v_{t+1} = v_t - (v_t - ṽ)/η, for t = 0 .. n_steps - 1."""
    return final + (start - final) * (1.0 - 1.0 / eta) ** np.arange(n_steps)


def check_gain(name: str, value: object) -> float:
    """A learning gain of equation 7: in (0, 1], or the update would overshoot the sample."""
    gain = checks.positive(name, value)
    if gain > 1:
        raise ValueError(f"{name} must be at most 1 (equation 7 would overshoot), got {value}")
    return gain


def check_eta(eta: object) -> None:
    """η of equation 8: None (chosen per fit) or at least 1, or the schedule would overshoot."""
    if eta is not None and not (checks.positive("eta", eta) >= 1):
        raise ValueError(f"eta must be at least 1 (equation 8 would overshoot), got {eta}")


def train(
    weights: NDArray,
    scaled: NDArray,
    mode: str,
    epochs: int,
    rng: np.random.Generator | None,
    start: tuple[float, float, float, float],
    eta: float | None,
    after_epoch: Callable[[int, NDArray, float, float], None],
    progress: bool = False,
) -> None:
    """Run ``epochs`` epochs from ``weights`` ``(*lattice shape, d)`` (scaled units).

    ``start`` = (σ, γ, σ̃, γ̃); ``rng`` draws each online epoch's sample order
    (None: the data's order); ``eta`` None picks :func:`time_constant_for` the
    whole run. ``after_epoch(e, weights, σ, γ)`` gets a copy of the weights
    after each epoch e = 1, 2, ...: the caller keeps them.
    """
    sigma, gamma, sigma_final, gamma_final = start
    shape = weights.shape
    lattice = Lattice(shape[:-1])
    bar = tqdm(range(epochs), desc=f"SOM {mode}", disable=not progress, leave=False)
    if mode == "batch":
        eta = eta if eta is not None else time_constant_for(epochs)
        for epoch in bar:
            weights = kernels.batch_epoch(weights, scaled, sigma)
            sigma -= (sigma - sigma_final) / eta
            after_epoch(epoch + 1, weights, sigma, gamma)
        return
    eta = eta if eta is not None else time_constant_for(epochs * len(scaled))
    weights_t = np.ascontiguousarray(weights.reshape(-1, shape[-1]).T)
    for epoch in bar:
        order = rng.permutation(len(scaled)) if rng is not None else np.arange(len(scaled))
        schedule_now = (sigma, gamma, sigma_final, gamma_final, eta)
        if lattice.ndim == 2:
            sigma, gamma = kernels.online_epoch(
                weights_t, lattice.shape[1], scaled, order, *schedule_now
            )
        else:
            sigma, gamma = kernels.online_epoch_nd(
                weights_t, np.array(lattice.shape), scaled, order, *schedule_now
            )
        after_epoch(epoch + 1, weights_t.T.reshape(shape).copy(), sigma, gamma)


def training_curve(
    som: SOM, X: ArrayLike, epochs: int, mode: str = "online", every: int = 1, **fit_options
) -> dict[str, NDArray[np.float64]]:
    """Train ``som`` on X and trace its errors: epoch, training seconds, QE and TE.

    Errors are evaluated on X after every ``every`` epochs and the last one;
    the time spent evaluating them is not counted as training time.
    """
    rows: list[tuple[float, float, float, float]] = []
    clock = {"eval": 0.0}
    start = time.perf_counter()

    def trace(epoch: int, trained: SOM) -> None:
        if epoch % every and epoch != epochs:
            return
        t0 = time.perf_counter()
        elapsed = t0 - start - clock["eval"]
        rows.append((epoch, elapsed, trained.quantization_error(X), trained.topographic_error(X)))
        clock["eval"] += time.perf_counter() - t0

    som.fit(X, mode=mode, epochs=epochs, on_epoch=trace, **fit_options)
    table = np.array(rows)
    return {"epoch": table[:, 0], "seconds": table[:, 1], "qe": table[:, 2], "te": table[:, 3]}


def snapshots(
    som: SOM, X: ArrayLike, at: Sequence[int], **fit_options
) -> dict[int, NDArray[np.float64]]:
    """The codebook (physical units, ``(*shape, d)``) of ``som`` fitted on X, at each epoch
    of ``at``: 0 is where training starts (:meth:`pdmap.SOM.initial_codebook`), e the
    weights after e epochs of a fit of ``max(at)`` epochs. ``fit_options`` go to ``fit``."""
    wanted = sorted(checks.distinct(at, "epoch", lambda e: checks.integer("epoch", e, 0)))
    taken = {0: som.initial_codebook(X)} if wanted[0] == 0 else {}

    def keep(epoch: int, trained: SOM) -> None:
        if epoch in wanted:
            taken[epoch] = trained.codebook.copy()

    if wanted[-1] > 0:
        som.fit(X, epochs=wanted[-1], on_epoch=keep, **fit_options)
    return taken
