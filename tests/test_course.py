"""The lecturer's pack in course/: solutions pass the autograder, templates and wrong
solutions fail it, and course/README.md names every notebook and only files that exist."""

import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
COURSE = ROOT / "course"
TEMPLATES = sorted((COURSE / "assignments").glob("week*_*.py"))


def _load_checker():
    spec = importlib.util.spec_from_file_location("course_check", COURSE / "check.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


check = _load_checker()


def week_of(path: Path) -> str:
    return path.name.split("_")[0]


def failed(results) -> set[str]:
    return {r.name for r in results if not r.passed}


def test_every_week_has_a_template_a_solution_and_checks():
    solutions = sorted((COURSE / "solutions").glob("week*_*.py"))
    assert [p.name for p in TEMPLATES] == [p.name for p in solutions]
    assert (
        [week_of(p) for p in TEMPLATES]
        == sorted(check.WEEKS)
        == ["week1", "week2", "week3", "week4"]
    )
    assert all(check.CHECKS[week] for week in check.WEEKS)


@pytest.mark.parametrize("template", TEMPLATES, ids=lambda p: p.stem)
def test_the_worked_solution_passes_every_check(template):
    results = check.grade(week_of(template), COURSE / "solutions" / template.name)
    assert len(results) == len(check.CHECKS[week_of(template)])
    assert all(r.passed for r in results), [(r.name, r.detail) for r in results if not r.passed]


@pytest.mark.parametrize("template", TEMPLATES, ids=lambda p: p.stem)
def test_the_untouched_template_fails_every_check(template):
    results = check.grade(week_of(template), template)
    assert len(results) == len(check.CHECKS[week_of(template)])
    assert not any(r.passed for r in results)
    assert all("NotImplementedError" in r.detail for r in results)


# -- wrong solutions: each a real mistake, each caught by the checks it concerns ----------
def _wide_neighbourhood(positions, winner_index, sigma):
    """Equation 6 with the width off by a factor √2: exp(-d² / σ²), the 2 forgotten."""
    squared = np.sum((positions - positions[winner_index]) ** 2, axis=1)
    return np.exp(-squared / sigma**2)


def _decay_before_update(solution):
    """train_online that decays σ and γ before a sample's update instead of after it."""

    def train_online(
        scaled, weights, shape, epochs, sigma, sigma_final, gamma, gamma_final, eta=None, rng=None
    ):
        w, positions = np.array(weights, dtype=float), solution.lattice_positions(shape)
        eta = solution.time_constant_for(epochs * len(scaled)) if eta is None else eta
        for _ in range(epochs):
            order = np.arange(len(scaled)) if rng is None else rng.permutation(len(scaled))
            for k in order:
                sigma = solution.decay(sigma, sigma_final, eta)
                gamma = solution.decay(gamma, gamma_final, eta)
                h = solution.neighbourhood(positions, solution.winner(w, scaled[k]), sigma)
                w = solution.update(w, scaled[k], h, gamma)
        return w, sigma, gamma

    return train_online


def _physical_bmu(weights, offset, scale, rows):
    """complete_bmu that finds the best-matching unit in physical units (κ then counts for nothing)."""
    codebook = offset + scale * weights
    out = rows.copy()
    for n, row in enumerate(rows):
        unknown = np.isnan(row)
        if unknown.any():
            i = np.argmin(np.sum((codebook[:, ~unknown] - row[~unknown]) ** 2, axis=1))
            out[n, unknown] = codebook[i, unknown]
    return out


def _summed_umatrix(solution):
    def umatrix(weights, diagonal=False):
        rows, cols, _ = weights.shape
        return np.array(
            [
                [
                    sum(
                        np.linalg.norm(weights[r, c] - weights[a, b])
                        for a, b in solution.neighbours(r, c, rows, cols, diagonal)
                    )
                    for c in range(cols)
                ]
                for r in range(rows)
            ]
        )

    return umatrix


def _edge_only_te(weights, scaled, shape):
    """TE that counts diagonal neighbours as apart."""
    d = np.linalg.norm(scaled[:, None, :] - weights[None, :, :], axis=2)
    best = np.argsort(d, axis=1)[:, :2]
    a, b = (np.array(np.unravel_index(best[:, i], shape)).T for i in (0, 1))
    return float(np.mean(np.abs(a - b).sum(axis=1) > 1))


def _undamped(solution):
    """damped_step with μ = 0 whatever it is given: a plain Gauss-Newton step."""
    right = solution.damped_step

    def damped_step(jacobian, target, measured, p_scale, q_scale, damping):  # noqa: ARG001
        return right(jacobian, target, measured, p_scale, q_scale, 0.0)

    return damped_step


def _unlimited(solution):
    """next_pressures that forgets to limit the step to max_step_kpa."""
    right = solution.next_pressures

    def next_pressures(
        pressures,
        jacobian,
        target,
        measured,
        p_scale,
        q_scale,
        damping,
        gain,
        max_step_kpa,  # noqa: ARG001 (the mistake: it is ignored)
        max_pressure_kpa,
    ):
        return right(
            pressures,
            jacobian,
            target,
            measured,
            p_scale,
            q_scale,
            damping,
            gain,
            np.inf,
            max_pressure_kpa,
        )

    return next_pressures


def _doubled_eta(solution):
    """time_constant_for off by a factor 2 (the schedule ends halfway)."""
    right = solution.time_constant_for
    return lambda n_steps, final_gap=0.01: 2.0 * right(n_steps, final_gap)


def _rotated_chambers(solution):
    """Equation 2 with cos(ψ + φ_i): chambers 2 and 3 swapped."""
    angles = solution.CHAMBER_ANGLES

    def chamber_lengths(length, curvature, direction, offset):
        lam, kappa, psi = (
            np.asarray(v, dtype=float)[..., None] for v in (length, curvature, direction)
        )
        return lam * (1.0 - kappa * offset * np.cos(psi + angles))

    return chamber_lengths


TRAINING = {
    "train_online (3 nodes, data order)",
    "train_online (3 nodes, shuffled)",
    "train_online (2x3 lattice, given η)",
}
MISTAKES = [
    (
        "week1",
        "planar_curvature",
        lambda _: lambda k, psi: np.asarray(k) * np.cos(psi),
        {"planar_curvature"},
    ),
    ("week1", "chamber_lengths", _rotated_chambers, {"chamber_lengths"}),
    ("week2", "neighbourhood", lambda _: _wide_neighbourhood, {"neighbourhood"} | TRAINING),
    ("week2", "train_online", _decay_before_update, TRAINING),
    (
        "week2",
        "time_constant_for",
        _doubled_eta,
        {
            "time_constant_for",
            "train_online (3 nodes, data order)",
            "train_online (3 nodes, shuffled)",
        },
    ),
    (
        "week3",
        "complete_bmu",
        lambda _: _physical_bmu,
        {
            "complete_bmu (pressures of target shapes)",
            "complete_bmu (any pattern of known columns)",
        },
    ),
    (
        "week3",
        "umatrix",
        _summed_umatrix,
        {"umatrix (4 edge neighbours)", "umatrix (8 neighbours)"},
    ),
    ("week3", "topographic_error", lambda _: _edge_only_te, {"topographic_error"}),
    ("week4", "damped_step", _undamped, {"damped_step", "next_pressures"}),
    ("week4", "next_pressures", _unlimited, {"next_pressures"}),
]


@pytest.mark.parametrize(
    ("week", "name", "make", "caught"), MISTAKES, ids=[f"{w}-{n}" for w, n, _, _ in MISTAKES]
)
def test_a_wrong_solution_fails_exactly_the_checks_it_concerns(
    monkeypatch, week, name, make, caught
):
    solution = check.load(next((COURSE / "solutions").glob(f"{week}_*.py")))
    monkeypatch.setattr(solution, name, make(solution))
    results = check.run(week, solution)
    assert failed(results) == caught, [(r.name, r.detail) for r in results]


def test_a_file_that_imports_pdmap_fails(tmp_path):
    cheat = tmp_path / "cheat.py"
    cheat.write_text("from pdmap.physics.kinematics import chamber_lengths, backbone\n")
    results = check.grade("week1", cheat)
    assert [r.passed for r in results] == [False]
    assert "pdmap" in results[0].detail


def test_the_command_line_passes_a_solution_and_fails_a_template():
    def run(*args):
        return subprocess.run(
            [sys.executable, "course/check.py", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )

    good = run("week1", "course/solutions/week1_kinematics.py")
    assert good.returncode == 0, good.stdout + good.stderr
    assert "FAIL" not in good.stdout
    assert good.stdout.count("PASS") == len(check.CHECKS["week1"])
    bad = run("week4", "course/assignments/week4_control_step.py")
    assert bad.returncode == 1
    assert bad.stdout.count("FAIL") == len(check.CHECKS["week4"])
    assert run("week9", "course/assignments/week4_control_step.py").returncode == 2


# -- the README ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def readme():
    return (COURSE / "README.md").read_text(encoding="utf-8")


@pytest.mark.parametrize(
    "notebook", sorted((ROOT / "notebooks").glob("*.ipynb")), ids=lambda p: p.stem
)
def test_the_course_readme_lists_every_notebook(readme, notebook):
    assert notebook.name in readme


def test_every_file_the_readme_mentions_exists(readme):
    """Paths from the repository root (course/..., notebooks/..., src/..., tests/...), and
    assignments/... or solutions/... inside course/; every template and solution named."""
    mentioned = set(re.findall(r"(?<![\w/.])(?:course|notebooks|src|tests)/[\w/.-]*\w", readme))
    mentioned |= {
        f"course/{m}"
        for m in re.findall(r"(?<![\w/.])(?:assignments|solutions)/[\w/.-]*\w", readme)
    }
    assert any(m.endswith(".py") for m in mentioned), "the README names no course file"
    missing = sorted(m for m in mentioned if not (ROOT / m).exists())
    assert not missing
    for template in TEMPLATES:
        assert f"assignments/{template.name}" in readme
        assert f"solutions/{template.name}" in readme


def test_the_course_points_at_nothing_outside_the_repository():
    for path in [COURSE / "README.md", *COURSE.rglob("*.py")]:
        text = path.read_text(encoding="utf-8")
        assert "../" not in text, path
        assert not re.search(r"(?<![\w.])~/|/home/|/Users/", text), path
