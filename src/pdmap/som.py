"""The self-organizing map of section 2.2 of the paper (equations 5-8).

A ``rows x cols`` lattice of nodes; node j sits at lattice position
r^j = (row, column) and carries a weight vector w^j of the data's dimension.
Training data are in physical units; the map scales each column to [0, 1]
with the training data's range (saved with the map) and works in those units.

Online training is the paper's algorithm exactly (see
:func:`pdmap.som_kernels.online_epoch`); batch training is Kohonen's batch
map with the same Gaussian and the same schedule for σ. ``complete`` is
partial-vector prediction: the paper's nearest node (``method="bmu"``) or,
by default, a local linear model over the nearest nodes
(:mod:`pdmap.local_linear`); rows outside what the map learned are flagged.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from tqdm.auto import tqdm

from pdmap import checks, local_linear, som_io, som_kernels
from pdmap.errors import OutsideMapWarning
from pdmap.schema import Schema

#: Training residuals kept with the map to tell when a query lies outside it.
SUPPORT_ROWS = 10_000
COMPLETION_METHODS = ("local", "bmu")
ON_OUTSIDE = ("warn", "nan", "raise", "ignore")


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


def _gain(name: str, value: object) -> float:
    """A learning gain of equation 7: in (0, 1], or the update would overshoot the sample."""
    gain = checks.positive(name, value)
    if gain > 1:
        raise ValueError(f"{name} must be at most 1 (equation 7 would overshoot), got {value}")
    return gain


def _check_eta(eta: object) -> None:
    """η of equation 8: None (chosen per fit) or at least 1, or the schedule would overshoot."""
    if eta is not None and not (checks.positive("eta", eta) >= 1):
        raise ValueError(f"eta must be at least 1 (equation 8 would overshoot), got {eta}")


class SOM:
    """A self-organizing map (Kohonen), trained as in Navarro-Alarcon et al. (2019).

    Parameters, named after the paper:

    sigma
        σ_0, the initial neighbourhood width in lattice units (eq. 6).
        Default 1 node when the map starts ordered (``init="pca"`` or an
        array), half the longer side of the lattice for ``init="random"``.
        The paper does not give its value. A PCA start is already ordered,
        so the coarse phase with a wide σ is not needed (Kohonen 2013,
        *Essentials of the self-organizing map*, section 6); a wide σ held for
        most of training pulls the map in from the border of the data, and the
        border is where a robot's largest deformations are.
    sigma_final
        σ̃, the width it approaches (eq. 8); default 1/3 node, so that at the
        end a sample moves its neighbours by exp(-1/(2σ̃²)) ≈ 1 % of the winner:
        the last updates place every node on the data near it.
    gamma, gamma_final
        γ_0 and γ̃, the initial and approached learning gains (eq. 7-8);
        defaults 0.3 and 0.01 (a PCA start is ordered: a gain of 0.5 only shakes it; 0.3 kept held-out errors lower on every unseen robot of notebook 05).
    eta
        η, the time constant of eq. 8 **in updates** (online: one update per
        sample presented; batch: one per epoch). Default ``None``: chosen at
        each ``fit`` so that σ and γ have covered 99 % of the way from their
        start to σ̃, γ̃ by the last update (:func:`time_constant_for`).
    init
        ``"pca"`` (default): the lattice spans the data's extent along its
        first two principal components; ``"random"``: weights are
        training samples drawn with ``seed``; or an array ``(rows, cols, d)``
        of initial weights in physical units (e.g. a map of a similar robot).
    seed
        Seeds the sample order of every epoch and the random initialisation.

    Attributes (set by ``fit``): ``weights_`` (rows, cols, d) in scaled units,
    ``offset_`` and ``scale_`` (physical = offset + scale · scaled),
    ``sigma_``/``gamma_`` (current values of eq. 8), ``n_updates_``,
    ``support_`` (scaled residuals of training samples to their winners, used
    by :meth:`outside`) and ``feature_names``.
    """

    def __init__(
        self,
        rows: int,
        cols: int,
        seed: int = 0,
        *,
        sigma: float | None = None,
        sigma_final: float = 1.0 / 3.0,
        gamma: float = 0.3,
        gamma_final: float = 0.01,
        eta: float | None = None,
        init: str | ArrayLike = "pca",
    ) -> None:
        checks.integer("rows", rows, least=None)
        checks.integer("cols", cols, least=None)
        if rows < 1 or cols < 1 or rows * cols < 2:
            raise ValueError(f"a map needs at least 2 nodes, got {rows} x {cols}")
        checks.integer("seed", seed, 0)
        if isinstance(init, str) and init not in ("pca", "random"):
            raise ValueError(f"init must be 'pca', 'random' or an array, got {init!r}")
        if not isinstance(init, str):
            init = np.array(init, dtype=float)
            if init.ndim != 3 or init.shape[:2] != (int(rows), int(cols)):
                raise ValueError(f"initial weights must be ({rows}, {cols}, d), got {init.shape}")
        self.rows, self.cols, self.seed = int(rows), int(cols), int(seed)
        if sigma is None:
            sigma = max(rows, cols) / 2.0 if isinstance(init, str) and init == "random" else 1.0
        self.sigma = checks.positive("sigma", sigma)
        self.sigma_final = checks.positive("sigma_final", sigma_final)
        self.gamma, self.gamma_final = _gain("gamma", gamma), _gain("gamma_final", gamma_final)
        _check_eta(eta)
        self.eta, self.init = eta, init
        self._rng = np.random.default_rng(self.seed)
        self.weights_: NDArray | None = None  # (rows, cols, d), scaled units
        self.offset_: NDArray | None = None  # physical = offset + scale * scaled
        self.scale_: NDArray | None = None
        self.sigma_, self.gamma_ = self.sigma, self.gamma  # current values of eq. 8
        self.n_updates_ = 0
        self.support_: NDArray | None = None
        self.feature_names: list[str] | None = None

    # -- training ---------------------------------------------------------------------
    def fit(
        self,
        X: ArrayLike,
        mode: str = "online",
        epochs: int = 100,
        *,
        shuffle: bool = True,
        progress: bool = False,
        feature_names: list[str] | None = None,
        on_epoch: Callable[[int, SOM], None] | None = None,
    ) -> SOM:
        """Initialise on X (physical units, one sample per row) and train; returns the map.

        ``mode="online"`` is the paper's sequential rule, ``"batch"`` Kohonen's
        batch map. ``shuffle`` presents each epoch's samples in a seeded random
        order (online only; ``False`` keeps the data order). ``on_epoch(e, som)``
        is called after each epoch (e = 1, 2, ...), e.g. to trace errors.
        """
        data = self._validate_training(X, first=True)
        self._check_training_options(mode, epochs)
        if feature_names is not None and len(feature_names) != data.shape[1]:
            raise ValueError(f"{len(feature_names)} feature names for {data.shape[1]} columns")
        if feature_names is not None:  # the units checks of these columns (pdmap.schema)
            Schema.from_names(feature_names).check(data, "training data")
        lo, hi = data.min(axis=0), data.max(axis=0)
        offset, scale = lo, np.where(hi > lo, hi - lo, 1.0)
        scaled = np.ascontiguousarray((data - offset) / scale)
        weights = self._initial_weights(scaled, offset, scale)
        # nothing above changed the map: a fit that fails on its input leaves a trained map as it was
        self.offset_, self.scale_, self.weights_ = offset, scale, weights
        self.feature_names = list(feature_names) if feature_names is not None else None
        self.sigma_, self.gamma_, self.n_updates_ = self.sigma, self.gamma, 0
        self._train(scaled, mode, epochs, shuffle, progress, self.eta, on_epoch)
        self.support_ = self._residuals(scaled)
        return self

    def partial_fit(
        self,
        X: ArrayLike,
        mode: str = "online",
        epochs: int = 10,
        *,
        sigma: float | None = None,
        gamma: float | None = None,
        eta: float | None = None,
        shuffle: bool = True,
        progress: bool = False,
        on_epoch: Callable[[int, SOM], None] | None = None,
    ) -> SOM:
        """Continue training from the current weights and schedule (recalibration).

        By default σ and γ carry on from where the last training left them;
        pass ``sigma``/``gamma`` to restart equation 8 from new values (the
        paper's "reinitializing the parameters in Equation 8"). The column
        scaling stays that of the first ``fit``.
        """
        self._require_fitted()
        scaled = self._to_scaled(self._validate_training(X, first=False))
        self._check_training_options(mode, epochs)
        _check_eta(eta)
        self.sigma_ = self.sigma_ if sigma is None else checks.positive("sigma", sigma)
        self.gamma_ = self.gamma_ if gamma is None else _gain("gamma", gamma)
        self._train(
            scaled, mode, epochs, shuffle, progress, eta if eta is not None else self.eta, on_epoch
        )
        fresh = self._residuals(scaled)
        old = self.support_ if self.support_ is not None else fresh[:0]
        self.support_ = self._subsample(np.vstack([fresh, old]))
        return self

    @staticmethod
    def _check_training_options(mode: str, epochs: int) -> None:
        if mode not in ("online", "batch"):
            raise ValueError(f"mode must be 'online' or 'batch', got {mode!r}")
        checks.integer("epochs", epochs, 1)

    def _residuals(self, scaled: NDArray) -> NDArray:
        """Scaled residuals x - w^i of training samples to their winners (the map's support)."""
        flat = self._flat()
        winners = som_kernels.nearest_nodes(flat, scaled)[1]
        return self._subsample(scaled - flat[winners])

    def _subsample(self, residuals: NDArray) -> NDArray:
        if len(residuals) <= SUPPORT_ROWS:
            return residuals
        keep = np.random.default_rng(self.seed).choice(len(residuals), SUPPORT_ROWS, replace=False)
        return residuals[np.sort(keep)]

    def _train(
        self,
        scaled: NDArray,
        mode: str,
        epochs: int,
        shuffle: bool,
        progress: bool,
        eta: float | None,
        on_epoch: Callable[[int, SOM], None] | None = None,
    ) -> SOM:
        if int(epochs) < 1:
            raise ValueError(f"epochs must be at least 1, got {epochs}")
        epochs = int(epochs)
        bar = tqdm(range(epochs), desc=f"SOM {mode}", disable=not progress, leave=False)
        if mode == "online":
            n_steps = epochs * len(scaled)
            eta = eta if eta is not None else time_constant_for(n_steps)
            dim = self.weights_.shape[-1]
            weights_t = np.ascontiguousarray(self.weights_.reshape(-1, dim).T)
            for epoch in bar:
                order = self._rng.permutation(len(scaled)) if shuffle else np.arange(len(scaled))
                self.sigma_, self.gamma_ = som_kernels.online_epoch(
                    weights_t,
                    self.cols,
                    scaled,
                    order,
                    self.sigma_,
                    self.gamma_,
                    self.sigma_final,
                    self.gamma_final,
                    eta,
                )
                self.n_updates_ += len(scaled)
                if on_epoch is not None:
                    self.weights_ = weights_t.T.reshape(self.rows, self.cols, dim).copy()
                    on_epoch(epoch + 1, self)
            self.weights_ = weights_t.T.reshape(self.rows, self.cols, dim).copy()
        elif mode == "batch":
            eta = eta if eta is not None else time_constant_for(epochs)
            for epoch in bar:
                self.weights_ = som_kernels.batch_epoch(self.weights_, scaled, self.sigma_)
                self.sigma_ -= (self.sigma_ - self.sigma_final) / eta
                self.n_updates_ += 1
                if on_epoch is not None:
                    on_epoch(epoch + 1, self)
        else:
            raise ValueError(f"mode must be 'online' or 'batch', got {mode!r}")
        return self

    def _initial_weights(
        self, scaled: NDArray, offset: NDArray | None = None, scale: NDArray | None = None
    ) -> NDArray:
        """Initial weights in scaled units (``offset``/``scale``: the column scaling, default the map's)."""
        offset = self.offset_ if offset is None else offset
        scale = self.scale_ if scale is None else scale
        n, dim = scaled.shape
        if not isinstance(self.init, str):
            if self.init.shape[-1] != dim:
                raise ValueError(f"initial weights have {self.init.shape[-1]} columns, data {dim}")
            return (self.init - offset) / scale
        if self.init == "random":
            picks = self._rng.choice(
                n, size=self.rows * self.cols, replace=n < self.rows * self.cols
            )
            return scaled[picks].reshape(self.rows, self.cols, dim).copy()
        mean = scaled.mean(axis=0)
        values, vectors = np.linalg.eigh(np.cov(scaled, rowvar=False))
        order = np.argsort(values)[::-1]
        values, vectors = np.clip(values[order], 0, None), vectors[:, order]
        # a sign convention, so that the same data always give the same map
        vectors *= np.where(vectors[np.abs(vectors).argmax(axis=0), range(dim)] < 0, -1.0, 1.0)
        long_axis, short_axis = (0, 1) if self.rows >= self.cols else (1, 0)
        # the plane spans the data's extent along its two main directions (not ±2 sd, which
        # overshoots and leaves nodes that never win a sample outside the data for good)
        projections = (
            (scaled - mean) @ vectors[:, :2] if dim > 1 else (scaled - mean) @ vectors[:, :1]
        )
        lo, hi = projections.min(axis=0), projections.max(axis=0)
        sides = [self.rows, self.cols]
        plane = np.broadcast_to(mean, (self.rows, self.cols, dim)).copy()
        for pc, axis in ((0, long_axis), (1, short_axis)):
            if pc >= projections.shape[1]:
                continue
            along = np.linspace(lo[pc], hi[pc], sides[axis])
            shape = [1, 1, 1]
            shape[axis] = sides[axis]
            plane = plane + along.reshape(shape) * vectors[:, pc].reshape(1, 1, dim)
        return plane

    # -- using the map --------------------------------------------------------------------
    @property
    def codebook(self) -> NDArray[np.float64]:
        """The weights in physical units, ``(rows, cols, d)``."""
        self._require_fitted()
        return self.offset_ + self.scale_ * self.weights_

    def lattice_position(self, node: ArrayLike) -> NDArray[np.int64]:
        """(row, column) of flat node indices."""
        return np.stack(np.unravel_index(np.asarray(node), (self.rows, self.cols)), axis=-1)

    def bmu(self, X: ArrayLike) -> NDArray[np.int64]:
        """Flat index of each row's best-matching unit (equation 5); NaN-free rows only."""
        data = self._to_scaled(self._validate_rows(X, allow_nan=False))
        return som_kernels.nearest_nodes(self._flat(), data)[1]

    def complete(
        self,
        X: ArrayLike,
        method: str = "local",
        *,
        neighbours: int = local_linear.DEFAULT_NEIGHBOURS,
        ridge: float = local_linear.DEFAULT_RIDGE,
        on_outside: str = "warn",
    ) -> NDArray[np.float64]:
        """Fill in the NaN entries of each row from the map (partial-vector prediction).

        Presenting [NaN, NaN, λ, κ] predicts the pressures that hold a target
        deformation; [p1, p23, NaN, NaN] the deformation of given pressures;
        any other pattern (say p1 and λ known) works too, row by row. Rows
        without NaN come back unchanged.

        ``method="local"`` (default): a ridge-regularised local linear model
        over the ``neighbours`` nodes nearest on the known columns
        (:func:`pdmap.local_linear.local_linear`): it interpolates between
        nodes instead of snapping to one. ``method="bmu"``: the paper's
        nearest node, the unknown columns read off the best-matching unit
        found on the known columns.

        Rows whose known part lies outside what the map learned
        (:meth:`outside`) are handled by ``on_outside``: ``"warn"`` (default)
        predicts and warns with :class:`OutsideMapWarning` naming the rows,
        ``"nan"`` leaves their unknown entries NaN, ``"raise"`` raises
        ``ValueError``, ``"ignore"`` predicts silently.
        """
        if method not in COMPLETION_METHODS:
            raise ValueError(
                f"unknown completion method {method!r}; available: {COMPLETION_METHODS}"
            )
        if on_outside not in ON_OUTSIDE:
            raise ValueError(f"on_outside must be one of {ON_OUTSIDE}, got {on_outside!r}")
        checks.integer("neighbours", neighbours, 1)
        checks.positive("ridge", ridge)
        data = self._validate_partial(X)
        scaled = (data - self.offset_) / self.scale_
        flat = self._flat()
        if method == "bmu":
            filled = local_linear.nearest_node(flat, scaled)
        else:
            filled = local_linear.local_linear(flat, scaled, neighbours, ridge)
        out = self.offset_ + self.scale_ * filled
        out[~np.isnan(data)] = data[~np.isnan(data)]  # known entries exactly as given
        outside = self.outside(data)
        if outside.any() and on_outside != "ignore":
            rows = np.flatnonzero(outside)
            listed = ", ".join(map(str, rows[:10])) + (", ..." if len(rows) > 10 else "")
            message = (
                f"{len(rows)} of {len(data)} rows lie outside what the map learned "
                f"(farther from it on their known columns than any training sample): rows {listed}"
            )
            if on_outside == "raise":
                raise ValueError(message)
            if on_outside == "nan":
                out[np.ix_(rows, np.arange(out.shape[1]))] = np.where(
                    np.isnan(data[rows]), np.nan, data[rows]
                )
            else:
                warnings.warn(message, OutsideMapWarning, stacklevel=2)
        return out

    def jacobian(
        self,
        X: ArrayLike,
        neighbours: int = local_linear.DEFAULT_NEIGHBOURS,
        ridge: float = local_linear.DEFAULT_RIDGE,
    ) -> NDArray[np.float64]:
        """The map's local Jacobian ∂x_U/∂x_K at each row, in physical units, ``(n, |U|, |K|)``.

        Every row must have the same pattern of NaN (the unknown columns U);
        the derivative is the slope of the local linear model that
        :meth:`complete` evaluates (:func:`pdmap.local_linear.local_affine`):
        with [p1, p23, NaN, NaN] rows, ∂(λ, κ)/∂(p1, p23), the "local
        Jacobian-like transformation" a controller needs.
        """
        data = self._validate_partial(X)
        missing = np.isnan(data)
        if not missing.any() or np.any(missing != missing[0]):
            raise ValueError("every row needs the same unknown (NaN) columns, at least one")
        known = ~missing[0]
        scaled = (data[:, known] - self.offset_[known]) / self.scale_[known]
        _, slope = local_linear.local_affine(self._flat(), scaled, known, neighbours, ridge)
        return slope * self.scale_[~known][None, :, None] / self.scale_[known][None, None, :]

    def outside(self, X: ArrayLike) -> NDArray[np.bool_]:
        """Whether each row's known part lies outside what the map learned, ``(n,)``.

        A row is outside when its distance to the nearest node on its known
        columns K, min_j ‖x_K - w^j_K‖ (scaled units), exceeds the largest
        ‖(x^k - w^{i(k)})_K‖ of the training samples x^k and their winners,
        a bound on how far any training sample lies from the map on K: no
        training sample is ever outside. Maps saved by an older pdmap carry
        no training support and flag nothing.
        """
        data = self._validate_partial(X)
        flags = np.zeros(len(data), dtype=bool)
        if self.support_ is None or not len(self.support_):
            return flags
        scaled = (data - self.offset_) / self.scale_
        flat = self._flat()
        for missing, index in local_linear.patterns_of(scaled):
            if not missing.any():  # nothing to predict: a complete row is never flagged
                continue
            known = ~missing
            reach = np.linalg.norm(self.support_[:, known], axis=1).max()
            gap = som_kernels.nearest_nodes(
                np.ascontiguousarray(flat[:, known]),
                np.ascontiguousarray(scaled[np.ix_(index, known)]),
            )[0]
            flags[index] = gap > reach * (1.0 + 1e-9) + 1e-12
        return flags

    def umatrix(self, neighbourhood: int = 4, normalise: bool = False) -> NDArray[np.float64]:
        """U-matrix (Ultsch & Siemon 1990), ``(rows, cols)``: each node's mean weight distance,
        in scaled units, to its lattice neighbours.

        ``neighbourhood=4``: the edge neighbours (up, down, left, right), pdmap's
        default and the one its figures use. ``neighbourhood=8`` adds the four
        diagonal ones, as MiniSom's ``distance_map`` and somoclu do; with
        ``normalise=True`` the result is divided by its maximum, as MiniSom's is
        (MiniSom sums the distances where pdmap averages them; after the
        normalisation the two differ only on the border, where a node has
        fewer neighbours).
        """
        if neighbourhood not in (4, 8):
            raise ValueError(f"neighbourhood must be 4 or 8, got {neighbourhood!r}")
        w = self._require_fitted()
        total = np.zeros((self.rows, self.cols))
        count = np.zeros((self.rows, self.cols))
        steps = [(1, 0), (0, 1)] + ([(1, 1), (1, -1)] if neighbourhood == 8 else [])
        for dr, dc in steps:
            # pairs (r, c) and (r + dr, c + dc) that both lie on the lattice
            here = np.s_[: self.rows - dr, max(0, -dc) : self.cols - max(0, dc)]
            there = np.s_[dr:, max(0, dc) : self.cols - max(0, -dc) or None]
            dist = np.linalg.norm(w[here] - w[there], axis=-1)
            total[here] += dist
            total[there] += dist
            count[here] += 1
            count[there] += 1
        u = total / np.maximum(count, 1)
        if normalise:
            top = u.max()
            u = u / top if top > 0 else u
        return u

    def component_planes(self) -> NDArray[np.float64]:
        """One lattice image per input column, physical units, ``(d, rows, cols)``."""
        return np.moveaxis(self.codebook, -1, 0)

    def hits(self, X: ArrayLike) -> NDArray[np.int64]:
        """How many rows of X each node wins, ``(rows, cols)``."""
        counts = np.bincount(self.bmu(X), minlength=self.rows * self.cols)
        return counts.reshape(self.rows, self.cols)

    def quantization_error(self, X: ArrayLike) -> float:
        """Mean distance from each row to its best-matching unit, in scaled units."""
        data = self._to_scaled(self._validate_rows(X, allow_nan=False))
        return float(som_kernels.nearest_nodes(self._flat(), data)[0].mean())

    def topographic_error(self, X: ArrayLike) -> float:
        """Share of rows whose first and second best-matching units are not
        lattice neighbours (8-neighbourhood)."""
        data = self._to_scaled(self._validate_rows(X, allow_nan=False))
        _, nearest = som_kernels.nearest_nodes(self._flat(), data, k=2)
        first, second = self.lattice_position(nearest[:, 0]), self.lattice_position(nearest[:, 1])
        return float(np.mean(np.abs(first - second).max(axis=1) > 1))

    # -- persistence ----------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write the map to an ``.npz`` (no pickle) with its metadata as JSON inside,
        atomically (:func:`pdmap.som_io.save`)."""
        return som_io.save(self, path)

    @classmethod
    def load(cls, path: str | Path) -> SOM:
        """Read a map written by :meth:`save`; a damaged file or unknown version fails clearly
        (:func:`pdmap.som_io.load`)."""
        return som_io.load(path, cls)

    # -- helpers --------------------------------------------------------------------------
    def _require_fitted(self) -> NDArray:
        if self.weights_ is None:
            raise RuntimeError("the map is not trained yet: call fit(X) first")
        return self.weights_

    def _flat(self) -> NDArray:
        return self._require_fitted().reshape(-1, self.weights_.shape[-1])

    def _to_scaled(self, data: NDArray) -> NDArray:
        return np.ascontiguousarray((data - self.offset_) / self.scale_)

    def _validate_training(self, X: ArrayLike, first: bool) -> NDArray:
        data = self._validate_rows(X, allow_nan=False, check_width=not first)
        if len(data) < 2:
            raise ValueError(f"training needs at least 2 samples, got {len(data)}")
        return data

    def _validate_partial(self, X: ArrayLike) -> NDArray:
        data = self._validate_rows(X, allow_nan=True)
        if np.any(np.isnan(data).all(axis=1)):
            row = int(np.flatnonzero(np.isnan(data).all(axis=1))[0])
            raise ValueError(f"row {row} has no known value to match on")
        return data

    def _validate_rows(self, X: ArrayLike, allow_nan: bool, check_width: bool = True) -> NDArray:
        data = np.asarray(X, dtype=float)
        if data.ndim != 2:
            raise ValueError(f"expected a 2-D array (samples x features), got shape {data.shape}")
        if check_width:
            width = self._require_fitted().shape[-1]
            if data.shape[1] != width:
                raise ValueError(f"expected {width} columns, got {data.shape[1]}")
        bad = np.isinf(data) if allow_nan else ~np.isfinite(data)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            raise ValueError(f"row {row}, column {col}: value {data[row, col]} is not finite")
        return data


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
