"""The benchmarks' timing (benchmarks/timing.py): each repeat computes what it times."""

import importlib.util
import sys

import numpy as np
import pytest

from pdmap import SOM
from pdmap._repo import paths
from pdmap.som import estimator

_spec = importlib.util.spec_from_file_location("timing", paths.ROOT / "benchmarks" / "timing.py")
timing = sys.modules.setdefault("timing", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(timing)


def test_every_repeat_trains_the_map_again(monkeypatch):
    trained = []
    original = estimator.SOM._train_kept

    def counting(self, *args, **kwargs):
        trained.append(len(estimator._TRAINED._results))  # what the store held before
        return original(self, *args, **kwargs)

    monkeypatch.setattr(estimator.SOM, "_train_kept", counting)
    data = np.random.default_rng(0).uniform(size=(30, 3))
    fit = lambda: SOM(4, 4, seed=0, smoothing=0.0).fit(data, epochs=2, progress=False)
    fit()  # kept in the process now
    result = timing.timed(fit, 3)
    assert trained == [0, 0, 0, 0], "a repeat found the training kept"
    assert len(result.wall_s) == len(result.cpu_s) == 3
    assert result.best <= result.median
    np.testing.assert_array_equal(result.result.weights_, fit().weights_)


def test_a_timing_needs_a_repeat():
    with pytest.raises(ValueError, match="repeats must be at least 1"):
        timing.timed(lambda: None, 0)
