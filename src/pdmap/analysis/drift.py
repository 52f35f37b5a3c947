"""An online alarm that the robot no longer matches its map (the drift signal of notebook 06)."""

from __future__ import annotations

from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.som import SOM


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
