"""The Prandtl-Ishlinskii model: hysteresis as a weighted sum of play operators, and its exact inverse.

The classical hysteresis compensation of piezo and pneumatic actuators, the
baseline pdmap's maps with memory are compared with (notebook 09). Per input
channel,

    F_r[x](t) = clip(F_r[x](t-1), x(t) - r, x(t) + r)          (play operator, threshold r)
    y(t) = Σ_i w_i F_{r_i}[x](t),   0 = r_0 < r_1 < ... ,  w_i ≥ 0

maps the commanded pressure x to an effective pressure y; a static map of the
shape against y then has no hysteresis left to average. The inverse of a PI
model is another PI model (Kuhnen 2003, "Modeling, identification and
compensation of complex hysteretic nonlinearities"):

    r'_i = Σ_{j≤i} w_j (r_i - r_j)
    w'_0 = 1 / w_0,   w'_i = -w_i / ((Σ_{j≤i} w_j)(Σ_{j<i} w_j))
    z'_i(0) = Σ_{j≤i} w_j z_i(0) + Σ_{j>i} w_j z_j(0)          (initial play states)

so the command that brings y to a wanted value is computed, not searched for.
:func:`fit` chooses the weights of each channel so that a polynomial regression
of the shapes on y fits the babbling best.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize
from threadpoolctl import ThreadpoolController

from pdmap import checks
from pdmap.acquisition.history import series_starts
from pdmap.kept import Kept

#: Play thresholds of a fitted model [kPa]: zero (the direct path) to 20 kPa in steps of 2,
#: past the largest play half-width the robots of notebooks 05 and 09 are drawn with.
THRESHOLDS_KPA = tuple(float(r) for r in range(0, 21, 2))


def play(
    x: ArrayLike, thresholds: ArrayLike, initial: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Play operator outputs ``(n, m)`` of a sequence ``x`` ``(n,)`` for ``m`` thresholds.

    F_r[x](t) = clip(F_r[x](t-1), x(t) - r, x(t) + r); the state before the
    first sample is ``initial`` ``(m,)`` (default: every play at x(0), the
    input at rest on it).
    """
    x = np.asarray(x, dtype=float)
    r = np.asarray(thresholds, dtype=float)
    if x.ndim != 1 or r.ndim != 1:
        raise ValueError(f"x and thresholds must be 1-D, got shapes {x.shape} and {r.shape}")
    if not (np.isfinite(x).all() and np.isfinite(r).all()) or (r < 0).any():
        raise ValueError("x must be finite and thresholds finite and non-negative")
    state = (
        np.full(len(r), x[0] if len(x) else 0.0)
        if initial is None
        else _states(initial, len(r), "initial")
    )
    return _played(x, r, state)


@njit(cache=True)
def _play_into(x: NDArray, r: NDArray, state: NDArray, out: NDArray) -> None:
    """out[t] = state = clip(state, x[t] - r, x[t] + r) down ``x``, compiled, with the
    comparisons of ``np.clip`` (``a > low ? a : low``, then ``a < high ? a : high``, which
    also decide the sign of a zero): its bits, without a NumPy call per sample."""
    for t in range(x.shape[0]):
        value = x[t]
        for i in range(r.shape[0]):
            low, high, s = value - r[i], value + r[i], state[i]
            s = s if s > low else low  # noqa: FURB136 (the comparison decides a zero's sign)
            s = s if s < high else high  # noqa: FURB136
            state[i] = s
            out[t, i] = s


def _played(x: NDArray, r: NDArray, initial: NDArray) -> NDArray[np.float64]:
    """:func:`play` of inputs it has checked already: x ``(n,)`` and ``initial`` ``(m,)``
    finite floats, r ``(m,)`` the thresholds."""
    out = np.empty((len(x), len(r)))
    _play_into(x, r, np.array(initial, dtype=float), out)
    return out


@dataclass(frozen=True)
class PrandtlIshlinskii:
    """y = Σ_i w_i F_{r_i}[x] for one channel: thresholds ``r`` (ascending, r_0 = 0) and weights ``w``."""

    thresholds: tuple[float, ...]
    weights: tuple[float, ...]

    def __post_init__(self) -> None:
        r, w = np.asarray(self.thresholds, float), np.asarray(self.weights, float)
        object.__setattr__(self, "thresholds", tuple(float(v) for v in r.ravel()))
        object.__setattr__(self, "weights", tuple(float(v) for v in w.ravel()))
        if not np.isfinite(r).all():
            raise ValueError(f"thresholds must be finite, got {r}")
        if r.shape != w.shape or r.ndim != 1 or len(r) == 0:
            raise ValueError(
                f"thresholds and weights must be two equal, non-empty lists, got {r}, {w}"
            )
        if r[0] != 0 or (np.diff(r) <= 0).any():
            raise ValueError(f"thresholds must start at 0 and increase, got {r}")
        if not np.isfinite(w).all():
            raise ValueError(f"weights must be finite, got {w}")

    def states(self, x: ArrayLike, initial: ArrayLike | None = None) -> NDArray[np.float64]:
        """The play states ``(n, m)`` along ``x``."""
        return play(x, self.thresholds, initial)

    def __call__(self, x: ArrayLike, initial: ArrayLike | None = None) -> NDArray[np.float64]:
        """y(t) ``(n,)`` along the sequence ``x`` (from play states ``initial``, default at rest on x(0))."""
        return self.states(x, initial) @ np.asarray(self.weights)

    def inverse(self) -> PrandtlIshlinskii:
        """The PI model of the inverse (Kuhnen's r', w'); needs w_0 > 0 (then r' increases too)."""
        r, w = np.asarray(self.thresholds), np.asarray(self.weights)
        cumulative = np.cumsum(w)
        if w[0] <= 0 or (w < 0).any():
            raise ValueError(f"the model is not invertible: weights {w}")
        r_inv = np.array([np.sum(w[: i + 1] * (r[i] - r[: i + 1])) for i in range(len(r))])
        w_inv = np.empty_like(w)
        w_inv[0] = 1.0 / w[0]
        w_inv[1:] = -w[1:] / (cumulative[1:] * cumulative[:-1])
        return PrandtlIshlinskii(tuple(r_inv), tuple(w_inv))

    def inverse_states(self, states: ArrayLike) -> NDArray[np.float64]:
        """The inverse model's play states ``(m',)`` that continue where this model's ``states``
        ``(m,)`` left off: z'_i = Σ_{j≤i} w_j z_i + Σ_{j>i} w_j z_j."""
        z, w = _states(states, len(self.weights), "states"), np.asarray(self.weights)
        cumulative = np.cumsum(w)
        tail = np.concatenate([np.cumsum(w[::-1] * z[::-1])[::-1][1:], [0.0]])
        return cumulative * z + tail


@dataclass(frozen=True)
class Creep:
    """The slow share of a response: u = (1 - β) y + β z, z ← z + (1 - e^(-Δt/τ))(y - z),
    z = y at rest. β = ``fraction``, τ = ``time_constant_s``; β = 0 is no creep."""

    fraction: float = 0.0
    time_constant_s: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(checks.number("fraction", self.fraction)) and 0 <= self.fraction < 1):
            raise ValueError(f"the creep fraction must lie in [0, 1), got {self.fraction}")
        checks.positive("time_constant_s", self.time_constant_s)

    def apply(
        self, y: NDArray, dt_s: float, slow: NDArray | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """u ``(n, c)`` along y ``(n, c)`` sampled every ``dt_s``, from the slow state
        ``slow`` ``(c,)`` (default: at rest, zero), and the slow state after the last row."""
        from scipy.signal import lfilter

        y = np.asarray(y, dtype=float)
        z0 = np.zeros(y.shape[1]) if slow is None else np.asarray(slow, dtype=float)
        if self.fraction == 0 or not len(y):
            return y.copy(), (y[-1].copy() if len(y) else z0)
        a = 1.0 - np.exp(-dt_s / self.time_constant_s)
        z, _ = lfilter([a], [1.0, a - 1.0], y, axis=0, zi=((1.0 - a) * z0)[None, :])
        return (1.0 - self.fraction) * y + self.fraction * z, z[-1]


@dataclass(frozen=True)
class PressureCompensation:
    """One PI model per pressure channel, then a shared creep: commanded pressures ->
    effective pressures u, and back. Runs are sampled every ``dt_s``."""

    models: tuple[PrandtlIshlinskii, ...]
    creep: Creep = Creep()
    dt_s: float = 0.25

    def __post_init__(self) -> None:
        if not self.models or not all(isinstance(m, PrandtlIshlinskii) for m in self.models):
            raise TypeError(
                f"models must be one PrandtlIshlinskii per channel, got {self.models!r}"
            )
        checks.positive("dt_s", self.dt_s)

    def _plays(self, p: NDArray, states: list | None = None) -> tuple[NDArray, list]:
        """y ``(n, c)`` of the plays along p (a checked run, :func:`_run`) from their
        ``states`` (default at rest), and the states after the last row."""
        states = states or [np.zeros(len(m.thresholds)) for m in self.models]
        ran = [
            _played(p[:, c], np.asarray(m.thresholds), states[c]) for c, m in enumerate(self.models)
        ]
        y = np.column_stack(
            [r @ np.asarray(m.weights) for r, m in zip(ran, self.models, strict=True)]
        )
        return y, [r[-1] for r in ran]

    @property
    def is_identity(self) -> bool:
        """Whether u = p always: all weight on r = 0 and no creep (what :func:`fit` returns
        for a robot without hysteresis or creep)."""
        return self.creep.fraction == 0 and all(
            m.weights[0] == 1 and not any(m.weights[1:]) for m in self.models
        )

    def effective(self, pressures_kpa: ArrayLike) -> NDArray[np.float64]:
        """u ``(n, c)`` along a run of pressures ``(n, c)`` that starts at rest."""
        y, _ = self._plays(_run(pressures_kpa, len(self.models)))
        return self.creep.apply(y, self.dt_s)[0]

    def effective_runs(
        self, pressures_kpa: ArrayLike, series: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """u ``(n, c)`` along runs of pressures ``(n, c)``, one per ``series`` id (default: one
        run), each from rest."""
        p = _run(pressures_kpa, len(self.models))
        starts = np.zeros(len(p), dtype=int) if series is None else series_starts(series)
        if len(starts) != len(p):
            raise ValueError(f"series has {len(starts)} ids for {len(p)} rows")
        bounds = [*np.flatnonzero(np.diff(starts, prepend=-1)), len(p)]
        return np.vstack(
            [self.effective(p[a:b]) for a, b in itertools.pairwise(bounds)]
            or [np.zeros((0, len(self.models)))]
        )

    def command(
        self,
        past_kpa: ArrayLike,
        effective_kpa: ArrayLike,
        move: Callable[[NDArray, NDArray], NDArray] | None = None,
    ) -> NDArray[np.float64]:
        """The pressures ``(c,)`` that bring the effective pressures to ``effective_kpa``
        ``(c,)`` after the run ``past_kpa`` ``(n, c)`` (from rest).

        The plays are inverted exactly (Kuhnen's inverse continued from their states at
        the end of the run). With creep, the end of a move depends on its timing:
        ``move(start, end) -> samples (k, c)`` says how the robot is moved (e.g. a
        :func:`pdmap.acquisition.babbling.ramp` and a hold), and the wanted y is
        corrected until the move's last u is the wanted one (a contraction: each
        step removes at least the share 1 - β of the error)."""
        p = _run(past_kpa, len(self.models))
        wanted = np.asarray(effective_kpa, dtype=float).reshape(-1)
        if wanted.shape != (len(self.models),) or not np.isfinite(wanted).all():
            raise ValueError(
                f"effective_kpa must hold {len(self.models)} finite values, got {wanted}"
            )
        y_past, states = self._plays(p)
        _, slow = self.creep.apply(y_past, self.dt_s)
        inverses = [m.inverse() for m in self.models]
        # (PrandtlIshlinskii.__call__ of each inverse, on inputs checked here)
        inverse_plays = [
            (np.asarray(inv.thresholds), np.asarray(inv.weights), m.inverse_states(z))
            for inv, m, z in zip(inverses, self.models, states, strict=True)
        ]

        def through_plays(y_goal: NDArray) -> NDArray:
            return np.array(
                [
                    (_played(y_goal[c : c + 1], r, z) @ w)[0]
                    for c, (r, w, z) in enumerate(inverse_plays)
                ]
            )

        goal = wanted.copy()
        command = through_plays(goal)
        if self.creep.fraction == 0 or move is None:
            return command
        for _ in range(CREEP_ITERATIONS):
            y_move, _ = self._plays(_run(move(p[-1], command), len(self.models)), list(states))
            reached = self.creep.apply(y_move, self.dt_s, slow)[0][-1]
            goal = goal + (wanted - reached)
            command = through_plays(goal)
        return command


#: Corrections of the wanted y for creep in :meth:`PressureCompensation.command`: each
#: removes at least the share 1 - β of the error (β < 0.6 is fitted), so 12 leave < 1e-4 of it.
CREEP_ITERATIONS = 12


def _states(values: ArrayLike, m: int, name: str) -> NDArray[np.float64]:
    """Play states ``(m,)``: one finite value per play."""
    states = np.asarray(values, dtype=float)
    if states.shape != (m,) or not np.isfinite(states).all():
        raise ValueError(f"{name} must be {m} finite play states, got {states!r}")
    return states


def _run(pressures_kpa: ArrayLike, n_channels: int) -> NDArray[np.float64]:
    p = np.asarray(pressures_kpa, dtype=float)
    if p.ndim != 2 or p.shape[1] != n_channels or len(p) == 0:
        raise ValueError(f"pressures must be a run (n >= 1, {n_channels}), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError(f"pressure row {int(np.argmin(np.isfinite(p).all(axis=1)))} is not finite")
    return p


#: How much lower the held-out error of a fitted PI model must be than without plays for
#: :func:`fit` to keep it (a share of the latter): free weights always fit a little noise.
MIN_IMPROVEMENT = 0.05
#: The fewest rows :func:`fit` accepts (each held-out half has at least half of them).
MIN_ROWS = 20


def fit(
    pressures_kpa: ArrayLike,
    shapes: ArrayLike,
    series: ArrayLike | None = None,
    thresholds_kpa: Sequence[float] = THRESHOLDS_KPA,
    degree: int = 4,
    creep: bool = True,
    dt_s: float = 0.25,
) -> PressureCompensation:
    """PI weights per channel and a creep from babbling, or none if the data show neither.

    The weights (non-negative, summing to one per channel, so that y is a pressure)
    and, with ``creep``, the creep's β ≤ :data:`MAX_CREEP_FRACTION` and τ (the rows
    sampled every ``dt_s``) are those whose u = creep(PI[p]) a degree-``degree``
    polynomial least-squares fit of ``shapes`` on u explains best (residual in units
    of each shape column's standard deviation). ``series`` (one id per row) restarts
    the plays at each run's start, the robot vented before it. The fit is kept only if it also predicts
    better on data it was not fitted on: each run in turn (or, for one run, each
    half) is held out, the weights and the polynomial fitted on the rest, and the
    summed held-out error must be :data:`MIN_IMPROVEMENT` below that of no plays;
    otherwise the compensation is the identity (all weight on r = 0), so that a robot
    without hysteresis loses nothing to it.
    """
    p = np.asarray(pressures_kpa, dtype=float)
    p = _run(p, p.shape[1] if p.ndim == 2 else 0)
    q = np.asarray(shapes, dtype=float)
    if q.ndim != 2 or len(q) != len(p) or not np.isfinite(q).all():
        raise ValueError(f"shapes must be finite (n={len(p)}, k), got shape {q.shape}")
    checks.integer("degree", degree, 1)
    checks.positive("dt_s", dt_s)
    if q.shape[1] == 0:
        raise ValueError("shapes must have at least one column")
    if len(p) < MIN_ROWS:
        raise ValueError(f"fitting a PI model needs at least {MIN_ROWS} rows, got {len(p)}")
    r = np.array(
        checks.distinct(thresholds_kpa, "threshold", lambda v: checks.number("threshold", v)),
        dtype=float,
    )
    if r[0] != 0 or (np.diff(r) <= 0).any() or not np.isfinite(r).all():
        raise ValueError(f"thresholds_kpa must start at 0 and increase, got {r}")
    ids = np.zeros(len(p)) if series is None else np.asarray(series)
    if ids.shape != (len(p),):
        raise ValueError(f"series has {ids.shape} ids for {len(p)} rows")
    series_starts(ids)  # a run id that comes back after another is refused
    return _FITS.get(
        (tuple(r), degree, bool(creep), float(dt_s)),
        (p, q, ids),
        lambda: _fit(p, q, ids, r, degree, creep, dt_s),
    )


#: The last few fits of this process, keyed by everything :func:`fit` reads: a PI model
#: fitted to the same babbling for two predictors (notebook 09's play map and its
#: polynomial) is fitted once. A compensation is immutable, so it is shared as it is.
_FITS = Kept(4)


def _fit(
    p: NDArray, q: NDArray, ids: NDArray, r: NDArray, degree: int, creep: bool, dt_s: float
) -> PressureCompensation:
    """:func:`fit` on checked inputs."""
    runs = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1], [True]]))
    n_channels, m = p.shape[1], len(r)
    features = np.empty((n_channels, len(p), m))  # play states per channel, run by run from rest
    for c in range(n_channels):
        for start, stop in itertools.pairwise(runs):
            features[c, start:stop] = play(p[start:stop, c], r, initial=np.zeros(m))
    scaled = (q - q.mean(axis=0)) / np.where(q.std(axis=0) > 0, q.std(axis=0), 1.0)
    fit_rows = _WeightFit(features, scaled, degree, runs, dt_s if creep else None)
    with _blas().limit(limits=1, user_api="blas"):
        fitted = _kept_or_identity(fit_rows, ids, runs, len(p))
    weights, beta, tau = fitted
    return PressureCompensation(
        tuple(PrandtlIshlinskii(tuple(r), tuple(weights[c])) for c in range(n_channels)),
        Creep(beta, tau),
        dt_s,
    )


@lru_cache(maxsize=1)
def _blas() -> ThreadpoolController:
    """One BLAS thread for the fit's thousands of small least squares (734 x 15): 20x
    faster than several threads on two cores, whose spinning dominates at this size."""
    return ThreadpoolController()


def _kept_or_identity(
    fit_rows: _WeightFit, ids: NDArray, runs: NDArray, n: int
) -> tuple[NDArray, float, float]:
    """The fit on every row, if it predicts held-out runs (or halves) better; else the identity."""
    everything = np.ones(n, dtype=bool)
    fitted, on_everything = fit_rows.fit(everything)
    identity = fit_rows.identity()
    lengths = np.diff(runs)
    folds = (
        [ids == run for run in np.unique(ids)]
        if len(lengths) > 1 and lengths.min() >= MIN_ROWS // 2
        else [np.arange(n) < n // 2, np.arange(n) >= n // 2]
    )
    fitted_error = identity_error = 0.0
    for held in folds:  # each fold's search starts where the fit on everything ended
        fitted_error += fit_rows.error(fit_rows.fit(~held, on_everything)[0], ~held, held)
        identity_error += fit_rows.error(identity, ~held, held)
    if not fitted_error < (1.0 - MIN_IMPROVEMENT) * identity_error:  # NaN and 0 included
        fitted = identity
    return fitted


#: The least weight of the direct path (r = 0) in a fitted model: Kuhnen's inverse divides
#: by it, and a robot whose shape follows no pressure change at once is not a robot.
MIN_DIRECT_WEIGHT = 0.02
#: The largest creep fraction β :func:`fit` considers, and its range of time constants τ [s].
MAX_CREEP_FRACTION = 0.6
CREEP_TIME_CONSTANTS_S = (0.1, 30.0)


def _slow(y: NDArray, a: float) -> NDArray[np.float64]:
    """z_t = a y_t + (1 - a) z_{t-1} down the rows of ``y``, from z = 0 (the creep's slow
    state, :class:`Creep`)."""
    from scipy.signal import lfilter

    return lfilter([a], [1.0, a - 1.0], y, axis=0)


def _product(factors: NDArray, skip: int | None = None) -> NDArray[np.float64]:
    """The product over the last axis of ``factors`` ``(n, terms, degree)``, but the factor
    ``skip``, multiplied in order (as ``np.prod`` does, bit for bit, at a third of its
    time: a reduction over a short last axis is slow)."""
    kept = [k for k in range(factors.shape[2]) if k != skip]
    if not kept:
        return np.ones(factors.shape[:2])
    out = factors[..., kept[0]].copy()
    for k in kept[1:]:
        out *= factors[..., k]
    return out


#: L-BFGS-B's stopping rules for :func:`fit`, on the exact gradient: at SciPy's defaults it
#: stopped on a flat stretch of a 3-D babbling's error (3.6-3.8 kPa of play and β 0.09 where
#: the simulator has 3 kPa and 0.15); at these it went on to 3.0 kPa and β 0.17, at a
#: 38 % lower error (11 % below the finite-difference search), in a third of its time.
SEARCH_TOLERANCES = {"ftol": 1e-12, "gtol": 1e-9}


class _WeightFit:
    """The least-squares problem of :func:`fit` on precomputed play states ``(c, n, m)``:
    the weights (softmax-parametrised) and, if ``dt_s`` is given, the creep's β and log τ."""

    def __init__(
        self, features: NDArray, scaled: NDArray, degree: int, runs: NDArray, dt_s: float | None
    ) -> None:
        self.features, self.scaled, self.runs, self.dt_s = features, scaled, runs, dt_s
        n_channels = features.shape[0]
        # each monomial of degree <= ``degree`` as ``degree`` column indices, a missing
        # factor pointing at a column of ones (index n_channels)
        self.powers = np.array(
            [
                [*combo, *[n_channels] * (degree - k)]
                for k in range(degree + 1)
                for combo in itertools.combinations_with_replacement(range(n_channels), k)
            ]
        )

    def identity(self) -> tuple[NDArray, float, float]:
        """All weight on r = 0 and no creep: the compensation that changes nothing."""
        n_channels, _, m = self.features.shape
        weights = np.zeros((n_channels, m))
        weights[:, 0] = 1.0
        return weights, 0.0, 1.0

    def _forward(
        self, fitted: tuple[NDArray, float, float], slow: bool
    ) -> tuple[NDArray, NDArray | None, float, NDArray]:
        """y ``(n, c)`` of the weighted plays, the creep's slow state z (with ``slow``, else
        None), its filter gain a = 1 − e^(−Δt/τ), and the factors ``(n, terms, degree)`` of
        each row's monomials of u/100 (u = (1 − β) y + β z), whose products are the design."""
        weights, beta, tau = fitted
        y = np.einsum("cnm,cm->nc", self.features, weights)
        z, a, u = None, 0.0, y
        if slow:
            a = 1.0 - np.exp(-self.dt_s / tau)
            z = np.vstack([_slow(y[i:j], a) for i, j in itertools.pairwise(self.runs)])
            u = (1.0 - beta) * y + beta * z
        v = np.column_stack([u / 100.0, np.ones(len(u))])  # O(1) for the fit
        return y, z, a, v[:, self.powers]

    def error(self, fitted: tuple[NDArray, float, float], train: NDArray, test: NDArray) -> float:
        """Mean squared residual on ``test`` rows of the polynomial fitted on ``train`` rows."""
        design = _product(self._forward(fitted, slow=fitted[1] != 0)[3])
        solution, *_ = np.linalg.lstsq(design[train], self.scaled[train], rcond=None)
        return float(np.mean((design[test] @ solution - self.scaled[test]) ** 2))

    def error_and_gradient(
        self, theta: NDArray, rows: NDArray
    ) -> tuple[float, NDArray[np.float64]]:
        """:meth:`error` on ``rows`` (trained and tested there) at the parameter vector
        ``theta`` of :meth:`fit`, and its exact gradient with respect to ``theta``.

        With the polynomial's coefficients B = argmin ‖D B − Y‖ at their optimum, the
        residual R = D B − Y is orthogonal to D's columns, so the error f = ‖R‖²/(n k)
        changes with the design only as df = (2 / (n k)) tr(Rᵀ dD B) (variable projection,
        Golub and Pereyra 1973). The chain then runs back through the monomials of u, the
        creep's first-order filter (its adjoint is the same filter run backwards) and the
        softmax of the weights.
        """
        fitted = self.unpack(theta)
        _, beta, tau = fitted
        n_channels = self.features.shape[0]
        y, z, a, factors = self._forward(fitted, slow=self.dt_s is not None)
        design = _product(factors)
        solution, *_ = np.linalg.lstsq(design[rows], self.scaled[rows], rcond=None)
        residual = design[rows] @ solution - self.scaled[rows]
        scale = 2.0 / residual.size
        error = float(np.mean(residual**2))
        grad_design = np.zeros_like(design)
        grad_design[rows] = scale * residual @ solution.T  # ∂f/∂D, (n, terms)
        grad_v = np.zeros((len(y), n_channels + 1))
        for j in range(self.powers.shape[1]):  # each factor of each monomial in turn
            others = _product(factors, skip=j)
            contribution = grad_design * others
            for c in range(n_channels):
                grad_v[:, c] += contribution[:, self.powers[:, j] == c].sum(axis=1)
        grad_u = grad_v[:, :n_channels] / 100.0
        grad_theta = []
        if z is None:
            grad_y = grad_u
        else:
            grad_y, grad_beta, grad_a = np.empty_like(y), 0.0, 0.0
            for i, j in itertools.pairwise(self.runs):
                g, yr, zr = grad_u[i:j], y[i:j], z[i:j]
                # z_t = a y_t + (1 - a) z_{t-1}: its adjoint, the same filter backwards
                adjoint = _slow(beta * g[::-1], a)[::-1] / a
                grad_y[i:j] = (1.0 - beta) * g + a * adjoint
                grad_beta += float(np.sum(g * (zr - yr)))
                previous = np.vstack([np.zeros((1, yr.shape[1])), zr[:-1]])
                dz_da = _slow(yr - previous, a) / a  # s_t = y_t - z_{t-1} + (1 - a) s_{t-1}
                grad_a += float(np.sum(beta * g * dz_da))
            grad_theta = [grad_beta, grad_a * -(1.0 - a) * self.dt_s / tau]  # a(log τ)
        grad_weights = np.einsum("cnm,nc->cm", self.features, grad_y)
        share = self._softmax(theta)
        mean = np.sum(share * grad_weights, axis=1, keepdims=True)
        grad_logits = (1.0 - MIN_DIRECT_WEIGHT) * share * (grad_weights - mean)
        return error, np.concatenate([grad_logits.ravel(), grad_theta])

    def _softmax(self, theta: NDArray) -> NDArray[np.float64]:
        n_channels, _, m = self.features.shape
        logits = theta[: n_channels * m].reshape(n_channels, m)
        e = np.exp(logits - logits.max(axis=1, keepdims=True))
        return e / e.sum(axis=1, keepdims=True)

    def unpack(self, theta: NDArray) -> tuple[NDArray, float, float]:
        """The weights ``(c, m)`` (a softmax of the logits, at least
        :data:`MIN_DIRECT_WEIGHT` on r = 0) and the creep's β and τ of a parameter vector
        (logits, then β and log τ with creep)."""
        weights = (1.0 - MIN_DIRECT_WEIGHT) * self._softmax(theta)
        weights[:, 0] += MIN_DIRECT_WEIGHT
        if self.dt_s is None:
            return weights, 0.0, 1.0
        return weights, float(theta[-2]), float(np.exp(theta[-1]))

    def fit(
        self, rows: NDArray, start: NDArray | None = None
    ) -> tuple[tuple[NDArray, float, float], NDArray]:
        """The weights ``(c, m)`` and (with a ``dt_s``) the creep's β and τ that minimise
        the error on ``rows``, searched together (plays of wide thresholds otherwise
        stand in for the creep), and the parameter vector they came from (``start``:
        one to begin from)."""
        n_channels, _, m = self.features.shape
        creep = self.dt_s is not None
        if start is None:
            start = np.zeros(n_channels * m)
            start.reshape(n_channels, m)[:, 0] = 2.0  # a start with weight on every play
            if creep:  # and a little creep of 2 s
                start = np.concatenate([start, [0.1, np.log(2.0)]])
        bounds = [(None, None)] * (n_channels * m)
        if creep:
            bounds += [(0.0, MAX_CREEP_FRACTION), tuple(np.log(CREEP_TIME_CONSTANTS_S))]
        best = minimize(
            self.error_and_gradient,
            start,
            args=(rows,),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options=SEARCH_TOLERANCES,
        )
        return self.unpack(best.x), best.x
