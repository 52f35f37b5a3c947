"""SciPy's RBF interpolant for many smoothings at once: the tuned RBF's cross-validation.

``scipy.interpolate.RBFInterpolator(y, d, kernel, epsilon, smoothing)`` solves the
saddle-point system

    [K + s I   P] [a]   [d]
    [Pᵀ        0] [b] = [0]

with K_ij = φ(ε ‖y_i − y_j‖), P the monomials up to the kernel's default degree of
the points shifted and scaled into [-1, 1], and s the smoothing; it predicts
f(x) = Σ_i a_i φ(ε ‖x − y_i‖) + Σ_k b_k p_k(x). It builds and LU-factorises the
whole system for each smoothing. The cross-validation of
:data:`pdmap.analysis.baselines.RBF` tries five smoothings per kernel and ε on each
fold, so here the system is reduced once per training set, kernel and ε: with
P = Q [R; 0] (Householder QR, Q orthogonal) and a = Q [0; a₂] (which satisfies
Pᵀa = 0), the system becomes

    (S₂₂ + s I) a₂ = c₂,    R b = c₁ − S₁₂ a₂,    S = Qᵀ K Q,  c = Qᵀ d,

and each smoothing costs one Cholesky factorisation of S₂₂ + s I (definite: every
kernel SciPy offers is conditionally positive definite of the order its degree
makes up for), a quarter of the LU's work. The solution is the same to rounding;
the tuned RBF's final fit is SciPy's own.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from itertools import product

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import LinAlgError, cho_factor, cho_solve, qr, solve, solve_triangular
from scipy.linalg.lapack import dormqr
from scipy.spatial.distance import cdist

#: φ(r) of each kernel, with SciPy's signs.
KERNELS: dict[str, Callable[[NDArray], NDArray]] = {
    "thin_plate_spline": lambda r: np.where(r > 0, r**2 * np.log(np.where(r > 0, r, 1.0)), 0.0),
    "cubic": lambda r: r**3,
    "quintic": lambda r: -(r**5),
    "multiquadric": lambda r: -np.sqrt(r**2 + 1.0),
    "gaussian": lambda r: np.exp(-(r**2)),
}
#: The polynomial degree SciPy adds by default: the kernel's minimum, at least 0.
DEGREES = {"thin_plate_spline": 1, "cubic": 1, "quintic": 2, "multiquadric": 0, "gaussian": 0}
#: Kernels without a shape parameter (ε is 1).
SCALE_INVARIANT = ("thin_plate_spline", "cubic", "quintic")


def monomial_powers(ndim: int, degree: int) -> NDArray[np.int64]:
    """The exponents ``(m, ndim)`` of every monomial of total degree at most ``degree``."""
    powers = [p for p in product(range(degree + 1), repeat=ndim) if sum(p) <= degree]
    return np.array(sorted(powers, key=lambda p: (sum(p), [-e for e in p])), dtype=np.int64)


@dataclass(frozen=True)
class KernelRows:
    """The rows [φ(ε ‖x − y_1‖) … φ(ε ‖x − y_n‖), p_1(x) … p_m(x)] of queries x: what
    the interpolant's coefficients multiply (small: the points and the monomials' scaling)."""

    points: NDArray  # the training points y_i
    phi: Callable[[NDArray], NDArray]
    epsilon: float
    powers: NDArray  # (m, d) exponents of the monomials
    shift: NDArray
    scale: NDArray

    def monomials(self, x: NDArray) -> NDArray:
        scaled = (x - self.shift) / self.scale
        return np.prod(scaled[:, None, :] ** self.powers[None], axis=2)

    def __call__(self, x: NDArray) -> NDArray:
        distances = cdist(x * self.epsilon, self.points * self.epsilon)
        return np.hstack([self.phi(distances), self.monomials(x)])


class RbfSystem:
    """One training set's RBF system for one kernel and ε, reduced for any smoothing.

    Its predictors keep only the coefficients and the small :class:`KernelRows`; the
    reduced system (about 8 n² bytes) lives as long as the system itself.
    """

    def __init__(self, points: NDArray, values: NDArray, kernel: str, epsilon: float | None = None):
        if kernel not in KERNELS:
            raise ValueError(f"kernel must be one of {sorted(KERNELS)}, got {kernel!r}")
        if epsilon is None:
            if kernel not in SCALE_INVARIANT:
                raise ValueError(f"the {kernel} kernel needs an epsilon")
            epsilon = 1.0
        points = np.asarray(points, dtype=float)
        values = np.asarray(values, dtype=float).reshape(len(points), -1)
        finite = np.isfinite(points).all(axis=1) & np.isfinite(values).all(axis=1)
        if not finite.all():
            row = int(np.argmin(finite))
            raise ValueError(f"RBF training row {row} is not finite: {points[row]}, {values[row]}")
        low, high = points.min(axis=0), points.max(axis=0)
        self.rows = KernelRows(
            points,
            KERNELS[kernel],
            float(epsilon),
            monomial_powers(points.shape[1], DEGREES[kernel]),
            (high + low) / 2,
            np.where(high > low, (high - low) / 2, 1.0),
        )
        m = len(self.rows.powers)
        if m > len(points):
            raise ValueError(f"at least {m} points are needed for the {kernel} kernel's monomials")
        scaled = points * self.rows.epsilon
        kernel_matrix = self.rows.phi(cdist(scaled, scaled))
        factored, self.tau = qr(self.rows.monomials(points), mode="raw")[0]
        self.reflectors, self.r = factored, np.triu(factored[:m])
        reduced = self._apply_q(self._apply_q(kernel_matrix, "L", "T"), "R", "N")
        self.s22, self.s12 = reduced[m:, m:], reduced[:m, m:]
        self.c = self._apply_q(values, "L", "T")
        self._query: tuple[bytes, NDArray] | None = None

    def _apply_q(self, c: NDArray, side: str, trans: str) -> NDArray:
        """Q c, Qᵀ c (``side`` "L") or c Q (``side`` "R", ``trans`` "N") by LAPACK's dormqr."""
        c = np.asfortranarray(c)
        _, work, _ = dormqr(side, trans, self.reflectors, self.tau, c, -1)
        out, _, info = dormqr(side, trans, self.reflectors, self.tau, c, max(1, int(work[0])))
        if info != 0:
            raise LinAlgError(f"dormqr failed (info {info})")
        return out

    def _reduced(self, smoothing: float) -> NDArray:
        """S₂₂ + s I, in Fortran order: LAPACK factorises it in place (a C-ordered copy is
        copied once more on the way in)."""
        system = self.s22.copy(order="F")
        system.flat[:: len(system) + 1] += smoothing
        return system

    def coefficients(self, smoothing: float) -> tuple[NDArray, NDArray]:
        """(a, b): the kernel and monomial coefficients for ``smoothing``."""
        m = len(self.rows.powers)
        try:
            factor = cho_factor(
                self._reduced(smoothing), lower=True, overwrite_a=True, check_finite=False
            )
            a2 = cho_solve(factor, self.c[m:], check_finite=False)
        except LinAlgError:  # not definite to rounding (no smoothing, a flat kernel)
            a2 = solve(self._reduced(smoothing), self.c[m:], assume_a="sym", check_finite=False)
        b = solve_triangular(self.r, self.c[:m] - self.s12 @ a2, check_finite=False)
        a = self._apply_q(np.vstack([np.zeros((m, a2.shape[1])), a2]), "L", "N")
        return a, b

    def predictor(self, smoothing: float) -> Callable[[NDArray], NDArray]:
        """f(x) for ``smoothing``, ``(n, outputs)``. While the system lives, the last query's
        rows are kept with it (the cross-validation asks every smoothing for the same
        held-out rows); the predictor holds the system only weakly."""
        coefficients = np.vstack(self.coefficients(smoothing))
        rows, system = self.rows, weakref.ref(self)

        def predict(x: NDArray) -> NDArray:
            x = np.ascontiguousarray(x, dtype=float)
            key = x.tobytes() + bytes(str(x.shape), "ascii")
            owner = system()
            if owner is None:
                return rows(x) @ coefficients
            if owner._query is None or owner._query[0] != key:
                owner._query = (key, rows(x))
            return owner._query[1] @ coefficients

        return predict
