"""When the robot changes after training: the changes, two ways to adapt a map, and a drift alarm.

The paper's discussion says the map "can be re-trained when necessary ... by
reinitializing the parameters in Equation 8 or by using dynamic SOMs
(Rougier and Boniface, 2011)". Both are here, with what tells that it is
necessary:

* :func:`changed_segment`: the simulated segment after a partial blockage of
  chamber 1, a stiffer elastomer, or a payload at the tip;
* restarting equation 8 is :meth:`pdmap.SOM.partial_fit` with ``sigma`` and
  ``gamma`` (the plasticity to restart from);
* :func:`dynamic_som_update`: the dynamic SOM, whose plasticity follows the
  error of each sample instead of a decaying schedule;
* :class:`DriftDetector`: an online alarm on the quantization error of
  incoming samples.
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.physics.robot import Fabrication, SimulatedSegment
from pdmap.som import SOM

#: The changes of notebook 06, by name: what happens to the robot after training.
CHANGES = {
    "chamber 1 blocked by 15 %": {"chamber1_area_factor": 0.85},
    "elastomer 20 % stiffer": {"stiffness_factor": 1.2},
    "30 g payload at the tip": {"tip_mass_g": 30.0},
}


def changed_segment(
    segment: SimulatedSegment,
    chamber1_area_factor: float = 1.0,
    stiffness_factor: float = 1.0,
    tip_mass_g: float | None = None,
) -> SimulatedSegment:
    """The same segment (same fabrication errors) after a change.

    ``chamber1_area_factor`` scales chamber 1's effective area A_1 (its
    pneumatic work p_1 A_1 l_1), ``stiffness_factor`` the elastomer's Young's
    modulus, ``tip_mass_g`` replaces the mass at the tip.
    """
    checks.positive("chamber1_area_factor", chamber1_area_factor)
    checks.positive("stiffness_factor", stiffness_factor)
    if tip_mass_g is not None and not (
        checks.number("tip_mass_g", tip_mass_g) >= 0 and np.isfinite(tip_mass_g)
    ):
        raise ValueError(f"tip_mass_g must be non-negative, got {tip_mass_g}")
    params = replace(
        segment.params,
        youngs_modulus_kpa=segment.params.youngs_modulus_kpa * stiffness_factor,
        tip_mass_g=segment.params.tip_mass_g if tip_mass_g is None else tip_mass_g,
    )
    fab = segment.fabrication
    areas = fab.areas_mm2.copy()
    areas[0] *= chamber1_area_factor
    return SimulatedSegment(
        params, Fabrication(areas, fab.offsets_mm, fab.angles_rad, fab.rest_curvature_per_mm)
    )


def dynamic_som_update(
    som: SOM,
    X: ArrayLike,
    epochs: int = 5,
    learning_rate: float = 0.1,
    elasticity: float = 1.0,
    seed: int = 0,
    max_reach: float = 0.2,
) -> SOM:
    """Adapt a trained map with the dynamic SOM rule (Rougier and Boniface, *Dynamic
    self-organising map*, Neurocomputing 74, 2011), in place; returns the map.

    For each sample x (in the map's scaled units) with winner s:

        w^j ← w^j + ε ‖x − w^j‖ h^{sj} (x − w^j),
        h^{sj} = exp(−‖r^s − r^j‖² / (η² ‖x − w^s‖²)),

    with lattice positions r in the unit square (the unit cube on a 3-D lattice), ε = ``learning_rate`` and
    η = ``elasticity`` (defaults: the paper's ε = 0.1, η = 1). Both are
    constant: plasticity comes from the error itself. The factor
    ε ‖x − w^j‖ h^{sj} is capped at 1, so that no update overshoots the sample
    (Rougier and Boniface's data lie in the unit square; pdmap's scaled
    vectors can be farther apart than 1/ε). The width η ‖x − w^s‖ is capped
    at ``max_reach`` (lattice units, the side is 1): without the cap a single
    sample far from the map (a large change, an outlier of the vision step)
    gives h ≈ 1 on every node and pulls the whole map onto itself.
    A sample the map already represents (‖x − w^s‖ → 0) changes nothing; a sample far from it (the robot changed) moves the winner and a
    wide neighbourhood. There is no schedule to restart.
    """
    scaled = som.check_new_samples(X, "dynamic_som_update")
    checks.integer("epochs", epochs, 1)
    if checks.positive("learning_rate", learning_rate) > 1:
        raise ValueError(f"learning_rate must lie in (0, 1], got {learning_rate}")
    checks.positive("elasticity", elasticity)
    checks.positive("max_reach", max_reach)
    dim = scaled.shape[1]
    w = som.weights_.reshape(-1, dim).copy()
    positions = som.lattice.unit_positions()
    rng = np.random.default_rng(seed)
    for _ in range(int(epochs)):
        for k in rng.permutation(len(scaled)):
            x = scaled[k]
            diff = x - w
            dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
            s = int(np.argmin(dist))
            if dist[s] == 0.0:
                continue
            lattice_sq = np.sum((positions - positions[s]) ** 2, axis=1)
            width = min(elasticity * dist[s], max_reach)
            h = np.exp(-lattice_sq / width**2)
            w += np.minimum(learning_rate * dist * h, 1.0)[:, None] * diff
    return som.set_weights(w.reshape(som.weights_.shape), scaled)


class DriftDetector:
    """An online alarm: the robot no longer matches the map.

    The signal is the median quantization error (distance of a sample to its
    best-matching unit, the map's scaled units) over the last ``window``
    samples. :meth:`calibrate` sets the threshold from samples of the
    unchanged robot that the map was **not** trained on (a validation run:
    training samples sit closer to the map than any new sample will), as
    ``margin`` times the largest windowed signal seen on them. :meth:`update`
    takes samples as they arrive and says, per sample, whether the alarm is on.
    """

    def __init__(self, som: SOM, window: int = 25, margin: float = 1.5) -> None:
        checks.integer("window", window, 1)
        if not (np.isfinite(checks.number("margin", margin)) and margin >= 1):
            raise ValueError(f"margin must be at least 1, got {margin}")
        self.som, self.window, self.margin = som, int(window), float(margin)
        self.threshold: float | None = None
        self._calibrated_weights: NDArray | None = None  # the map the threshold belongs to
        self._recent: deque[float] = deque(maxlen=self.window)

    def errors(self, X: ArrayLike) -> NDArray[np.float64]:
        """Quantization error of each sample, ``(n,)``."""
        data = self.som.to_scaled(X)
        nodes = self.som.weights_.reshape(-1, data.shape[1])
        return np.linalg.norm(data - nodes[self.som.bmu(X)], axis=1)

    def windowed(self, errors: ArrayLike) -> NDArray[np.float64]:
        """The signal over a sequence: median of the last ``window`` errors (fewer at the start)."""
        errors = np.asarray(errors, dtype=float)
        return np.array(
            [np.median(errors[max(0, k - self.window + 1) : k + 1]) for k in range(len(errors))]
        )

    def calibrate(self, X_unchanged: ArrayLike) -> float:
        """Set and return the threshold from a validation run of the unchanged robot."""
        X_unchanged = np.asarray(X_unchanged, dtype=float)
        if len(X_unchanged) < self.window:
            raise ValueError(
                f"calibration needs at least window = {self.window} samples, got {len(X_unchanged)}"
            )
        signal = self.windowed(self.errors(X_unchanged))[self.window - 1 :]
        self.threshold = self.margin * float(signal.max())
        self._calibrated_weights = self.som.weights_
        return self.threshold

    def reset(self) -> None:
        self._recent.clear()

    def update(self, X: ArrayLike) -> NDArray[np.bool_]:
        """Feed samples in arrival order; whether the alarm is on after each, ``(n,)``.

        The alarm needs a full window: it stays off for the first ``window - 1``
        samples after a reset.
        """
        if self.threshold is None:
            raise RuntimeError(
                "calibrate the detector on a validation run of the unchanged robot first"
            )
        if self.som.weights_ is not self._calibrated_weights:  # fit, partial_fit, set_weights
            raise RuntimeError(
                "the map was retrained since the detector was calibrated: its threshold "
                "belongs to the old map; calibrate again"
            )
        alarms = []
        for error in self.errors(np.atleast_2d(X)):
            self._recent.append(float(error))
            full = len(self._recent) == self.window
            alarms.append(full and float(np.median(self._recent)) > self.threshold)
        return np.array(alarms, dtype=bool)


#: The recalibration methods of :func:`recalibrate`.
METHODS = ("restart", "dynamic", "scratch")
#: The options each method takes.
OPTIONS = {
    "restart": ("sigma", "gamma", "epochs"),
    "dynamic": ("epochs", "learning_rate", "elasticity", "max_reach"),
    "scratch": ("epochs",),
}


def recalibrate(som: SOM, X_new: ArrayLike, method: str, seed: int = 0, **options: float) -> SOM:
    """A copy of ``som`` adapted to new samples of a changed robot; ``som`` is left as it was.

    * ``"restart"``: continue online training with equation 8 restarted at
      ``sigma`` and ``gamma`` (defaults 5 nodes and 0.3) for ``epochs``
      passes (default 50): :meth:`SOM.partial_fit`;
    * ``"dynamic"``: :func:`dynamic_som_update` with ``learning_rate``,
      ``elasticity`` and ``epochs``;
    * ``"scratch"``: a new map with the same parameters (:meth:`SOM.clone`, ``seed``
      replaced) trained on the new samples alone (the reference).

    An option the method does not take is an error naming the ones it does.
    """
    import copy

    if method not in METHODS:
        raise ValueError(f"unknown recalibration method {method!r}; available: {METHODS}")
    unknown = sorted(set(options) - set(OPTIONS[method]))
    if unknown:
        raise ValueError(
            f"recalibrate({method!r}) takes no option {unknown[0]!r}; it takes {OPTIONS[method]}"
        )
    som.check_fitted()
    if method == "scratch":
        fresh = som.clone().set_params(seed=seed)
        return fresh.fit(X_new, epochs=int(options.get("epochs", 100)))
    adapted = copy.deepcopy(som)
    if method == "restart":
        return adapted.partial_fit(
            X_new,
            sigma=float(options.get("sigma", 5.0)),
            gamma=float(options.get("gamma", 0.3)),
            epochs=int(options.get("epochs", 50)),
        )
    return dynamic_som_update(
        adapted,
        X_new,
        epochs=int(options.get("epochs", 10)),
        learning_rate=float(options.get("learning_rate", 0.1)),
        elasticity=float(options.get("elasticity", 1.0)),
        max_reach=float(options.get("max_reach", 0.2)),
        seed=seed,
    )
