"""Notebooks 06 and 07 on a lab's dataset: what recorded data alone can show, and what it cannot.

A dataset with no simulator behind it (a lab's, given as ``-p dataset`` alone, or
with the recording of a lab rig) has no ground truth but what was measured, and
no robot to move. Of notebook 06 (recalibration) and 07 (control) this runs what
needs neither, on data of any schema (any pressures, any measured shape):

* training the map on the lab's data, and the drift alarm over its recorded runs
  in the order they were recorded (:func:`chronological_roles`,
  :func:`drift_over_runs`): the map learns the earliest runs, the alarm's threshold
  comes from the runs after them, and every later run is watched;
* the map's control-step predictions checked against held-out whole runs
  (:func:`control_steps`): the feedforward (pressures for a shape), the forward
  model and its local Jacobian (how a pressure change moves the shape), and the
  damped least-squares correction, each against what the robot did.

What needs a simulator's ground truth or a live robot (a simulated change of the
robot, recalibration scored on it, closed-loop reaching, tracking) is skipped with a
message (:func:`skip`): a lab's data are never scored against pdmap's simulated robot.
"""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.datasets import Dataset
from pdmap.acquisition.folds import held_out_runs
from pdmap.acquisition.schema import PLANAR, Schema
from pdmap.analysis.drift import DriftDetector
from pdmap.analysis.metrics import percent_of_range, training_span
from pdmap.control import damped_step, step_jacobian
from pdmap.som import SOM
from pdmap.som.memory import DEFAULT_SAMPLE_INTERVAL_S

#: What a skipped step needs, in words (:func:`skip`).
NEEDS_SIMULATOR = "a simulator's ground truth"
NEEDS_ROBOT = "a live robot (or the simulated rig)"
#: Roles of a dataset's rows in :func:`chronological_roles`, in recorded order.
ROLES = ("training", "validation", "watched")
#: Pressure changes smaller than this (% of the pressure ranges, Euclidean) are not control
#: steps: at rest the shape changes only by noise, and a step's direction means nothing.
MIN_STEP_PCT = 2.0


def rig_behind(recording: str | Path | None) -> dict[str, Any]:
    """What made a dataset: the rig description of its recording (``recording.json``'s
    ``rig``), or ``{"kind": "dataset without a recording"}`` for a dataset given without one
    (``recording`` None). Only ``"kind": "simulated"`` has a simulator behind it."""
    if recording is None:
        return {"kind": "dataset without a recording"}
    meta_file = Path(recording) / "recording.json"
    try:
        rig = json.loads(meta_file.read_text(encoding="utf-8"))["rig"]
    except FileNotFoundError:
        raise FileNotFoundError(f"{meta_file}: no recording here (recording.json)") from None
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{meta_file}: no rig description ({error})") from None
    if not isinstance(rig, dict):
        raise ValueError(f"{meta_file}: the rig description is not an object")  # noqa: TRY004 (a bad file, as above)
    return rig


def require_planar(data: Dataset, source: str | Path, what: str) -> Dataset:
    """``data`` if it holds the planar columns, else a ValueError naming ``source`` and ``what``
    needs them."""
    if data.schema.names != PLANAR.names:
        raise ValueError(
            f"{source}: {what} needs the planar columns {list(PLANAR.names)}; the dataset has "
            f"{list(data.schema.names)} (a dataset without a simulated recording runs the "
            "steps that need no simulator: give -p dataset alone)"
        )
    return data


def skip(step: str, needs: str) -> str:
    """Print (and return) that ``step`` is skipped on a recorded dataset because it ``needs``
    what the dataset does not have."""
    message = (
        f"skipped on this dataset: {step}: it needs {needs}, and no simulator is behind "
        "the data (a lab's data are never scored against pdmap's simulated robot)"
    )
    print(message)
    return message


def sample_interval_s(data: Dataset) -> float:
    """The dataset's sample interval [s]: the median time step within its runs, or the
    memory's default (:data:`pdmap.som.memory.DEFAULT_SAMPLE_INTERVAL_S`) where the times
    are unknown."""
    same_run = data.run_id[1:] == data.run_id[:-1]
    steps = np.diff(data.time_s)[same_run]
    steps = steps[np.isfinite(steps) & (steps > 0)]
    return float(np.median(steps)) if steps.size else DEFAULT_SAMPLE_INTERVAL_S


def fit_map(som: SOM, data: Dataset, rows: ArrayLike) -> SOM:
    """``som`` fitted on the dataset's ``rows`` (a mask), its columns named by the schema
    and the rows given as recorded (runs, in time order, :func:`sample_interval_s` apart),
    so that the default read-out's memory (:mod:`pdmap.som.memory`) sees them as they
    came; returns the fitted map."""
    rows = np.asarray(rows, dtype=bool)
    return som.fit(
        data.X[rows],
        feature_names=list(data.schema.names),
        series=data.run_id[rows],
        sample_interval_s=sample_interval_s(data),
    )


def shape_and_pressures(schema: Schema) -> tuple[list[int], list[int]]:
    """Where a schema keeps its pressures and its shape; a ValueError if either is missing."""
    pressures, shape = schema.index(schema.pressures), schema.index(schema.shape)
    if not pressures or not shape:
        raise ValueError(
            f"schema {schema.name!r} {list(schema.names)} needs at least one pressure and one "
            "shape column to map one onto the other"
        )
    return pressures, shape


def run_order(run_id: ArrayLike) -> NDArray[np.int64]:
    """The run ids in the order the runs were recorded (first appearance in the rows)."""
    runs = np.asarray(run_id)
    _, first = np.unique(runs, return_index=True)
    return runs[np.sort(first)]


def chronological_roles(
    run_id: ArrayLike, train_share: float = 0.6, validation_share: float = 0.2
) -> NDArray[np.str_]:
    """The role of each row, ``(n,)``: ``"training"``, ``"validation"`` or ``"watched"``, in
    recorded order (the rows of a dataset are in the order they were recorded).

    With three or more runs, whole runs: the earliest runs, as near ``train_share`` of the
    rows as whole runs come (at least one run), train the map; the next runs, as near
    ``validation_share`` (at least one), calibrate the drift alarm; every later run (at
    least one) is watched. With one or two runs, contiguous blocks of rows of those shares,
    in order.
    """
    runs = np.asarray(run_id)
    if runs.ndim != 1 or len(runs) < 3:
        raise ValueError(f"need a run id per row for at least 3 rows, got shape {runs.shape}")
    checks.positive("train_share", train_share)
    checks.positive("validation_share", validation_share)
    if train_share + validation_share >= 1:
        raise ValueError(
            f"train_share + validation_share must leave rows to watch, got "
            f"{train_share} + {validation_share}"
        )
    n = len(runs)
    roles = np.full(n, "watched", dtype="<U10")
    order = run_order(runs)
    if len(order) >= 3:
        # rows up to the end of each run, in recorded order; a cut after run k keeps runs 0..k
        ends = np.cumsum([np.sum(runs == r) for r in order])
        train_end = _nearest(ends, train_share * n, 0, len(order) - 3)
        validation_end = _nearest(
            ends, (train_share + validation_share) * n, train_end + 1, len(order) - 2
        )
        roles[np.isin(runs, order[: train_end + 1])] = "training"
        roles[np.isin(runs, order[train_end + 1 : validation_end + 1])] = "validation"
        return roles
    edges = np.round(np.array([train_share, train_share + validation_share]) * n).astype(int)
    edges[0] = min(max(edges[0], 1), n - 2)
    edges[1] = min(max(edges[1], edges[0] + 1), n - 1)
    roles[: edges[0]] = "training"
    roles[edges[0] : edges[1]] = "validation"
    return roles


def _nearest(ends: NDArray, goal: float, low: int, high: int) -> int:
    """The run (index in recorded order, within ``low .. high``) whose end lies nearest ``goal``
    rows (the earlier run on a tie)."""
    candidates = np.arange(low, high + 1)
    return int(candidates[np.argmin(np.abs(ends[candidates] - goal))])


@dataclass(frozen=True)
class Segment:
    """A stretch of rows of one run and one role: what the drift alarm watches from a reset."""

    label: str
    role: str
    start: int
    stop: int

    @property
    def rows(self) -> slice:
        return slice(self.start, self.stop)

    def __len__(self) -> int:
        return self.stop - self.start


def segments(run_id: ArrayLike, roles: ArrayLike) -> list[Segment]:
    """The rows cut wherever the run or the role changes, in order."""
    runs, roles = np.asarray(run_id), np.asarray(roles)
    cuts = np.flatnonzero((runs[1:] != runs[:-1]) | (roles[1:] != roles[:-1])) + 1
    bounds = [0, *cuts.tolist(), len(runs)]
    pieces = list(itertools.pairwise(bounds))
    per_run: dict[int, int] = {}
    for start, _ in pieces:
        per_run[int(runs[start])] = per_run.get(int(runs[start]), 0) + 1
    out = []
    for start, stop in pieces:
        run = int(runs[start])
        label = f"run {run}" if per_run[run] == 1 else f"run {run}, rows {start}-{stop - 1}"
        out.append(Segment(label, str(roles[start]), start, stop))
    return out


@dataclass
class DriftReport:
    """The drift alarm over a dataset's recorded runs (:func:`drift_over_runs`)."""

    threshold: float
    segments: list[Segment]
    rows: list[dict[str, Any]]  # one per segment: the table
    errors: NDArray[np.float64]  # (n,) quantization error of each row, scaled units
    signal: NDArray[np.float64]  # (n,) the windowed signal, restarted at every segment
    alarm: NDArray[np.bool_]  # (n,) the alarm after each row
    roles: NDArray[np.str_]  # (n,)

    @property
    def watched(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["role"] == "watched"]

    def summary(self) -> str:
        """One line: the threshold, and how many watched runs raised the alarm."""
        watched = self.watched
        raised = [r["segment"] for r in watched if r["alarms"] > 0]
        return (
            f"threshold {self.threshold:.4f} (scaled units, from the validation runs); "
            f"{len(raised)} of {len(watched)} watched runs raised the alarm"
            + (f": {', '.join(raised)}" if raised else "")
        )


def drift_over_runs(
    som: SOM,
    X: ArrayLike,
    run_id: ArrayLike,
    roles: ArrayLike,
    window: int = 25,
    margin: float = 1.5,
) -> DriftReport:
    """Notebook 06's drift alarm (:class:`pdmap.analysis.drift.DriftDetector`) over a recorded
    dataset: the threshold is ``margin`` times the largest windowed signal over the
    ``"validation"`` rows (each stretch of a run on its own), then every segment
    (:func:`segments`, all roles, in recorded order) is fed through the alarm from a
    reset. ``som`` should be trained on the ``"training"`` rows. An alarm says a run no
    longer matches what the map learned: the robot changed, or it went where the training
    runs never did."""
    X = np.asarray(X, dtype=float)
    roles = np.asarray(roles)
    if roles.shape != (len(X),):
        raise ValueError(f"roles must give one role per row ({len(X)},), got {roles.shape}")
    detector = DriftDetector(som, window=window, margin=margin)
    pieces = segments(run_id, roles)
    validation = [s for s in pieces if s.role == "validation"]
    long_enough = [s for s in validation if len(s) >= detector.window]
    if not long_enough:
        longest = max((len(s) for s in validation), default=0)
        raise ValueError(
            f"the validation runs' longest stretch holds {longest} samples, fewer than "
            f"window = {detector.window}: lower the window or give more (or longer) runs"
        )
    threshold = max(detector.calibrate(X[s.rows]) for s in long_enough)
    detector.threshold = threshold
    errors = detector.errors(X)
    signal = np.empty(len(X))
    alarm = np.zeros(len(X), dtype=bool)
    table = []
    for piece in pieces:
        detector.reset()
        alarm[piece.rows] = detector.update(X[piece.rows])
        signal[piece.rows] = detector.windowed(errors[piece.rows])
        on = alarm[piece.rows]
        table.append(
            {
                "segment": piece.label,
                "role": piece.role,
                "samples": len(piece),
                "median_qe": float(np.median(errors[piece.rows])),
                "alarms": int(on.sum()),
                "first_alarm_after": (
                    int(np.argmax(on)) + 1
                    if on.any()
                    else ("never" if len(piece) >= detector.window else "too short")
                ),
            }
        )
    return DriftReport(threshold, pieces, table, errors, signal, alarm, roles)


@dataclass
class ControlSteps:
    """The map's control-step predictions on held-out runs (:func:`control_steps`)."""

    rows: list[dict[str, Any]]  # one per check and column: the table
    direction: dict[str, Any]  # how the damped least-squares steps point
    pressures: list[str]
    shape: list[str]
    recorded_p: NDArray[np.float64]  # (n, |P|) held-out pressures
    feedforward_p: NDArray[np.float64]  # (n, |P|) the map's pressures for their shapes
    measured_dq: NDArray[np.float64]  # (m, |Q|) shape change over each step
    jacobian_dq: NDArray[np.float64]  # (m, |Q|) J Δp: the change the map's Jacobian predicts

    def summary(self) -> str:
        """One line: how the damped least-squares corrections point, and a word on redundancy."""
        d = self.direction
        if not d["steps"]:
            return (
                f"no control step of {d['step_samples']} samples in the held-out runs moved the "
                f"pressures by {MIN_STEP_PCT:g} % of their range: nothing to check the steps on"
            )
        line = (
            f"{d['steps']} control steps of {d['step_samples']} samples in the held-out runs: "
            f"the damped least-squares correction points within 90° of the robot's own "
            f"pressure change in {100 * d['share_pointing_the_right_way']:.0f} % of them "
            f"(median cosine {d['median_cosine']:.2f})"
        )
        if d["redundant"]:
            line += (
                f"; {len(self.pressures)} pressures for {len(self.shape)} shape coordinates: "
                "many pressures hold one shape, so the feedforward's pressure error overstates "
                "its shape error"
            )
        return line


def control_steps(
    som: SOM,
    X_held: ArrayLike,
    run_id_held: ArrayLike,
    schema: Schema,
    span: ArrayLike,
    step_samples: int = 4,
    damping: float = 1e-3,
) -> ControlSteps:
    """Notebook 07's control step on recorded data: every prediction the controller makes,
    checked against held-out whole runs of the robot (``X_held`` in ``schema``'s columns,
    the map trained on the other runs with ``feature_names=schema.names``; errors in % of
    ``span``, the training ranges, as notebook 05).

    * **feedforward**: the pressures the map gives for each held-out shape, against the
      pressures that held it (with more pressures than shape coordinates many pressures
      hold one shape, and this overstates the feedforward's error);
    * **forward**: the shape the map gives for each held-out pressure, against the measured;
    * **Jacobian step**: for samples k and k + ``step_samples`` of one run whose pressures
      differ by at least :data:`MIN_STEP_PCT`, the shape q_k + J(p_k) Δp the map's local
      Jacobian predicts, against the measured q_{k+s}; beside it, no step at all (q_k);
    * **direction**: the damped least-squares correction (:func:`pdmap.control.damped_step`,
      ρ = ``damping``) towards q_{k+s} from q_k, against the pressure change that got
      there: the cosine between the two in the map's scaled units.
    """
    X = np.asarray(X_held, dtype=float)
    runs = np.asarray(run_id_held)
    span = np.asarray(span, dtype=float)
    if X.ndim != 2 or X.shape[1] != len(schema) or runs.shape != (len(X),):
        raise ValueError(
            f"X_held must be (n, {len(schema)}) with one run id per row, got {X.shape} and "
            f"{runs.shape}"
        )
    if list(som.feature_names or []) != list(schema.names):
        raise ValueError(
            f"the map must be trained on the schema's columns {list(schema.names)} "
            f"(fit(feature_names=...)), it holds {som.feature_names}"
        )
    checks.integer("step_samples", step_samples, 1)
    P, Q = shape_and_pressures(schema)
    names_p, names_q = [schema.names[i] for i in P], [schema.names[i] for i in Q]
    nan = np.full_like(X, np.nan)
    inverse = nan.copy()
    inverse[:, Q] = X[:, Q]
    forward = nan.copy()
    forward[:, P] = X[:, P]
    feedforward = som.complete(inverse, on_outside="ignore")[:, P]
    shape_of_p = som.complete(forward, on_outside="ignore")[:, Q]
    rows = _rows("feedforward: pressures for the shape", names_p, feedforward, X[:, P], span[P])
    rows += _rows("forward: shape from the pressures", names_q, shape_of_p, X[:, Q], span[Q])
    start = np.arange(max(0, len(X) - step_samples))
    start = start[_same_run(runs, start, step_samples)]  # k and k + s in one run
    dp = X[start + step_samples][:, P] - X[start][:, P]
    big = np.linalg.norm(100.0 * dp / span[P], axis=1) >= MIN_STEP_PCT
    start, dp = start[big], dp[big]
    q0, q1 = X[start][:, Q], X[start + step_samples][:, Q]
    jac = step_jacobian(som, forward[start], P, Q) if len(start) else np.empty((0, len(Q), len(P)))
    jacobian_dq = np.einsum("nij,nj->ni", jac, dp)
    rows += _rows("Jacobian step: q_k + J Δp", names_q, q0 + jacobian_dq, q1, span[Q])
    rows += _rows("no step: q_k", names_q, q0, q1, span[Q])
    p_scale, q_scale = som.scale_[P], som.scale_[Q]
    cosines = []
    for j, e, d in zip(jac, q1 - q0, dp, strict=True):
        j_scaled = j * p_scale[None, :] / q_scale[:, None]
        step = damped_step(j_scaled, e / q_scale, damping)
        recorded = d / p_scale
        norms = np.linalg.norm(step) * np.linalg.norm(recorded)
        cosines.append(float(step @ recorded / norms) if norms > 0 else np.nan)
    cos = np.array(cosines)
    direction = {
        "steps": len(cos),
        "step_samples": int(step_samples),
        "median_cosine": float(np.nanmedian(cos)) if np.isfinite(cos).any() else np.nan,
        "share_pointing_the_right_way": float(np.mean(cos > 0)) if len(cos) else np.nan,
        "redundant": len(P) > len(Q),
    }
    return ControlSteps(
        rows, direction, names_p, names_q, X[:, P], feedforward, q1 - q0, jacobian_dq
    )


def _same_run(runs: NDArray, start: NDArray, step: int) -> NDArray[np.bool_]:
    """Whether every row from each start to start + step belongs to the start's run."""
    ok = np.ones(len(start), dtype=bool)
    for k in range(1, step + 1):
        ok &= runs[start + k] == runs[start]
    return ok


def _rows(
    check: str, names: list[str], predicted: NDArray, true: NDArray, span: NDArray
) -> list[dict[str, Any]]:
    """One table row per column: RMS, median and 90th percentile of the error, % of range."""
    if not len(true):
        return [
            {
                "check": check,
                "column": n,
                "samples": 0,
                "rms_pct": np.nan,
                "median_pct": np.nan,
                "p90_pct": np.nan,
            }
            for n in names
        ]
    errors = percent_of_range(predicted, true, span)
    return [
        {
            "check": check,
            "column": name,
            "samples": int(np.isfinite(errors[:, j]).sum()),
            "rms_pct": float(np.sqrt(np.nanmean(errors[:, j] ** 2))),
            "median_pct": float(np.nanmedian(errors[:, j])),
            "p90_pct": float(np.nanquantile(errors[:, j], 0.9)),
        }
        for j, name in enumerate(names)
    ]


def held_out_split(
    data: Dataset, share: float = 0.2, seed: int = 0
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Which rows of a recorded dataset to hold out (whole runs, or one contiguous block of a
    single run: :func:`pdmap.acquisition.folds.held_out_runs`), and the training ranges of
    the rest (the unit of every error), ``((n,), (d,))``."""
    held = held_out_runs(len(data.X), share, seed, data.run_id)
    return held, training_span(data.X[~held])
