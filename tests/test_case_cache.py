"""Scored cases reused from disk only for the very computation that made them."""

import json

import numpy as np
import pytest

from pdmap.analysis import case_cache, experiments
from pdmap.analysis.evaluation import METHOD_NAMES, Case


@pytest.fixture
def data():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 100, (120, 2))
    q = np.column_stack([120 + 0.2 * p.sum(axis=1), 1e-4 * (p[:, 0] - p[:, 1])])
    X = np.column_stack([p, q])
    return {"r": {"X": X, "pressures": p[:20], "states": q[:20], "segment": None}}


@pytest.fixture
def counted(monkeypatch):
    calls = []
    scorer = experiments.run_case

    def run_case(case, data):
        calls.append(case)
        return scorer(case, data)

    monkeypatch.setattr(experiments, "run_case", run_case)
    return calls


CASES = [Case("r", METHOD_NAMES[1], seed, lattice=5) for seed in (0, 1)]


def test_a_second_run_reuses_every_row_exactly(tmp_path, data, counted):
    first = experiments.run_cases(CASES, data, workers=1, cache=tmp_path)
    assert len(counted) == 2
    second = experiments.run_cases(CASES, data, workers=1, cache=tmp_path)
    assert len(counted) == 2  # nothing scored again
    np.testing.assert_equal(second, first)  # NaN for NaN
    assert first[0]["heldout_p_rms_p1"] > 0


def test_other_data_or_another_case_is_scored_anew(tmp_path, data, counted):
    experiments.run_cases(CASES, data, workers=1, cache=tmp_path)
    moved = {"r": {**data["r"], "pressures": data["r"]["pressures"] + 1.0}}
    experiments.run_cases(CASES, moved, workers=1, cache=tmp_path)
    assert len(counted) == 4
    experiments.run_cases(
        [Case("r", METHOD_NAMES[1], 2, lattice=5)], data, workers=1, cache=tmp_path
    )
    assert len(counted) == 5


def test_an_unreadable_row_is_scored_again_and_older_code_is_removed(tmp_path, data, counted):
    experiments.run_cases(CASES[:1], data, workers=1, cache=tmp_path)
    (stored,) = (tmp_path / case_cache.code_version()).glob("*.json")
    stored.write_text("{not json")
    stale = tmp_path / "0123456789abcdef"
    stale.mkdir()
    (stale / "old.json").write_text(json.dumps({"method": "old"}))
    rows = experiments.run_cases(CASES[:1], data, workers=1, cache=tmp_path)
    assert len(counted) == 2
    np.testing.assert_equal(json.loads(stored.read_text()), rows[0])
    assert not stale.exists()


def test_a_folder_of_cases_shared_with_other_files_keeps_them(tmp_path):
    """A user's cases_dir may hold other things: only this module's old rows go."""
    notes = tmp_path / "my_thesis"
    notes.mkdir()
    (notes / "chapter1.tex").write_text("kept")
    mine = tmp_path / "fedcba9876543210"  # a version's name, but not only rows in it
    mine.mkdir()
    (mine / "draft.txt").write_text("kept too")
    (tmp_path / "results.csv").write_text("a,b\n")
    stale = tmp_path / "0123456789abcdef"
    stale.mkdir()
    (stale / "old.json").write_text("{}")
    case_cache.store(tmp_path, "k" * 64, {"method": "new"})
    assert (notes / "chapter1.tex").read_text() == "kept"
    assert (mine / "draft.txt").read_text() == "kept too"
    assert (tmp_path / "results.csv").exists()
    assert not stale.exists()
    assert case_cache.load(tmp_path, "k" * 64) == {"method": "new"}


def test_a_folder_that_cannot_keep_rows_warns_once_and_scores_all_the_same(tmp_path, data, counted):
    blocked = tmp_path / "a_file"
    blocked.write_text("not a folder")
    with pytest.warns(UserWarning, match="cannot be kept") as caught:
        rows = experiments.run_cases(CASES[:2], data, workers=1, cache=blocked)
    assert len(caught) == 1
    assert len(rows) == len(counted) == 2
    assert blocked.read_text() == "not a folder"


def test_keys_follow_every_input():
    a = np.arange(6.0).reshape(3, 2)
    assert case_cache.key(a) == case_cache.key(a.copy())
    assert case_cache.key(a) != case_cache.key(a + 1e-12)
    assert case_cache.key(a) != case_cache.key(a.astype(np.float32))
    assert case_cache.key(CASES[0]) != case_cache.key(CASES[1])
    with pytest.raises(TypeError, match="cannot key a case on a"):
        case_cache.key(object())


def test_cases_scored_in_a_pool_are_reused_in_order(tmp_path, data):
    first = experiments.run_cases(CASES, data, workers=2, cache=tmp_path)
    again = experiments.run_cases(CASES[::-1], data, workers=2, cache=tmp_path)
    np.testing.assert_equal(again, first[::-1])
    assert [row["seed"] for row in first] == [0, 1]


def test_cases_that_score_the_same_computation_are_scored_once(tmp_path, data, counted):
    polynomial = METHOD_NAMES[6]  # a baseline: no lattice
    cases = [
        Case("r", polynomial, 0, lattice=5),
        Case("r", polynomial, 0, lattice=9, minisom_epochs=3),  # neither changes its score
        Case("r", METHOD_NAMES[1], 0, lattice=5, n_samples=120),  # all 120 rows: no subset
        Case("r", METHOD_NAMES[1], 0, lattice=5),
        Case("r", METHOD_NAMES[1], 0, lattice=6),  # a map of another size
    ]
    rows = experiments.run_cases(cases, data, workers=1)
    assert [c.lattice for c in counted] == [5, 5, 6]
    assert [row["lattice"] for row in rows] == [5, 9, 5, 5, 6]  # each row under its own case
    assert rows[0]["heldout_p_rms_p1"] == rows[1]["heldout_p_rms_p1"]
    assert rows[2]["heldout_p_rms_p1"] == rows[3]["heldout_p_rms_p1"]
    assert rows[3]["heldout_p_rms_p1"] != rows[4]["heldout_p_rms_p1"]
    # from the cache, a baseline asked at another lattice is not scored again either
    experiments.run_cases(cases[:1], data, workers=1, cache=tmp_path)
    again = experiments.run_cases(
        [Case("r", polynomial, 0, lattice=30)], data, workers=1, cache=tmp_path
    )
    assert len(counted) == 4
    assert again[0]["lattice"] == 30
    assert again[0]["heldout_p_rms_p1"] == rows[0]["heldout_p_rms_p1"]


def test_maps_of_one_training_set_seed_and_lattice_are_scored_in_one_batch(data):
    from pdmap.analysis.evaluation import MINISOM_NAME
    from pdmap.som import estimator, memory, smoothing

    sharing = experiments.SHARING_METHODS  # the four maps and the polynomial behind the memory
    cases = [
        *(Case("r", method, seed, lattice=5) for seed in (0, 1) for method in sharing),
        Case("r", METHOD_NAMES[6], 0, lattice=5),  # a baseline: alone
        Case("r", sharing[0], 0, lattice=6),  # another lattice
        Case("q", sharing[1], 0, lattice=5),  # another robot
        Case("r", MINISOM_NAME, 0, lattice=5),  # the costliest: first
    ]
    assert experiments.batches(list(range(len(cases))), cases) == [
        [13],
        [0, 1, 2, 3, 4],
        [5, 6, 7, 8, 9],
        [10],
        [11],
        [12],
    ]
    # a batch scores each of its cases as a case of its own, fitted afresh, would
    alone = []
    for case in cases[:5]:
        estimator._TRAINED.clear()
        smoothing._CHOSEN.clear()
        memory._FITTED.clear()
        alone += experiments.run_cases([case], data, workers=1)
    pooled = experiments.run_cases(cases[:5], data, workers=2)
    np.testing.assert_equal(pooled, alone)
    assert len({row["heldout_p_rms_p1"] for row in alone}) > 1  # five predictors, five scores
