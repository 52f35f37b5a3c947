"""The read-out's memory: a map that answers for the steady state its pressures hold.

A babbling sample is taken on a ramp: its shape lags its pressures by the
robot's hysteresis (the shape rising with p lies below the one falling) and
its creep (the part of a step that settles over seconds). A map of such
samples holds, near each node, the branch the babbling happened to pass
there, and a target shape read out between an up- and a down-ramp inherits
that branch's offset. A regression fitted over the whole workspace averages
the offsets away; a local read-out keeps them, which is why a tuned global
polynomial used to beat the map on held-out steady states.

The memory removes the offset at its source. Each sample's pressures p are
replaced by the effective pressures u = creep(PI[p]) of a Prandtl-Ishlinskii
model with creep (:mod:`pdmap.prandtl_ishlinskii`), fitted to the babbling run
by run, in time order; the read-out's codebook (:mod:`pdmap.som.smoothing`) is
fitted to the samples' u instead of p:

    W̃ = argmin Σ_j h_j ‖w̃_j − (w_j + d_j)‖² + λ E(W̃) + ε ‖W̃ − W‖²,
    d_j = mean over the samples i node j won of (u_i − p_i)   (input columns; 0 elsewhere)

At rest u = p (the weights of the plays sum to one and the creep has
settled), so ``complete`` answers [NaN, shape] with the pressures that hold the
shape once the robot has settled, and [p, NaN] with the shape p settles to.
The map is trained on the samples as recorded: its weights, U-matrix, hit map
and the paper's nearest node do not change. The model is kept only where
held-out runs (or halves of one run) show hysteresis or creep
(:func:`pdmap.prandtl_ishlinskii.fit`); a robot without either loses nothing.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import prandtl_ishlinskii
from pdmap.acquisition.schema import Schema
from pdmap.kept import Kept
from pdmap.som.smoothing import node_counts

#: The sample interval the creep's time constant is counted in when ``fit`` is not told
#: one [s]: the paper's babbling at 4 Hz.
DEFAULT_SAMPLE_INTERVAL_S = 0.25


def input_columns(feature_names: list[str] | None) -> tuple[int, ...]:
    """The columns the memory compensates: the pressures of the schema the names belong to
    (none when the columns are not named, or the schema has no pressures)."""
    if feature_names is None:
        return ()
    schema = Schema.from_names(feature_names)
    return tuple(int(c) for c in schema.index(schema.pressures))


def fit(
    data: NDArray,
    inputs: tuple[int, ...],
    series: ArrayLike | None = None,
    sample_interval_s: float = DEFAULT_SAMPLE_INTERVAL_S,
) -> tuple[prandtl_ishlinskii.PressureCompensation, NDArray[np.float64] | None]:
    """The compensation of the ``inputs`` columns of ``data`` ``(n, d)`` (rows in time
    order, one run per ``series`` id, each from the vented robot) and the offsets u − p
    ``(n, d)`` it gives every row (zero outside ``inputs``), or None for the identity
    (always for fewer rows than :data:`pdmap.prandtl_ishlinskii.MIN_ROWS`: too few to tell
    hysteresis from noise).

    The last few fits are kept (:data:`_FITTED`), keyed by the bytes of everything
    they depend on: maps of several lattices trained on the same babbling (notebooks 05
    and 08) fit their memory once.
    """
    data = np.asarray(data, dtype=float)
    series_bytes = () if series is None else (np.asarray(series),)
    compensation, offsets = _FITTED.get(
        (tuple(inputs), float(sample_interval_s), series is None),
        (data, *series_bytes),
        lambda: _fit(data, inputs, series, sample_interval_s),
    )
    return compensation, None if offsets is None else offsets.copy()


#: The fits :func:`fit` keeps (each a small set of weights and one array of offsets).
_FITTED = Kept(4)


def _fit(
    data: NDArray, inputs: tuple[int, ...], series: ArrayLike | None, sample_interval_s: float
) -> tuple[prandtl_ishlinskii.PressureCompensation, NDArray[np.float64] | None]:
    others = [c for c in range(data.shape[1]) if c not in inputs]
    if len(data) < prandtl_ishlinskii.MIN_ROWS:
        identity = prandtl_ishlinskii.PrandtlIshlinskii((0.0,), (1.0,))
        return prandtl_ishlinskii.PressureCompensation((identity,) * len(inputs)), None
    compensation = prandtl_ishlinskii.fit(
        data[:, inputs], data[:, others], series, dt_s=sample_interval_s
    )
    if compensation.is_identity:
        return compensation, None
    offsets = np.zeros_like(data)
    offsets[:, inputs] = compensation.effective_runs(data[:, inputs], series) - data[:, inputs]
    return compensation, offsets


def node_offsets(
    winners: NDArray, offsets: NDArray, n_nodes: int, before: tuple[NDArray, NDArray] | None = None
) -> NDArray[np.float64]:
    """d_j ``(n_nodes, d)``: the mean offset of the samples each node won, merged with
    ``before`` (hits and means of earlier samples); zero for a node that won none."""
    hits, sums = node_counts(winners, offsets, n_nodes)
    if before is not None:
        hits, sums = hits + before[0], sums + before[0][:, None] * before[1]
    return np.divide(sums, hits[:, None], out=np.zeros_like(sums), where=hits[:, None] > 0)


def compensation_to_json(
    compensation: prandtl_ishlinskii.PressureCompensation | None,
) -> dict | None:
    """A compensation as the JSON metadata of a map file (:mod:`pdmap.som.files`)."""
    if compensation is None:
        return None
    return {
        "thresholds_kpa": [list(m.thresholds) for m in compensation.models],
        "weights": [list(m.weights) for m in compensation.models],
        "creep_fraction": compensation.creep.fraction,
        "creep_time_constant_s": compensation.creep.time_constant_s,
        "dt_s": compensation.dt_s,
    }


def compensation_from_json(saved: dict | None) -> prandtl_ishlinskii.PressureCompensation | None:
    """The compensation :func:`compensation_to_json` wrote (checked as it is rebuilt)."""
    if saved is None:
        return None
    models = tuple(
        prandtl_ishlinskii.PrandtlIshlinskii(tuple(r), tuple(w))
        for r, w in zip(saved["thresholds_kpa"], saved["weights"], strict=True)
    )
    creep = prandtl_ishlinskii.Creep(saved["creep_fraction"], saved["creep_time_constant_s"])
    return prandtl_ishlinskii.PressureCompensation(models, creep, saved["dt_s"])


def check_state(
    compensation: object, offsets: object, shape: tuple[int, int]
) -> NDArray[np.float64] | None:
    """A map state's memory, checked: the node offsets ``shape`` (finite) and the
    compensation they came from go together (both or neither)."""
    if compensation is not None and not isinstance(
        compensation, prandtl_ishlinskii.PressureCompensation
    ):
        raise ValueError(f"compensation_ must be a PressureCompensation, got {compensation!r}")
    if offsets is None:
        return None
    offsets = np.asarray(offsets, dtype=float)
    if offsets.shape != shape or not np.isfinite(offsets).all():
        raise ValueError(f"readout_offsets_ must be finite, of shape {shape}, got {offsets.shape}")
    if compensation is None:
        raise ValueError("readout_offsets_ without the compensation_ they came from")
    return offsets
