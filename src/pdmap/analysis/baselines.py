"""The predictors notebook 05 compares with pdmap's map, each tuned fairly on its training samples.

Each is a :data:`Predictor`: ``predictor(X, seed) -> complete``, where
``complete(rows)`` fills the NaN entries of rows in physical units, as
:meth:`pdmap.SOM.complete` does, for any pattern of known columns. The
baselines work in scaled units (each column's training range mapped to
[0, 1]) and choose their hyper-parameters per pattern of known columns, the
first time they are asked for it, by cross-validation over contiguous blocks
of the babbling (:mod:`pdmap.analysis.tuning`): never on the held-out targets.

* RBF interpolation (SciPy's ``RBFInterpolator``): kernel, smoothing and, for
  the kernels that have one, the shape parameter ε. The cross-validation solves
  SciPy's system for the five smoothings from one reduction per fold, kernel and
  ε (:mod:`pdmap.analysis.rbf_validation`, equal to rounding); the final fit is SciPy's.
* Polynomial least squares: degree 1-5 with a ridge (scikit-learn).
* k nearest neighbours: k and the weighting (uniform or 1/distance); k = 1 is
  a lookup table of the training samples. The cross-validation searches each
  fold's neighbours once for every k and weighting.
* A Gaussian process: a Matérn 5/2 kernel with one length scale per known
  column plus white noise, every hyper-parameter by maximum marginal likelihood
  on the training samples (at most :data:`GP_MAX_SAMPLES` of them): scikit-learn's
  model and search, computed by :mod:`pdmap.analysis.gaussian_process`.
* MiniSom, the paper's nearest neuron on a map trained by a widely used SOM
  library: its σ and learning rate by cross-validation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pdmap.acquisition.schema import PLANAR
from pdmap.analysis.metrics import training_span
from pdmap.analysis.tuning import Completer, Tuned, cross_validate, setting_key
from pdmap.kept import Kept
from pdmap.som import SOM, local_linear, memory
from pdmap.som.prediction import PREVIOUS_RIDGE

#: A predictor is trained on X (n, d) with a seed and returns complete(rows with NaN) -> filled rows.
Predictor = Callable[[NDArray, int], Callable[[NDArray], NDArray]]
#: A regression of unknown columns from known ones: ``(inputs, outputs, seed, **setting)``
#: -> (predict(inputs) -> outputs, a description of what it fitted, "" if the setting says it all).
Regression = Callable[..., tuple[Callable[[NDArray], NDArray], str]]


@dataclass(frozen=True)
class Baseline:
    """A model with the grid of settings its cross-validation chooses from."""

    name: str
    fit: Callable[..., Completer]  # (scaled training rows, seed, **setting) -> completer
    grid: tuple[dict, ...]
    n_folds: int = 5
    #: what the cross-validation fits, if not ``fit``: the same model, computed faster
    validation_fit: Callable[..., Completer] | None = None


def by_pattern(regression: Regression) -> Callable[..., Completer]:
    """A completer factory from a regression: one regression per pattern of known columns,
    fitted the first time the pattern is asked. The completer's ``descriptions`` maps each
    known-column mask (a tuple of bools) to what was fitted for it."""

    def fit(scaled: NDArray, seed: int, **setting) -> Completer:
        models: dict[tuple, Callable[[NDArray], NDArray]] = {}
        descriptions: dict[tuple, str] = {}

        def complete(query: NDArray) -> NDArray:
            out = np.array(query, dtype=float)
            for missing, index in local_linear.patterns_of(out):
                if not missing.any():
                    continue
                key = tuple(~missing)
                if key not in models:
                    models[key], descriptions[key] = regression(
                        scaled[:, ~missing], scaled[:, missing], seed, **setting
                    )
                predicted = models[key](query[np.ix_(index, ~missing)])
                out[np.ix_(index, missing)] = np.reshape(predicted, (len(index), -1))
            return out

        complete.descriptions = descriptions
        return complete

    return fit


def _rbf(x: NDArray, y: NDArray, seed: int, **setting) -> tuple[Callable, str]:  # noqa: ARG001
    from scipy.interpolate import RBFInterpolator

    return RBFInterpolator(x, y, **setting), ""


def _rbf_for_validation(
    x: NDArray,
    y: NDArray,
    seed: int,  # noqa: ARG001 (deterministic; the common signature)
    kernel: str,
    smoothing: float,
    epsilon: float | None = None,
) -> tuple[Callable, str]:
    """:func:`_rbf`'s interpolant, from a system reduced once per training set, kernel and
    ε and shared by the grid's smoothings (:mod:`pdmap.analysis.rbf_validation`)."""
    from pdmap.analysis.rbf_validation import RbfSystem

    system = _KEPT.get(("rbf", kernel, epsilon), (x, y), lambda: RbfSystem(x, y, kernel, epsilon))
    return system.predictor(smoothing), ""


def _polynomial(
    x: NDArray,
    y: NDArray,
    seed: int,  # noqa: ARG001 (deterministic; the common signature)
    degree: int,
    ridge: float,
) -> tuple[Callable, str]:
    """Ridge regression on the monomials of ``x`` up to ``degree``, the intercept not
    penalised (scikit-learn's ``PolynomialFeatures`` and ``Ridge``, solved as its Cholesky
    solver does): with Φ the monomials and both Φ and y centred on their means,
    w = (ΦᵀΦ + α I)⁻¹ Φᵀy, or w = Φᵀ(ΦΦᵀ + α I)⁻¹ y where there are more monomials than
    samples. The products are formed once per training set and degree (:func:`_design`,
    :data:`_KEPT`): the grid's ridges share them."""
    from scipy.linalg import LinAlgError, solve

    design = _design(x, y, degree)
    system = design.gram.copy()
    system.flat[:: len(system) + 1] += ridge
    try:
        solved = solve(system, design.moment, assume_a="pos", check_finite=False)
    except LinAlgError:  # not definite to rounding: the SVD's ridge, as scikit-learn falls back to
        u, sv, vt = np.linalg.svd(design.centred, full_matrices=False)
        coefficients = vt.T @ ((sv / (sv**2 + ridge))[:, None] * (u.T @ design.y_centred))
    else:
        coefficients = solved if design.primal else design.centred.T @ solved
    intercept = design.y_mean - design.x_mean @ coefficients
    monomials = design.monomials  # not the design: the cross-validation keeps every predictor

    def predict(rows: NDArray) -> NDArray:
        with _checked_once():
            return monomials.transform(rows) @ coefficients + intercept

    return predict, ""


@dataclass(frozen=True)
class _Design:
    """A polynomial ridge regression's products of one training set and degree."""

    monomials: object  # a fitted PolynomialFeatures
    x_mean: NDArray
    y_mean: NDArray
    centred: NDArray  # Φ − mean
    y_centred: NDArray
    primal: bool  # gram is ΦᵀΦ (else ΦΦᵀ)
    gram: NDArray
    moment: NDArray  # Φᵀy (else y)


def _design(x: NDArray, y: NDArray, degree: int) -> _Design:
    """The products of :func:`_polynomial` for ``x``, ``y`` and ``degree``."""

    def make() -> _Design:
        from sklearn.preprocessing import PolynomialFeatures

        with _checked_once():
            monomials = PolynomialFeatures(degree).fit(x)
            features = monomials.transform(x)
        x_mean, y_mean = features.mean(axis=0), y.mean(axis=0)
        centred, y_centred = features - x_mean, y - y_mean
        primal = centred.shape[1] <= centred.shape[0]
        gram = centred.T @ centred if primal else centred @ centred.T
        moment = centred.T @ y_centred if primal else y_centred
        return _Design(monomials, x_mean, y_mean, centred, y_centred, primal, gram, moment)

    return _KEPT.get(("polynomial", degree), (x, y), make)


#: The products of the last few training sets (a grid's settings go through the folds one
#: setting after another, then the whole set): five folds and the whole set.
_KEPT = Kept(6)


def _knn(x: NDArray, y: NDArray, seed: int, k: int, weights: str) -> tuple[Callable, str]:  # noqa: ARG001
    from sklearn.neighbors import KNeighborsRegressor

    with _checked_once():
        model = KNeighborsRegressor(n_neighbors=min(k, len(x)), weights=weights).fit(x, y)
    return _unchecked(model.predict), ""


#: The neighbour counts :data:`KNN` chooses from.
KNN_COUNTS = (1, 2, 3, 5, 8, 12, 20, 30, 50, 80, 120, 200)


def _knn_for_validation(
    x: NDArray,
    y: NDArray,
    seed: int,  # noqa: ARG001 (deterministic; the common signature)
    k: int,
    weights: str,
) -> tuple[Callable, str]:
    """:func:`_knn`'s prediction from the :data:`KNN_COUNTS`' largest neighbourhoods, searched
    once per training set and query and shared by every k and weighting of the grid."""
    return _KEPT.get(("knn",), (x, y), lambda: _Neighbours(x, y)).predictor(k, weights), ""


class _Neighbours:
    """The nearest training rows of the last query, as many as the largest k, and
    scikit-learn's ``KNeighborsRegressor`` prediction from the first k of them."""

    def __init__(self, x: NDArray, y: NDArray) -> None:
        from sklearn.neighbors import NearestNeighbors

        self.y = np.asarray(y, dtype=float).reshape(len(x), -1)
        self.count = min(max(KNN_COUNTS), len(x))
        with _checked_once():
            self.search = NearestNeighbors(n_neighbors=self.count).fit(x)
        self._last: tuple[bytes, NDArray, NDArray] | None = None

    def predictor(self, k: int, weights: str) -> Callable[[NDArray], NDArray]:
        k = min(k, self.count)

        def predict(query: NDArray) -> NDArray:
            query = np.ascontiguousarray(query, dtype=float)
            key = query.tobytes() + str(query.shape).encode()
            if self._last is None or self._last[0] != key:
                with _checked_once():
                    self._last = (key, *self.search.kneighbors(query))
            distance, index = self._last[1][:, :k], self._last[2][:, :k]
            if weights == "uniform":
                return np.mean(self.y[index], axis=1)
            with np.errstate(divide="ignore"):
                w = 1.0 / distance
            exact = np.isinf(w)
            on_a_row = exact.any(axis=1)
            w[on_a_row] = exact[on_a_row]  # a query on a training row takes that row
            denominator = np.sum(w, axis=1)
            return np.column_stack(
                [np.sum(self.y[index, j] * w, axis=1) / denominator for j in range(self.y.shape[1])]
            )

        return predict


def _checked_once():
    """scikit-learn without its per-call checks of parameters and finite values: the cross-
    validation fits hundreds of small models on arrays checked once, in :func:`tuned`
    (the checks took about half of each fit's time)."""
    import sklearn

    return sklearn.config_context(assume_finite=True, skip_parameter_validation=True)


def _unchecked(predict: Callable[[NDArray], NDArray]) -> Callable[[NDArray], NDArray]:
    def unchecked(x: NDArray) -> NDArray:
        with _checked_once():
            return predict(x)

    return unchecked


#: The Gaussian process is fitted on at most this many training samples, drawn with the seed
#: (its cost is cubic in the count: 734 samples took 10-60 s a fit on two shared cores).
GP_MAX_SAMPLES = 400


def _gaussian_process(x: NDArray, y: NDArray, seed: int) -> tuple[Callable, str]:
    from pdmap.analysis import gaussian_process

    if len(x) > GP_MAX_SAMPLES:
        keep = np.sort(np.random.default_rng(seed).choice(len(x), GP_MAX_SAMPLES, replace=False))
        x, y = x[keep], y[keep]
    process = gaussian_process.fit(x, y)
    description = (
        "Matérn 5/2, length scales "
        + ", ".join(f"{s:.2g}" for s in process.length_scales)
        + f", noise {process.noise:.1g}"
    )
    return process.predict, description


def _minisom(
    scaled: NDArray, seed: int, sigma: float, learning_rate: float, rows: int = 60, epochs: int = 20
) -> Completer:
    """MiniSom (PCA start, asymptotic decay, ``epochs`` passes in random order) and the
    paper's nearest neuron on the known columns."""
    from minisom import MiniSom

    som = MiniSom(
        rows, rows, scaled.shape[1], sigma=sigma, learning_rate=learning_rate, random_seed=seed
    )
    som.pca_weights_init(scaled)
    som.train(scaled, epochs * len(scaled), random_order=True)
    codebook = som.get_weights().reshape(-1, scaled.shape[1])
    return lambda query: local_linear.nearest_node(codebook, np.asarray(query, dtype=float))


def _rbf_grid() -> tuple[dict, ...]:
    smoothing = (1e-3, 1e-2, 1e-1, 1.0, 10.0)
    plain = [
        {"kernel": kernel, "smoothing": s}
        for kernel in ("thin_plate_spline", "cubic", "quintic")
        for s in smoothing
    ]
    shaped = [
        {"kernel": kernel, "epsilon": epsilon, "smoothing": s}
        for kernel in ("multiquadric", "gaussian")
        for epsilon in (1.0, 3.0)
        for s in smoothing
    ]
    return tuple(plain + shaped)


RBF = Baseline(
    "RBF interpolation (tuned)",
    by_pattern(_rbf),
    _rbf_grid(),
    validation_fit=by_pattern(_rbf_for_validation),
)
POLYNOMIAL = Baseline(
    "polynomial least squares (tuned)",
    by_pattern(_polynomial),
    tuple({"degree": d, "ridge": r} for d in range(1, 6) for r in (1e-8, 1e-6, 1e-4, 1e-2, 1.0)),
)
KNN = Baseline(
    "k nearest neighbours (tuned)",
    by_pattern(_knn),
    tuple({"k": k, "weights": w} for k in KNN_COUNTS for w in ("uniform", "distance")),
    validation_fit=by_pattern(_knn_for_validation),
)
GAUSSIAN_PROCESS = Baseline(
    "Gaussian process (marginal likelihood)", by_pattern(_gaussian_process), ({},)
)


def minisom_baseline(rows: int = 60, epochs: int = 10, n_folds: int = 3) -> Baseline:
    """MiniSom on a ``rows`` x ``rows`` map, σ and learning rate by ``n_folds``-fold
    cross-validation (MiniSom trains for seconds: fewer folds than the others)."""
    grid = tuple(
        {"sigma": s, "learning_rate": r, "rows": rows, "epochs": epochs}
        for s in (1.0, 2.0, 4.0)
        for r in (0.1, 0.5)
    )
    return Baseline("MiniSom nearest neuron (tuned)", _minisom, grid, n_folds)


def tuned(baseline: Baseline) -> Predictor:
    """``baseline`` as a predictor that chooses its setting per pattern of known columns by
    cross-validation on the training set, then refits on all of it.

    The returned ``complete`` has ``hyperparameters(known)``: the chosen setting (and
    what a model fitted beyond it, e.g. a Gaussian process's length scales) for a
    known-column mask, as text; and ``tuning``: the :class:`~pdmap.analysis.tuning.Tuned`
    result per mask.
    """

    def train(X: NDArray, seed: int) -> Callable[[NDArray], NDArray]:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or len(X) < 2:
            raise ValueError(f"{baseline.name}: training rows must be (n >= 2, d), got {X.shape}")
        if not np.isfinite(X).all():
            row = int(np.argmin(np.isfinite(X).all(axis=1)))
            raise ValueError(f"{baseline.name}: training row {row} is not finite: {X[row]}")
        offset, span = X.min(axis=0), training_span(X)
        scaled = (X - offset) / span
        folds: dict = {}  # fitted completers by (setting, fold), shared by every pattern
        tuning: dict[tuple, Tuned] = {}
        final: dict[tuple, Completer] = {}

        def model_for(known: tuple) -> Completer:
            if known not in tuning:
                tuning[known] = (
                    Tuned(dict(baseline.grid[0]), float("nan"), ())
                    if len(baseline.grid) == 1
                    else cross_validate(
                        baseline.validation_fit or baseline.fit,
                        scaled,
                        np.array(known),
                        baseline.grid,
                        seed,
                        baseline.n_folds,
                        folds,
                    )
                )
            setting = setting_key(tuning[known].params)
            if setting not in final:
                final[setting] = baseline.fit(scaled, seed, **tuning[known].params)
            return final[setting]

        def complete(query: NDArray) -> NDArray:
            rows = (np.asarray(query, dtype=float) - offset) / span
            out = rows.copy()
            for missing, index in local_linear.patterns_of(rows):
                if missing.any():
                    filled = model_for(tuple(~missing))(rows[index])
                    out[np.ix_(index, missing)] = filled[:, missing]
            return offset + span * out

        def hyperparameters(known: NDArray) -> str:
            key = tuple(bool(k) for k in known)
            model = model_for(key)
            fitted = getattr(model, "descriptions", {}).get(key, "")
            setting = {k: v for k, v in tuning[key].params.items() if k not in ("rows", "epochs")}
            return "; ".join(filter(None, (_describe(setting), fitted)))

        complete.hyperparameters = hyperparameters
        complete.tuning = tuning
        return complete

    return train


def _describe(setting: dict) -> str:
    return ", ".join(
        f"{k} {v:g}" if isinstance(v, float) else f"{k} {v}" for k, v in setting.items()
    )


def _som_predictor(
    method: str,
    rows: int = 60,
    smoothing: str | None = "cv",
    memory: str | None = "auto",
    ridge: float | str = "auto",
) -> Predictor:
    def train(X: NDArray, seed: int) -> Callable[[NDArray], NDArray]:
        # planar columns named, so that the default read-out's memory knows the pressures
        # (wider rows, e.g. with history columns, stay unnamed)
        names = list(PLANAR.names) if np.shape(X)[1] == len(PLANAR) else None
        som = SOM(
            rows, rows, seed=seed, smoothing=smoothing, memory=memory, ridge=ridge
        ).fit(X, feature_names=names)

        def complete(query: NDArray) -> NDArray:
            return som.complete(query, method=method, on_outside="ignore")

        def hyperparameters(known: NDArray) -> str:  # noqa: ARG001 (one setting for every pattern)
            if method == "bmu" or not som.smoothing_:
                return ""
            return f"smoothing λ {som.smoothing_:.3g} (cross-validated at fit)"

        complete.hyperparameters = hyperparameters
        return complete

    return train


def behind_memory(baseline: Baseline) -> Predictor:
    """``tuned(baseline)`` fitted to the babbling with its pressures replaced by their
    effective pressures under the compensation pdmap's default read-out fits
    (:mod:`pdmap.som.memory`): the same memory in front of a regression, to tell what
    the map adds to it."""
    inner = tuned(baseline)

    def train(X: NDArray, seed: int) -> Callable[[NDArray], NDArray]:
        inputs = memory.input_columns(list(PLANAR.names))
        _, offsets = memory.fit(np.asarray(X, dtype=float), inputs)
        return inner(X if offsets is None else X + offsets, seed)

    return train


#: The methods compared in notebook 05: pdmap's read-outs, then the tuned baselines.
METHOD_NAMES = (
    "pdmap (default)",
    "pdmap nearest node (paper)",
    UNSMOOTHED_NAME := "pdmap local linear, unsmoothed (0.x default)",
    NO_MEMORY_NAME := "pdmap smoothed, without memory (previous default)",
    MINISOM_NAME := "MiniSom nearest neuron (tuned)",
    RBF.name,
    POLYNOMIAL.name,
    MEMORY_POLYNOMIAL_NAME := "polynomial least squares behind pdmap's memory (tuned)",
    KNN.name,
    GAUSSIAN_PROCESS.name,
)


def predictor_for(method: str, lattice: int = 60, minisom_epochs: int = 10) -> Predictor:
    """The predictor called ``method`` (one of :data:`METHOD_NAMES`); maps are lattice x lattice."""
    if method == METHOD_NAMES[0]:
        return _som_predictor("local", rows=lattice)
    if method == METHOD_NAMES[1]:
        return _som_predictor("bmu", rows=lattice, smoothing=None)
    if method == UNSMOOTHED_NAME:  # pdmap 0.x's read-out, its ridge too
        return _som_predictor("local", rows=lattice, smoothing=None, ridge=PREVIOUS_RIDGE)
    if method == NO_MEMORY_NAME:  # the default before the memory, with the ridge of its time
        return _som_predictor("local", rows=lattice, memory=None, ridge=PREVIOUS_RIDGE)
    if method == MEMORY_POLYNOMIAL_NAME:
        return behind_memory(POLYNOMIAL)
    if method == MINISOM_NAME:
        return tuned(minisom_baseline(lattice, minisom_epochs))
    for baseline in (RBF, POLYNOMIAL, KNN, GAUSSIAN_PROCESS):
        if method == baseline.name:
            return tuned(baseline)
    raise ValueError(f"unknown method {method!r}; available: {METHOD_NAMES}")
