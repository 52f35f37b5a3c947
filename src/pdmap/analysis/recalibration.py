"""When the robot changes after training: two ways to adapt a map, and the reference.

The paper's discussion says the map "can be re-trained when necessary ... by
reinitializing the parameters in Equation 8 or by using dynamic SOMs
(Rougier and Boniface, 2011)". Both are here:

* restarting equation 8 is :meth:`pdmap.SOM.partial_fit` with ``sigma`` and
  ``gamma`` (the plasticity to restart from);
* :func:`dynamic_som_update`: the dynamic SOM, whose plasticity follows the
  error of each sample instead of a decaying schedule;
* :func:`recalibrate`: either, or a new map from scratch, on a copy.

The changes themselves are :mod:`pdmap.analysis.changes`, and what tells that
recalibrating is necessary is :mod:`pdmap.analysis.drift`; both are importable
from here too.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from pdmap import checks
from pdmap.analysis.changes import CHANGES, changed_segment
from pdmap.analysis.drift import DriftDetector
from pdmap.som import SOM

__all__ = [
    "CHANGES",
    "METHODS",
    "OPTIONS",
    "DriftDetector",
    "changed_segment",
    "dynamic_som_update",
    "recalibrate",
]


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

    For each sample x (in the map's scaled units) with winner i:

        w^j ← w^j + ε ‖x − w^j‖ h^{ij} (x − w^j),
        h^{ij} = exp(−‖r^i − r^j‖² / (ζ² ‖x − w^i‖²)),

    with lattice positions r in the unit square (the unit cube on a 3-D lattice), ε = ``learning_rate`` and
    ζ = ``elasticity`` (Rougier and Boniface's η; pdmap keeps η for equation 8)
    (defaults: the paper's ε = 0.1, ζ = 1). Both are
    constant: plasticity comes from the error itself. The factor
    ε ‖x − w^j‖ h^{ij} is capped at 1, so that no update overshoots the sample
    (Rougier and Boniface's data lie in the unit square; pdmap's scaled
    vectors can be farther apart than 1/ε). The width ζ ‖x − w^i‖ is capped
    at ``max_reach`` (lattice units, the side is 1): without the cap a single
    sample far from the map (a large change, an outlier of the vision step)
    gives h ≈ 1 on every node and pulls the whole map onto itself.
    A sample the map already represents (‖x − w^i‖ → 0) changes nothing; a sample far from it (the robot changed) moves the winner and a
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
        fresh = som.clone().set_params(seed=seed)  # named as the map was (its memory too)
        return fresh.fit(
            X_new, epochs=int(options.get("epochs", 100)), feature_names=som.feature_names
        )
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
