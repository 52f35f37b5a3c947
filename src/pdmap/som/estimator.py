"""The self-organizing map of section 2.2 of the paper (equations 5-8).

A lattice of nodes (``rows x cols`` as in the paper, or any dimension); node j
sits at lattice position r^j (:class:`pdmap.som.grid.Lattice`) and carries a
weight vector w^j of the data's dimension.
Training data are in physical units; the map scales each column to [0, 1]
with the training data's range (saved with the map) and works in those units.

Online training is the paper's algorithm exactly (see
:func:`pdmap.som.kernels.online_epoch`); batch training is Kohonen's batch
map with the same Gaussian and the same schedule for σ. ``complete`` is
partial-vector prediction: the paper's nearest node (``method="bmu"``) or,
by default, a local linear model over the nearest nodes
(:mod:`pdmap.som.local_linear`) of the map smoothed over its lattice
(:mod:`pdmap.som.smoothing`); rows outside what the map learned are flagged.
"""

from __future__ import annotations

import copy
import inspect
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.schema import Schema
from pdmap.errors import UnitsWarning
from pdmap.kept import Kept
from pdmap.som import (
    dimension,
    files,
    kernels,
    memory,
    prediction,
    quality,
    smoothing,
    training,
)
from pdmap.som.grid import Lattice
from pdmap.som.init import INITS, initial_weights

#: Training residuals kept with the map to tell when a query lies outside it.
SUPPORT_ROWS = 10_000


#: The constructor's parameters, in order: what get_params, set_params and clone handle.
PARAMETERS = (
    "rows",
    "cols",
    "seed",
    "shape",
    "sigma",
    "sigma_final",
    "gamma",
    "gamma_final",
    "eta",
    "init",
    "smoothing",
    "memory",
    "ridge",
)
#: The parameters that shape only the read-out, fitted after training.
READOUT_PARAMETERS = ("smoothing", "memory", "ridge")
#: The parameters training depends on: all the others.
TRAINING_PARAMETERS = tuple(name for name in PARAMETERS if name not in READOUT_PARAMETERS)
#: Fitted attributes: the map's state, saved with it (pdmap.som.files) and replaced as a whole.
FITTED = (
    "weights_",
    "offset_",
    "scale_",
    "sigma_",
    "gamma_",
    "n_updates_",
    "support_",
    "feature_names",
    "rng_",
    "trained_on_",
    "hits_",
    "smoothing_",
    "compensation_",
    "readout_offsets_",
)


class SOM:
    """A self-organizing map (Kohonen), trained as in Navarro-Alarcon et al. (2019).

    Parameters, named after the paper:

    rows, cols, shape
        The lattice: ``SOM(rows, cols)`` for the paper's 2-D one, or
        ``shape=(r, c, d)`` for a lattice of any dimension (:class:`pdmap.som.grid.Lattice`).
    sigma
        σ_0, the initial neighbourhood width in lattice units (eq. 6).
        Default (None) 1 node when the map starts ordered (``init="pca"`` or
        an array), half the longest side of the lattice for ``init="random"``.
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
        defaults 0.3 and 0.01 (a PCA start is ordered: a gain of 0.5 only
        shakes it; 0.3 kept held-out errors lower on every unseen robot of
        notebook 05).
    eta
        η, the time constant of eq. 8 **in updates** (online: one update per
        sample presented; batch: one per epoch). Default ``None``: chosen at
        each ``fit`` so that σ and γ have covered 99 % of the way from their
        start to σ̃, γ̃ by the last update (:func:`time_constant_for`).
    init
        ``"pca"`` (default): the lattice spans the data's extent along its
        leading principal components, one per lattice axis; ``"random"``:
        weights are training samples drawn with ``seed``; or an array
        ``(*shape, d)`` of initial weights in physical units (e.g. a map of a
        similar robot).
    smoothing
        λ of the thin-plate smoothing over the lattice that the default
        read-out uses (:mod:`pdmap.som.smoothing`): ``"cv"`` (default) chooses
        it at each ``fit`` by cross-validation over contiguous blocks of the
        training samples (give them in time order, as recorded); a number
        fixes it; ``None`` or 0 reads the trained weights as they are (the
        read-out of pdmap 0.x). Training, the weights and everything drawn
        from them (U-matrix, hit map, the paper's nearest node) never change
        with it.
    memory
        ``"auto"`` (default): when ``fit`` knows which columns are the pressures
        (``feature_names`` of a schema) and the read-out is smoothed, the
        read-out answers for the steady state the pressures hold: each
        sample's pressures are read out as their effective pressures under a
        Prandtl-Ishlinskii model with creep fitted to the babbling in time
        order (:mod:`pdmap.som.memory`), kept only if held-out runs show
        hysteresis or creep. ``None``: the read-out takes the pressures as
        recorded.
    ridge
        α of the default read-out's local linear fit (:mod:`pdmap.som.local_linear`): a
        direction of the neighbourhood whose spread is below about √α of its radius
        carries no slope. ``"auto"`` (default): 1e-3 where no more columns are known than
        the lattice has dimensions (the inverse and forward queries), 1e-2 where more are
        (:func:`pdmap.som.prediction.resolve_ridge`); a number fixes it for every pattern.
        The smoothing's cross-validation reads the map out with it too.
    seed
        Seeds the sample order of every epoch and the random initialisation;
        it is resolved in ``fit``, so fitting twice gives the same map. (The last few
        trainings of a process are kept: a second fit of the same data with the same
        training parameters, whatever its read-out's, recalls the weights instead of
        training again.)

    As in scikit-learn, the constructor stores the parameters (and checks them,
    so a mistake shows at once; ``fit`` checks them again after
    :meth:`set_params`), :meth:`get_params`, :meth:`set_params` and
    :meth:`clone` handle them, and fitted state ends in ``_``:
    ``weights_`` ``(*shape, d)`` in scaled units, ``offset_`` and ``scale_``
    (physical = offset + scale · scaled), ``sigma_``/``gamma_`` (current
    values of eq. 8), ``n_updates_``, ``support_`` (scaled residuals of
    training samples to their winners, used by :meth:`outside`),
    ``feature_names``, ``rng_`` (the generator of the sample order, where the
    next ``partial_fit`` continues), ``trained_on_`` (a key of the data and
    options of the last ``fit``: :func:`pdmap.som.files.load_or_fit`),
    ``hits_`` (how many training samples each node won, flat) and
    ``smoothing_`` (the λ in use; 0 for none).
    Training is transactional: a ``fit`` or ``partial_fit`` that fails or is
    interrupted leaves the map as it was.
    """

    def __init__(
        self,
        rows: int | None = None,
        cols: int | None = None,
        seed: int = 0,
        *,
        shape: tuple[int, ...] | None = None,
        sigma: float | None = None,
        sigma_final: float = 1.0 / 3.0,
        gamma: float = 0.3,
        gamma_final: float = 0.01,
        eta: float | None = None,
        init: str | ArrayLike = "pca",
        smoothing: float | str | None = "cv",
        memory: str | None = "auto",
        ridge: float | str = "auto",
    ) -> None:
        self.rows, self.cols, self.seed = rows, cols, seed
        self.shape = _as_shape(shape)
        self.sigma, self.sigma_final = sigma, sigma_final
        self.gamma, self.gamma_final, self.eta = gamma, gamma_final, eta
        self.init = init if isinstance(init, str) else np.array(init, dtype=float)
        self.smoothing, self.memory, self.ridge = smoothing, memory, ridge
        self._check_parameters()
        for name in FITTED:
            setattr(self, name, None)
        self.n_updates_ = 0

    # -- parameters (scikit-learn conventions) ----------------------------------------------
    def get_params(self, deep: bool = True) -> dict[str, Any]:  # noqa: ARG002 (sklearn's signature)
        """The constructor's parameters, by name."""
        return {name: getattr(self, name) for name in PARAMETERS}

    def set_params(self, **params: Any) -> SOM:
        """Change parameters (checked at once). A fitted map keeps its weights until the next
        fit, unless its lattice changed: then it is unfitted (the weights belong to the old one)."""
        unknown = sorted(set(params) - set(PARAMETERS))
        if unknown:
            raise ValueError(f"unknown SOM parameter {unknown[0]!r}; valid: {list(PARAMETERS)}")
        previous = self.get_params()
        if "shape" in params:
            params["shape"] = _as_shape(params["shape"])
        for name, value in params.items():
            is_array = name == "init" and not isinstance(value, str)
            setattr(self, name, np.array(value, dtype=float) if is_array else value)
        try:
            self._check_parameters()
        except (TypeError, ValueError):
            for name, value in previous.items():
                setattr(self, name, value)
            raise
        if self.weights_ is not None and self.lattice.shape != self.weights_.shape[:-1]:
            for name in FITTED:  # weights of another lattice mean nothing on this one
                setattr(self, name, None)
            self.n_updates_ = 0
        return self

    def clone(self) -> SOM:
        """A new, unfitted map with the same parameters."""
        params = self.get_params()
        if not isinstance(params["init"], str):
            params["init"] = params["init"].copy()
        return type(self)(**params)

    @classmethod
    def for_data(cls, X: ArrayLike, seed: int = 0) -> SOM:
        """An unfitted map whose lattice is chosen from X (physical units, one sample per
        row; their order does not matter to the choice), with the other parameters at their
        defaults.

        The rule (:func:`pdmap.som.dimension.lattice_shape`):

        * **dimension**: the data's intrinsic dimension, clipped to 2 or 3, by local PCA in
          the scaling ``fit`` uses (each column's range to [0, 1]): over 200 patches (their
          centres drawn with ``seed``), each of the nearest fifth of the samples, the number
          of principal components whose median share of a patch's variance is at least 0.1
          (:func:`pdmap.som.dimension.intrinsic_dimension`). Patches this wide reach across
          the gaps between babbling ramps, which a few neighbours do not.
        * **size**: one node per sample, at most 3,600 (the paper's 60x60), the sides
          proportional to the data's standard deviations along its leading principal
          components, longest first.

        Chosen on the shipped planar babbling (734 x 4) and on 2,400 samples of slow ramps
        through the pressure cube (:func:`pdmap.acquisition.babbling.waypoint_babbling`,
        3 channels) of ``SimulatedSegment.with_fabrication_errors(k)``, k = 1, 2, 3
        (hysteresis-free steady states with the vision noise of the shipped replay), by
        the held-out error of the default read-out's pressures from shapes (RMS, % of the
        training range, mean over the pressures; 300 steady states at random pressures):

        * planar: median local variance shares 0.66 / 0.32 / 0.01 / 0.01, so 2-D; 29x25
          nodes, 1.33 % (mean of 5 seeds) against 1.37 % for the paper's 60x60 (and 1.35 %
          for 30x30, 3 seeds): with the smoothed local read-out, one node per sample
          predicts as well as five;
        * spatial: shares about 0.50 / 0.30 / 0.18 / 0.00 / 0.00 / 0.00, so 3-D; 15x14x11,
          15x14x12 and 14x13x13 nodes, 0.35 / 0.48 / 0.45 % (2 seeds) against 1.28 / 1.72 /
          1.89 % for a 60x60 map folded through the volume. On k = 1, cubes of side 8,
          10, 12 and 14 gave 0.58, 0.43, 0.39 and 0.27 %: more nodes predict better, and
          one per sample keeps ``fit`` on 2,400 samples within 5 s on one core
          (benchmarks/bench_for_data.py).

        X with a value that is not finite, fewer than 50 samples, or fewer than two columns
        is refused, the message naming what is wrong.
        """
        data = _rows(X, allow_nan=False)
        if len(data) < dimension.MIN_SAMPLES:
            raise ValueError(
                f"for_data needs at least {dimension.MIN_SAMPLES} samples to estimate the "
                f"data's dimension, got {len(data)}"
            )
        if data.shape[1] < 2:
            raise ValueError(
                f"for_data chooses a 2-D or 3-D lattice, which needs data of at least 2 "
                f"columns, got {data.shape[1]}; for one column use SOM(shape=(k,))"
            )
        checks.integer("seed", seed, 0)
        return cls(shape=dimension.lattice_shape(data, seed), seed=seed)

    def __repr__(self) -> str:
        extra = "".join(  # the parameters set away from their defaults (arrays left out)
            f", {k}={v!r}"
            for k, v in self.get_params().items()
            if k not in ("rows", "cols", "shape")
            and isinstance(v, str | float | int | type(None))
            and v != _DEFAULTS[k]
        )
        return f"SOM(shape={self.lattice.shape}{extra})"

    @property
    def lattice(self) -> Lattice:
        """The lattice the parameters describe."""
        if self.shape is not None:
            if self.rows is not None or self.cols is not None:
                raise ValueError("give either rows and cols, or shape, not both")
            return Lattice(self.shape)
        if self.rows is None or self.cols is None:
            raise ValueError("give the lattice as SOM(rows, cols) or SOM(shape=(...))")
        checks.integer("rows", self.rows, least=None)
        checks.integer("cols", self.cols, least=None)
        if self.rows < 1 or self.cols < 1:
            raise ValueError(f"a map needs at least 2 nodes, got {self.rows} x {self.cols}")
        return Lattice((self.rows, self.cols))

    def initial_sigma(self) -> float:
        """σ_0 that ``fit`` starts from (the default resolved, see ``sigma``)."""
        if self.sigma is not None:
            return float(self.sigma)
        random = isinstance(self.init, str) and self.init == "random"
        return max(self.lattice.shape) / 2.0 if random else 1.0

    def _check_parameters(self) -> None:
        lattice = self.lattice
        checks.integer("seed", self.seed, 0)
        if isinstance(self.init, str) and self.init not in INITS:
            raise ValueError(f"init must be 'pca', 'random' or an array, got {self.init!r}")
        if not isinstance(self.init, str) and (
            self.init.ndim != lattice.ndim + 1 or self.init.shape[:-1] != lattice.shape
        ):
            raise ValueError(
                f"initial weights must be ({', '.join(map(str, lattice.shape))}, d), "
                f"got {self.init.shape}"
            )
        if self.sigma is not None:
            checks.positive("sigma", self.sigma)
        checks.positive("sigma_final", self.sigma_final)
        if not (self.smoothing is None or self.smoothing == "cv"):
            if isinstance(self.smoothing, str | bool):
                raise ValueError(
                    f"smoothing must be 'cv', None or a number, got {self.smoothing!r}"
                )
            value = checks.number("smoothing", self.smoothing)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(
                    f"smoothing must be 'cv', None or a finite number >= 0, got {value}"
                )
        if self.memory not in ("auto", None):
            raise ValueError(f"memory must be 'auto' or None, got {self.memory!r}")
        prediction.check_ridge(self.ridge)
        training.check_gain("gamma", self.gamma)
        training.check_gain("gamma_final", self.gamma_final)
        training.check_eta(self.eta)

    # -- training -----------------------------------------------------------------------
    def fit(
        self,
        X: ArrayLike,
        mode: str = "online",
        epochs: int | None = None,
        *,
        shuffle: bool = True,
        progress: bool | None = None,
        feature_names: list[str] | None = None,
        series: ArrayLike | None = None,
        sample_interval_s: float = memory.DEFAULT_SAMPLE_INTERVAL_S,
        on_epoch: Callable[[int, SOM], None] | None = None,
    ) -> SOM:
        """Initialise on X (physical units, one sample per row) and train; returns the map.

        ``mode="online"`` is the paper's sequential rule, ``"batch"`` Kohonen's
        batch map. ``epochs`` (default :func:`default_epochs`): 100 passes, fewer for
        large data sets, so that a map of 35,000 samples trains in seconds, not a
        minute. ``shuffle`` presents each epoch's samples in a seeded random
        order (online only; ``False`` keeps the data order). ``feature_names``
        name the columns, whose units are then checked (:mod:`pdmap.acquisition.schema`);
        they also tell the ``memory`` which columns are pressures. ``series`` (one id per
        row; default one run) and ``sample_interval_s`` say how the rows were recorded:
        in time order, runs each from the vented robot, rows ``sample_interval_s`` apart.
        ``on_epoch(e, som)`` is called after each epoch (e = 1, 2, ...) with the
        map being trained, e.g. to trace errors. ``progress``: a progress bar of the
        epochs (in a notebook or on the terminal); None shows it only for a fit that
        will take seconds (:data:`PROGRESS_AFTER_NODE_UPDATES`).
        """
        self._check_parameters()
        data = _rows(X, allow_nan=False)
        if len(data) < 2:
            raise ValueError(f"training needs at least 2 samples, got {len(data)}")
        epochs = default_epochs(len(data)) if epochs is None else epochs
        _check_training_options(mode, epochs)
        if feature_names is not None and len(feature_names) != data.shape[1]:
            raise ValueError(f"{len(feature_names)} feature names for {data.shape[1]} columns")
        if feature_names is not None:  # their units checks (pdmap.acquisition.schema)
            Schema.from_names(feature_names).check(data, "training data")
        if series is not None and np.shape(series) != (len(data),):
            raise ValueError(
                f"series must hold one id per row ({len(data)}), got {np.shape(series)}"
            )
        checks.positive("sample_interval_s", sample_interval_s)
        lo, hi = data.min(axis=0), data.max(axis=0)
        with np.errstate(over="ignore"):
            too_wide = ~np.isfinite(hi - lo)
        if too_wide.any():
            c = int(np.argmax(too_wide))
            raise ValueError(
                f"column {c}: values span {lo[c]:g} .. {hi[c]:g}, wider than a float holds"
            )
        new = self.clone()
        scaled = new._start(data)
        new.feature_names = list(feature_names) if feature_names is not None else None
        new.sigma_, new.gamma_, new.n_updates_ = self.initial_sigma(), float(self.gamma), 0
        if on_epoch is None:
            new._train_kept(data, scaled, mode, int(epochs), shuffle, progress)
        else:
            new._train(scaled, mode, int(epochs), shuffle, progress, self.eta, on_epoch)
        winners = kernels.nearest_nodes(new._flat(), scaled)[1]  # once, for all three
        new.support_ = new._residuals(scaled, winners)
        new.hits_ = new._hits(scaled, winners=winners)
        read_as = new._fit_memory(data, scaled, winners, series, sample_interval_s)
        if self.smoothing == "cv":
            new.smoothing_, _ = smoothing.choose_smoothing(
                new._flat(),
                scaled,
                self.lattice.shape,
                read_as=read_as,
                # each column from all the others: 49 nodes (on a 3-D lattice the 343 of
                # the read-out chose about the same λ on the seed-1 draws at 3.7x the cost)
                ridge=prediction.resolve_ridge(self.ridge, data.shape[1] - 1, self.lattice.ndim),
            )
        else:
            new.smoothing_ = float(self.smoothing or 0.0)
        new.trained_on_ = files.training_key(
            data,
            mode=mode,
            epochs=int(epochs),
            shuffle=shuffle,
            feature_names=new.feature_names,
            series=None if series is None else np.asarray(series),
            sample_interval_s=sample_interval_s,
        )
        return self._adopt(new)

    def _fit_memory(
        self,
        data: NDArray,
        scaled: NDArray,
        winners: NDArray,
        series: ArrayLike | None,
        interval_s: float,
    ) -> NDArray | None:
        """Fit the read-out's memory (:mod:`pdmap.som.memory`) where it applies; returns the
        samples as the read-out sees them (scaled), or None when it sees them as they are."""
        inputs = memory.input_columns(self.feature_names)
        self.compensation_ = self.readout_offsets_ = None
        if self.memory is None or not self.smoothing or not inputs or len(inputs) == data.shape[1]:
            return None
        self.compensation_, offsets = memory.fit(data, inputs, series, interval_s)
        if offsets is None:
            return None
        offsets = offsets / self.scale_
        self.readout_offsets_ = memory.node_offsets(winners, offsets, self.lattice.n_nodes)
        return scaled + offsets

    def _start(self, data: NDArray) -> NDArray[np.float64]:
        """Set the column scaling, the random generator and the initial weights that
        ``fit`` starts from on ``data`` (physical units); returns ``data`` scaled."""
        lo, hi = data.min(axis=0), data.max(axis=0)
        self.offset_, self.scale_ = lo, np.where(hi > lo, hi - lo, 1.0)
        scaled = self._to_scaled(data)
        self.rng_ = np.random.default_rng(self.seed)
        self.weights_ = initial_weights(
            self.init, self.lattice, scaled, self.offset_, self.scale_, self.rng_
        )
        return scaled

    def initial_codebook(self, X: ArrayLike) -> NDArray[np.float64]:
        """The weights ``fit(X)`` starts from, in physical units ``(*shape, d)``, before
        its first update (the map itself is not changed)."""
        self._check_parameters()
        data = _rows(X, allow_nan=False)
        if len(data) < 2:
            raise ValueError(f"training needs at least 2 samples, got {len(data)}")
        start = self.clone()
        start._start(data)
        return start.offset_ + start.scale_ * start.weights_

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
        progress: bool | None = None,
        on_epoch: Callable[[int, SOM], None] | None = None,
    ) -> SOM:
        """Continue training from the current weights and schedule (recalibration).

        By default σ and γ carry on from where the last training left them;
        pass ``sigma``/``gamma`` to restart equation 8 from new values (the
        paper's "reinitializing the parameters in Equation 8"). The column
        scaling stays that of the first ``fit``; the samples' units are checked
        against the map's feature names.
        """
        scaled = self.check_new_samples(X, "partial_fit")
        if len(scaled) < 2:
            raise ValueError(f"training needs at least 2 samples, got {len(scaled)}")
        _check_training_options(mode, epochs)
        training.check_eta(eta)
        new = self._copy()
        new.sigma_ = new.sigma_ if sigma is None else checks.positive("sigma", sigma)
        new.gamma_ = new.gamma_ if gamma is None else training.check_gain("gamma", gamma)
        new._train(
            scaled,
            mode,
            int(epochs),
            shuffle,
            progress,
            eta if eta is not None else self.eta,
            on_epoch,
        )
        winners = kernels.nearest_nodes(new._flat(), scaled)[1]
        new.extend_support(new._residuals(scaled, winners))
        if new.readout_offsets_ is not None:  # the new samples: a run from the vented robot
            new.readout_offsets_ = new._merged_offsets(scaled, winners)
        new.hits_ = new._hits(scaled, new.hits_, winners)
        new.trained_on_ = None  # no longer the map of one fit
        return self._adopt(new)

    def effective(self, X: ArrayLike, series: ArrayLike | None = None) -> NDArray[np.float64]:
        """X ``(n, d)`` in physical units (rows in time order, one run per ``series`` id,
        each from the vented robot) with its pressures replaced by the effective pressures
        the read-out's memory reads them as (:mod:`pdmap.som.memory`); a copy of X where the
        map has no memory."""
        data = self._validate_rows(X, allow_nan=False).copy()
        if self.readout_offsets_ is None:
            return data
        inputs = list(memory.input_columns(self.feature_names))
        data[:, inputs] = self.compensation_.effective_runs(data[:, inputs], series)
        return data

    def _merged_offsets(self, scaled: NDArray, winners: NDArray) -> NDArray:
        """The memory's node offsets with those of new samples (scaled, one run, won by
        ``winners``) merged in."""
        offsets = self.to_scaled(self.effective(self.offset_ + self.scale_ * scaled)) - scaled
        return memory.node_offsets(
            winners, offsets, len(self.hits_), (self.hits_, self.readout_offsets_)
        )

    def set_weights(self, weights: ArrayLike, samples_scaled: ArrayLike) -> SOM:
        """Install weights adapted outside ``fit`` (a dynamic SOM), ``(*shape, d)`` in scaled
        units, and add the residuals of the samples they were adapted to to the support."""
        self.check_fitted()
        w = np.array(weights, dtype=float)
        if w.shape != self.weights_.shape or not np.all(np.isfinite(w)):
            raise ValueError(
                f"weights must be finite, of shape {self.weights_.shape}, got {w.shape}"
            )
        new = self._copy()
        new.weights_ = w
        samples = np.asarray(samples_scaled, dtype=float)
        new.extend_support(new._residuals(samples))
        new.hits_ = new._hits(samples, new.hits_)
        new.trained_on_ = None
        return self._adopt(new)

    def extend_support(self, residuals: NDArray) -> None:
        """Add scaled residuals of samples to their winners to what :meth:`outside` compares with."""
        old = self.support_ if self.support_ is not None else residuals[:0]
        self.support_ = self._subsample(np.vstack([residuals, old]))

    def _copy(self) -> SOM:
        """A fitted copy to train on, so that this map changes only when training succeeded."""
        self.check_fitted()
        new = self.clone()
        for name in FITTED:
            setattr(new, name, copy.deepcopy(getattr(self, name)))
        return new

    def _adopt(self, trained: SOM) -> SOM:
        for name in FITTED:
            setattr(self, name, getattr(trained, name))
        return self

    def _winners(self, scaled: NDArray, winners: NDArray | None) -> NDArray:
        return kernels.nearest_nodes(self._flat(), scaled)[1] if winners is None else winners

    def _residuals(self, scaled: NDArray, winners: NDArray | None = None) -> NDArray:
        """Scaled residuals x - w^i of training samples to their winners (the map's support;
        ``winners``: their nodes, if already found)."""
        return self._subsample(scaled - self._flat()[self._winners(scaled, winners)])

    def _hits(
        self, scaled: NDArray, before: NDArray | None = None, winners: NDArray | None = None
    ) -> NDArray:
        """How many of ``scaled`` each node wins, added to ``before`` (flat, float)."""
        flat = self._flat()
        counts = np.bincount(self._winners(scaled, winners), minlength=len(flat))
        return counts.astype(float) + (0.0 if before is None else before)

    def readout_weights(self) -> NDArray[np.float64]:
        """The codebook the default read-out uses, flat ``(n_nodes, d)`` in scaled units: the
        weights smoothed over the lattice with λ = ``smoothing_`` and the hit counts
        (:func:`pdmap.som.smoothing.smooth`), or the weights as trained when λ is 0."""
        flat = self._flat()
        if not self.smoothing_ or self.hits_ is None:
            return flat
        d = self.readout_offsets_
        key = (
            hash(flat.tobytes()),
            hash(self.hits_.tobytes()),
            float(self.smoothing_),
            None if d is None else hash(d.tobytes()),
        )
        if getattr(self, "_readout", (None,))[0] != key:
            target = flat if d is None else flat + d  # the memory's read-out (pdmap.som.memory)
            readout = smoothing.smooth(target, self.hits_, self.lattice.shape, self.smoothing_)
            self._readout = (key, readout)
        return self._readout[1]

    def _subsample(self, residuals: NDArray) -> NDArray:
        if len(residuals) <= SUPPORT_ROWS:
            return residuals
        keep = np.random.default_rng(self.seed).choice(len(residuals), SUPPORT_ROWS, replace=False)
        return residuals[np.sort(keep)]

    def _train(self, scaled, mode, epochs, shuffle, progress, eta, on_epoch=None) -> None:
        """Train in place (on the copy ``fit`` and ``partial_fit`` make): :func:`training.train`."""
        if progress is None:  # a bar only where the wait is long enough to wonder
            work = epochs * len(scaled) * self.lattice.n_nodes
            progress = work > PROGRESS_AFTER_NODE_UPDATES

        def after_epoch(epoch: int, weights: NDArray, sigma: float, gamma: float) -> None:
            self.weights_, self.sigma_, self.gamma_ = weights, sigma, gamma
            self.n_updates_ += len(scaled) if mode == "online" else 1
            if on_epoch is not None:
                on_epoch(epoch, self)

        training.train(
            self.weights_,
            scaled,
            mode,
            epochs,
            self.rng_ if shuffle else None,
            (self.sigma_, self.gamma_, self.sigma_final, self.gamma_final),
            eta,
            after_epoch,
            progress,
        )

    def _train_kept(self, data, scaled, mode, epochs, shuffle, progress) -> None:
        """:meth:`_train` from the start ``fit`` set, or the state it ended in the last time
        this process trained on the same ``data`` with the same :data:`TRAINING_PARAMETERS`,
        mode, epochs and shuffling (:data:`_TRAINED`): training is deterministic, so the
        weights, σ, γ, the update count and the generator's state are the same bits."""

        def train() -> tuple:
            self._train(scaled, mode, epochs, shuffle, progress, self.eta)
            state = self.rng_.bit_generator.state  # (a new dict at every read)
            return self.weights_.copy(), self.sigma_, self.gamma_, self.n_updates_, state

        given = () if isinstance(self.init, str) else (self.init,)
        setting = (
            type(self),
            mode,
            epochs,
            shuffle,
            *(repr(getattr(self, name)) for name in TRAINING_PARAMETERS if name != "init"),
            self.init if isinstance(self.init, str) else "array",
        )
        weights, self.sigma_, self.gamma_, self.n_updates_, state = _TRAINED.get(
            setting, (data, *given), train
        )
        self.weights_ = weights.copy()
        self.rng_.bit_generator.state = state  # (the setter copies the values)

    # -- using the map --------------------------------------------------------------------
    @property
    def codebook(self) -> NDArray[np.float64]:
        """The weights in physical units, ``(*shape, d)``."""
        self.check_fitted()
        return self.offset_ + self.scale_ * self.weights_

    def lattice_position(self, node: ArrayLike) -> NDArray[np.int64]:
        """Lattice positions (row, column, ...) of flat node indices, ``(..., ndim)``."""
        return self.lattice.position(node)

    def to_scaled(self, X: ArrayLike) -> NDArray[np.float64]:
        """Complete rows in physical units as the map's scaled units (checked: finite, width)."""
        return self._to_scaled(self._validate_rows(X, allow_nan=False))

    def check_new_samples(self, X: ArrayLike, source: str = "new samples") -> NDArray[np.float64]:
        """Samples to adapt the map to, as scaled units; warns (``UnitsWarning``) where their
        units look wrong: by the map's feature names (:mod:`pdmap.acquisition.schema`), and
        for any column that lies more than 10 training ranges away from what the map learned
        (κ in 1/m is a thousand)."""
        scaled = self.to_scaled(X)
        if self.feature_names is not None:
            Schema.from_names(self.feature_names).check(np.asarray(X, dtype=float), source)
        far = np.abs(scaled - 0.5).max(axis=0) > 10.0
        for column in np.flatnonzero(far):
            name = self.feature_names[column] if self.feature_names else f"column {column}"
            warnings.warn(
                f"{source}: {name} lies {np.abs(scaled[:, column] - 0.5).max():.0f} training "
                "ranges from what the map learned: other units than its training data?",
                UnitsWarning,
                stacklevel=3,
            )
        return scaled

    def bmu(self, X: ArrayLike) -> NDArray[np.int64]:
        """Flat index of each row's best-matching unit (equation 5); NaN-free rows only."""
        return kernels.nearest_nodes(self._flat(), self.to_scaled(X))[1]

    def sample_errors(self, X: ArrayLike) -> NDArray[np.float64]:
        """Distance from each row to its best-matching unit, scaled units, ``(n,)``."""
        return kernels.nearest_nodes(self._flat(), self.to_scaled(X))[0]

    def complete(
        self,
        X: ArrayLike,
        method: str = "local",
        *,
        neighbours: int | None = None,
        ridge: float | str | None = None,
        on_outside: str = "warn",
    ) -> NDArray[np.float64]:
        """Fill in the NaN entries of each row from the map (partial-vector prediction).

        Presenting [NaN, NaN, λ, κ] predicts the pressures that hold a target
        deformation; [p1, p23, NaN, NaN] the deformation of given pressures;
        any other pattern (say p1 and λ known) works too, row by row. Rows
        without NaN come back unchanged.

        ``method="local"`` (default): a ridge-regularised local linear model
        over the ``neighbours`` nodes nearest on the known columns
        (:func:`pdmap.som.local_linear.local_linear`) of the map smoothed over
        its lattice (:meth:`readout_weights`): it interpolates between nodes
        instead of snapping to one, and between the babbled ramps along the
        thin-plate interpolation of the nodes on them. ``method="bmu"``: the paper's
        nearest node, the unknown columns read off the best-matching unit
        found on the known columns (ties to the lowest index, as :meth:`bmu`).

        Rows whose known part lies outside what the map learned
        (:meth:`outside`) are handled by ``on_outside``: ``"warn"`` (default)
        predicts and warns with :class:`OutsideMapWarning` naming the rows,
        ``"nan"`` leaves their unknown entries NaN, ``"raise"`` raises
        ``ValueError``, ``"ignore"`` predicts silently. ``neighbours`` (default
        :meth:`readout_neighbours`) and ``ridge`` (default: the map's ``ridge``) are the
        local fit's.
        """
        neighbours = self.readout_neighbours() if neighbours is None else neighbours
        ridge = self.ridge if ridge is None else ridge
        prediction.check_options(method, on_outside, neighbours, ridge)
        data = self._validate_partial(X)
        flat = self.readout_weights() if method == "local" else self._flat()
        return prediction.complete(
            flat,
            self.offset_,
            self.scale_,
            self.support_,
            data,
            method,
            neighbours,
            ridge,
            on_outside,
            self.lattice.ndim,
        )

    def jacobian(
        self,
        X: ArrayLike,
        neighbours: int | None = None,
        ridge: float | str | None = None,
    ) -> NDArray[np.float64]:
        """The map's local Jacobian ∂x_U/∂x_K at each row, in physical units, ``(n, |U|, |K|)``.

        Every row must have the same pattern of NaN (the unknown columns U);
        the derivative is the slope of the local linear model that
        :meth:`complete` evaluates (:func:`pdmap.som.local_linear.local_affine`):
        with [p1, p23, NaN, NaN] rows, ∂(λ, κ)/∂(p1, p23), the "local
        Jacobian-like transformation" a controller needs. ``ridge``: as for :meth:`complete`.
        """
        neighbours = self.readout_neighbours() if neighbours is None else neighbours
        ridge = self.ridge if ridge is None else ridge
        prediction.check_options("local", "warn", neighbours, ridge)
        data = self._validate_partial(X)
        return prediction.jacobian(
            self.readout_weights(),
            self.offset_,
            self.scale_,
            data,
            neighbours,
            ridge,
            self.lattice.ndim,
        )

    def readout_neighbours(self) -> int:
        """Nodes in each local fit of the default read-out: 7 along each lattice axis
        (:func:`pdmap.som.prediction.default_neighbours`; 49 on the paper's 2-D lattice,
        343 on a 3-D one), at most a quarter of the map (:func:`pdmap.som.local_linear.local_affine`)."""
        return prediction.default_neighbours(self.lattice.ndim)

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
        return prediction.outside(self._flat(), self.offset_, self.scale_, self.support_, data)

    def umatrix(
        self, neighbourhood: str | int = "edges", normalise: bool = False
    ) -> NDArray[np.float64]:
        """U-matrix, ``shape``: each node's mean weight distance, in scaled units, to its
        lattice neighbours (:func:`pdmap.som.quality.umatrix`).

        ``neighbourhood="edges"`` (or 4): the edge neighbours, pdmap's default and the
        one its figures use; ``"all"`` (or 8) adds the diagonal ones, as MiniSom's
        ``distance_map`` and somoclu do, with ``normalise=True`` as MiniSom's is.
        """
        return quality.umatrix(self.check_fitted(), neighbourhood, normalise)

    def component_planes(self) -> NDArray[np.float64]:
        """One lattice image per input column, physical units, ``(d, *shape)``."""
        return np.moveaxis(self.codebook, -1, 0)

    def hits(self, X: ArrayLike) -> NDArray[np.int64]:
        """How many rows of X each node wins, ``shape``."""
        lattice = self.lattice
        return np.bincount(self.bmu(X), minlength=lattice.n_nodes).reshape(lattice.shape)

    def quantization_error(self, X: ArrayLike) -> float:
        """Mean distance from each row to its best-matching unit, in scaled units."""
        return float(self.sample_errors(X).mean())

    def topographic_error(self, X: ArrayLike) -> float:
        """Share of rows whose first and second best-matching units are not lattice
        neighbours (diagonals included: the 8-neighbourhood on a 2-D lattice)."""
        _, nearest = kernels.nearest_nodes(self._flat(), self.to_scaled(X), k=2)
        return quality.topographic_error(self.lattice, nearest[:, 0], nearest[:, 1])

    # -- persistence ----------------------------------------------------------------------
    def state(self) -> dict[str, Any]:
        """Everything the map is: its parameters and its fitted state (what :meth:`save` writes)."""
        self.check_fitted()
        return {"params": self.get_params(), **{name: getattr(self, name) for name in FITTED}}

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> SOM:
        """The map a :meth:`state` describes; every part is checked against the others."""
        if not isinstance(state, dict) or not isinstance(state.get("params"), dict):
            raise TypeError("a map's state is a dict with 'params' (see SOM.state)")
        unknown = sorted(set(state["params"]) - set(PARAMETERS))
        if unknown:
            raise ValueError(
                f"unknown SOM parameter {unknown[0]!r} in the state; valid: {list(PARAMETERS)}"
            )
        som = cls(**state["params"])
        arrays = {}
        for name in ("weights_", "offset_", "scale_"):
            if state.get(name) is None:
                raise ValueError(f"the state has no {name}")
            arrays[name] = np.asarray(state[name], dtype=float)
            if not np.all(np.isfinite(arrays[name])):
                raise ValueError(f"{name} holds values that are not finite")
        weights, dim = arrays["weights_"], arrays["weights_"].shape[-1]
        if weights.shape[:-1] != som.lattice.shape:
            raise ValueError(f"weights {weights.shape} do not fit the lattice {som.lattice.shape}")
        if arrays["offset_"].shape != (dim,) or arrays["scale_"].shape != (dim,):
            raise ValueError(f"offset_ and scale_ must hold {dim} values, one per column")
        if not np.all(arrays["scale_"] > 0):
            raise ValueError("scale_ must be positive")
        support = state.get("support_")
        if support is not None and (np.ndim(support) != 2 or np.shape(support)[1] != dim):
            raise ValueError(f"support_ must be (n, {dim}), got {np.shape(support)}")
        hits = state.get("hits_")
        if hits is not None:
            hits = np.asarray(hits, dtype=float)
            if hits.shape != (som.lattice.n_nodes,) or not np.all(np.isfinite(hits) & (hits >= 0)):
                raise ValueError(f"hits_ must be {som.lattice.n_nodes} counts >= 0, one per node")
        level = state.get("smoothing_")
        if level is not None and not (np.isfinite(float(level)) and float(level) >= 0):
            raise ValueError(f"smoothing_ must be a finite number >= 0, got {level!r}")
        rng = state.get("rng_")
        if rng is not None and not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng_ must be a numpy Generator, got {type(rng).__name__}")
        names = state.get("feature_names")
        if names is not None and len(names) != dim:
            raise ValueError(f"{len(names)} feature names for {dim} columns")
        offsets = memory.check_state(
            state.get("compensation_"), state.get("readout_offsets_"), (som.lattice.n_nodes, dim)
        )
        for name in FITTED:
            setattr(som, name, state.get(name))
        som.weights_, som.offset_, som.scale_ = weights, arrays["offset_"], arrays["scale_"]
        som.n_updates_ = int(state.get("n_updates_") or 0)
        som.hits_, som.readout_offsets_ = hits, offsets
        som.smoothing_ = float(level or 0.0)  # maps of an older pdmap read out unsmoothed
        som.sigma_ = som.initial_sigma() if state.get("sigma_") is None else float(state["sigma_"])
        som.gamma_ = float(som.gamma) if state.get("gamma_") is None else float(state["gamma_"])
        if som.rng_ is None:
            som.rng_ = np.random.default_rng(som.seed)
        return som

    def save(self, path: str | Path) -> Path:
        """Write the map to an ``.npz`` (no pickle) with its metadata as JSON inside,
        atomically (:func:`pdmap.som.files.save`)."""
        return files.save(self, path)

    @classmethod
    def load(cls, path: str | Path) -> SOM:
        """Read a map written by :meth:`save`; a damaged file or unknown version fails clearly
        (:func:`pdmap.som.files.load`)."""
        return files.load(path, cls)

    # -- helpers --------------------------------------------------------------------------
    def check_fitted(self) -> NDArray:
        """The weights, or a ``RuntimeError`` saying the map is not trained yet."""
        if self.weights_ is None:
            raise RuntimeError("the map is not trained yet: call fit(X) first")
        return self.weights_

    def _flat(self) -> NDArray:
        return self.check_fitted().reshape(-1, self.weights_.shape[-1])

    def _to_scaled(self, data: NDArray) -> NDArray:
        return np.ascontiguousarray((data - self.offset_) / self.scale_)

    def _validate_partial(self, X: ArrayLike) -> NDArray:
        data = self._validate_rows(X, allow_nan=True)
        if np.any(np.isnan(data).all(axis=1)):
            row = int(np.flatnonzero(np.isnan(data).all(axis=1))[0])
            raise ValueError(f"row {row} has no known value to match on")
        return data

    def _validate_rows(self, X: ArrayLike, allow_nan: bool) -> NDArray:
        data = _rows(X, allow_nan)
        width = self.check_fitted().shape[-1]
        if data.shape[1] != width:
            raise ValueError(f"expected {width} columns, got {data.shape[1]}")
        with np.errstate(over="ignore", invalid="ignore"):  # the map's units span about [0, 1]
            beyond = np.isfinite(data) & ~(np.abs((data - self.offset_) / self.scale_) < 1e100)
        if beyond.any():
            row, col = np.argwhere(beyond)[0]
            raise ValueError(
                f"row {row}, column {col}: value {data[row, col]:g} is beyond any scale the map "
                "can work in (wrong units?)"
            )
        return data


_DEFAULTS = {
    name: p.default
    for name, p in inspect.signature(SOM.__init__).parameters.items()
    if p.default is not inspect.Parameter.empty
}


def _as_shape(shape: object) -> tuple[int, ...] | None:
    """A lattice shape as a tuple (a list read back from a file compares equal to it)."""
    return tuple(shape) if isinstance(shape, list | tuple) else shape


def _rows(X: ArrayLike, allow_nan: bool) -> NDArray:
    """X as a 2-D float array of finite values (NaN allowed where ``allow_nan``)."""
    try:
        data = np.asarray(X, dtype=float)
    except (TypeError, ValueError) as error:
        raise TypeError(
            f"expected numbers (samples x features), got {type(X).__name__}: {error}"
        ) from None
    if data.ndim != 2:
        raise ValueError(f"expected a 2-D array (samples x features), got shape {data.shape}")
    bad = np.isinf(data) if allow_nan else ~np.isfinite(data)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(f"row {row}, column {col}: value {data[row, col]} is not finite")
    return data


#: :meth:`SOM.fit` trains for this many epochs by default ...
DEFAULT_EPOCHS = 100
#: ... or, on large data sets, for fewer, but at least this many updates (and 10 epochs).
MIN_DEFAULT_UPDATES = 200_000


#: A fit (or partial fit) shows a progress bar by default when its epochs x samples x nodes
#: exceed this: about five seconds of the online rule on one core.
PROGRESS_AFTER_NODE_UPDATES = 2e9
#: The last few trainings of this process (:meth:`SOM._train_kept`): maps that differ only in
#: their read-out (notebook 05 compares four on each babbling and seed) train once.
_TRAINED = Kept(4)


def default_epochs(n_samples: int) -> int:
    """The epochs :meth:`SOM.fit` trains for by default: 100, unless 100 passes over
    ``n_samples`` would exceed :data:`MIN_DEFAULT_UPDATES` updates by far; then as few
    as give that many updates, at least 10. Every data set up to 2,000 samples gets the
    100 epochs of pdmap 0.x; 35,000 get 10 (350,000 updates, ~100 per node of a 60x60
    map). The σ and γ schedules (equation 8) run over the updates, whatever their number.
    """
    checks.integer("n_samples", n_samples, 1)
    return int(min(DEFAULT_EPOCHS, max(10, math.ceil(MIN_DEFAULT_UPDATES / n_samples))))


def _check_training_options(mode: str, epochs: int) -> None:
    if mode not in ("online", "batch"):
        raise ValueError(f"mode must be 'online' or 'batch', got {mode!r}")
    checks.integer("epochs", epochs, 1)
