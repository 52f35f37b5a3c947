"""Results kept in memory by their inputs' bytes: computed once, recomputed for any other input."""

import numpy as np
import pytest

from pdmap.kept import Kept


def test_a_result_is_computed_once_for_the_same_setting_and_bytes():
    kept, made = Kept(3), []

    def make(value):
        made.append(value)
        return value

    x = np.arange(6.0).reshape(2, 3)
    assert kept.get(("a",), (x,), lambda: make(1)) == 1
    assert kept.get(("a",), (x.copy(),), lambda: make(2)) == 1  # equal bytes: the kept one
    assert kept.get(("b",), (x,), lambda: make(3)) == 3  # another setting
    assert kept.get(("a",), (x.reshape(3, 2),), lambda: make(4)) == 4  # another shape
    assert kept.get(("a",), (x.astype(np.float32),), lambda: make(5)) == 5  # another type
    assert made == [1, 3, 4, 5]


def test_the_oldest_is_dropped_beyond_its_size():
    kept, x = Kept(2), np.zeros(3)
    for value in (1, 2, 3):
        kept.get((value,), (x,), lambda value=value: value)
    assert kept.get((1,), (x,), lambda: "again") == "again"  # the oldest went
    assert kept.get((3,), (x,), lambda: "again") == 3
    kept.clear()
    assert kept.get((3,), (x,), lambda: "cleared") == "cleared"


def test_a_store_holds_at_least_one_result():
    with pytest.raises(ValueError, match="size must be at least 1"):
        Kept(0)


def test_arrays_of_objects_are_never_keyed_by_their_addresses():
    kept, made = Kept(3), []
    ids = np.array(["run a", 1, 2.5], dtype=object)
    for _ in range(2):
        kept.get(("x",), (np.zeros(2), ids), lambda: made.append(1))
    assert made == [1, 1]  # computed each time: an object array's bytes are pointers


def test_forget_all_empties_every_store_of_the_process():
    from pdmap import SOM
    from pdmap import kept as kept_module
    from pdmap.som import estimator

    first, second, x = Kept(2), Kept(3), np.zeros(3)
    first.get(("a",), (x,), lambda: 1)
    second.get(("b",), (x,), lambda: 2)
    data = np.random.default_rng(0).uniform(size=(20, 3))
    SOM(3, 3, seed=0, smoothing=0.0).fit(data, epochs=2, progress=False)  # the package's own
    assert len(estimator._TRAINED._results) >= 1
    kept_module.forget_all()
    assert first.get(("a",), (x,), lambda: "computed") == "computed"
    assert second.get(("b",), (x,), lambda: "computed") == "computed"
    assert not estimator._TRAINED._results
