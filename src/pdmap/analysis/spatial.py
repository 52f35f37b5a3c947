"""Maps of 3-D motions (notebook 08): three independent chambers, the spatial schema.

The paper ties chambers 2 and 3 together (p2 = p3: the segment bends in one plane).
With three independent pressures the segment bends in any direction ψ; its training
vectors are x = [p1, p2, p3, λ, κx, κy] (:data:`pdmap.acquisition.schema.SPATIAL`),
with the curvature vector κx = κ cos ψ, κy = κ sin ψ in place of the circular ψ.
This module holds what notebook 08 computes with them:

* a simulated rig run in three pressures (:func:`record`: valve lag, hysteresis and
  creep of :mod:`pdmap.physics.dynamics`) and its camera (:func:`measure_states`:
  rendered colour + depth, :func:`pdmap.vision3d.measure`), with the vision error
  against the simulator's truth (:func:`vision_errors`);
* held-out steady states at random pressures in the cube (:func:`held_out_targets`),
  or, for data without a simulator behind it, held-out runs (:func:`split_held_out`),
  and the score of predicted pressures (:func:`score`: % of each column's training
  range, RMS and max, and the shape reached under them, :func:`reached`);
* the clusters of Figure 2 in 3-D: each node's bending-direction sector
  (:func:`sectors`, :func:`node_sectors`) and its dominant chamber
  (:func:`dominant_chamber`, :func:`node_chambers`).

Angles as in :mod:`pdmap.physics.kinematics`: chambers at φ = 0°, 120°, 240°, the
segment bends towards ψ, and a chamber alone bends it away from itself (ψ = φ + 180°).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.acquisition.folds import held_out_runs
from pdmap.acquisition.schema import SPATIAL, Schema
from pdmap.analysis.metrics import percent_of_range, summarise
from pdmap.physics import kinematics
from pdmap.physics.dynamics import Dynamics, SegmentSimulation
from pdmap.physics.robot import SimulatedSegment
from pdmap.som import SOM

#: Where the pressures and the shapes are in a spatial training vector.
P, Q = SPATIAL.index(SPATIAL.pressures), SPATIAL.index(SPATIAL.shape)
#: Short names of the columns, for table headings (the order of SPATIAL).
COLUMN_KEYS = ("p1", "p2", "p3", "lambda", "kappa_x", "kappa_y")
#: The sector a chamber alone bends the segment into (ψ = φ_i + 180°, six sectors).
CHAMBER_SECTORS = (3, 5, 1)
#: What drives each of six sectors centred on ψ = 0°, 60°, ... 300° (ideal chambers):
#: towards a chamber, the other two; away from one, that one alone.
SECTOR_DRIVES = ("p2+p3", "p3", "p1+p3", "p1", "p1+p2", "p2")
#: Curvatures below this share of the largest count as straight in :func:`sectors`.
STRAIGHT_FRACTION = 0.1
#: Labels of :func:`dominant_chamber`: chambers 1-3, then "combined" (no chamber dominates,
#: or the node is at rest).
CHAMBER_NAMES = ("p1", "p2", "p3", "combined")


def require_spatial(schema: Schema, source: str) -> None:
    """Refuse a dataset whose columns are not the spatial ones, naming both sets."""
    if schema.names != SPATIAL.names:
        raise ValueError(
            f"{source}: 3-D motions need the spatial columns {list(SPATIAL.names)} (three "
            f"independent chambers and the curvature vector); the dataset has "
            f"{list(schema.names)}"
            + (
                ": a planar dataset (p2 = p3) cannot show bending out of its plane"
                if "p23_kpa" in schema.names
                else ""
            )
        )


# -- the simulated rig in three pressures --------------------------------------------------
def record(
    segment: SimulatedSegment,
    times_s: ArrayLike,
    commands_kpa: ArrayLike,
    dynamics: Dynamics | None = None,
    substeps: int = 5,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A schedule run on the simulated rig as :class:`pdmap.hardware.rig.SimulatedRig` runs
    it: each command, clamped to [0, the segment's maximum], is held for one sample period
    in ``substeps`` steps of the valve, hysteresis and creep models (``dynamics``, default
    all on), and the sample is taken at its end.

    ``times_s`` ``(n,)`` must be evenly spaced (a babbling schedule). Returns the sample
    times (the end of each period) [s], the valves' measured pressures ``(n, 3)`` [kPa]
    and the true states ``(n, 3)`` (λ, κx, κy) of the segment.
    """
    times = np.asarray(times_s, dtype=float)
    commands = np.asarray(commands_kpa, dtype=float)
    checks.integer("substeps", substeps, 1)
    if times.ndim != 1 or len(times) < 2 or commands.shape != (len(times), 3):
        raise ValueError(
            f"need n >= 2 times and (n, 3) commands, got {times.shape} and {commands.shape}"
        )
    period = float(times[1] - times[0])
    if not (period > 0 and np.allclose(np.diff(times), period, rtol=1e-9, atol=1e-12)):
        raise ValueError("the sample times must be evenly spaced and increasing")
    clamped = np.clip(commands, 0.0, segment.params.max_pressure_kpa)
    ran = SegmentSimulation(segment, dynamics or Dynamics()).run(
        np.repeat(clamped, substeps, axis=0), period / substeps
    )
    last = slice(substeps - 1, None, substeps)
    return times + period, ran["p_valve_kpa"][last], ran["q"][last]


def tips(states: ArrayLike) -> NDArray[np.float64]:
    """Tip positions ``(n, 3)`` [mm] in the base frame of states (λ, κx, κy) ``(n, 3)``:
    ((1 − cos κλ)/κ cos ψ, (1 − cos κλ)/κ sin ψ, sin(κλ)/κ) (equation 2's arc)."""
    q = np.atleast_2d(np.asarray(states, dtype=float))
    kappa, psi = np.hypot(q[:, 1], q[:, 2]), np.arctan2(q[:, 2], q[:, 1])
    u, v = kinematics.arc_offsets(q[:, 0], kappa)
    return np.column_stack([u * np.cos(psi), u * np.sin(psi), v])


def measure_states(
    states: ArrayLike,
    scene: object | None = None,
    noise: Callable | None = None,
    n_points: int = 80,
) -> tuple[NDArray[np.float64], tuple[str, ...]]:
    """What the depth camera measures of each state (λ, κx, κy) ``(n, 3)``: the backbone
    (``n_points``) rendered by :func:`pdmap.hardware.render.render_spatial` in ``scene``
    (default :class:`~pdmap.hardware.render.SpatialScene`), ``noise`` added (a
    :class:`~pdmap.hardware.render.CameraNoise`, frame numbers from 1; None: noise-free),
    measured by :func:`pdmap.vision3d.measure` with the scene's calibration.

    Returns the measured states ``(n, 3)`` (NaN where a frame was flagged) and each
    frame's reason for the flag ("" where it was measured).
    """
    from pdmap import vision3d
    from pdmap.hardware import render
    from pdmap.hardware.camera import Frameset

    q = np.atleast_2d(np.asarray(states, dtype=float))
    scene = scene or render.SpatialScene()
    calibration = scene.calibration()
    measured, reasons = np.full(q.shape, np.nan), []
    for i, (length, kx, ky) in enumerate(q):
        backbone = kinematics.backbone(length, np.hypot(kx, ky), np.arctan2(ky, kx), n_points)
        color, depth = render.render_spatial(scene, backbone)
        if noise is not None:
            color, depth = noise(color, depth, i + 1)
        found = vision3d.measure(Frameset(i + 1, 0.0, color, depth, scene.intrinsics), calibration)
        if found.found:
            measured[i] = found.lambda_mm, found.kappa_x_per_mm, found.kappa_y_per_mm
        reasons.append(found.reason)
    return measured, tuple(reasons)


def bending_direction(kappa_x: ArrayLike, kappa_y: ArrayLike) -> NDArray[np.float64]:
    """ψ = atan2(κy, κx) [rad], in (−π, π]."""
    return np.arctan2(np.asarray(kappa_y, dtype=float), np.asarray(kappa_x, dtype=float))


def vision_errors(
    true: ArrayLike, measured: ArrayLike, min_kappa_per_mm: float = 2e-3
) -> dict[str, float]:
    """RMS errors of measured states against the truth, both (λ, κx, κy) ``(n, 3)``, over
    the rows measured (no NaN): λ [mm], the curvature's magnitude κ [1/m], and ψ [deg]
    where the true κ is at least ``min_kappa_per_mm`` (ψ of a nearly straight segment is
    undefined). Also how many rows were measured, and of how many."""
    true, measured = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (true, measured))
    if true.shape != measured.shape or true.shape[1:] != (3,):
        raise ValueError(
            f"expected two (n, 3) arrays of states, got {true.shape}, {measured.shape}"
        )
    found = np.isfinite(measured).all(axis=1)
    t, m = true[found], measured[found]
    kappa_t, kappa_m = np.hypot(t[:, 1], t[:, 2]), np.hypot(m[:, 1], m[:, 2])
    bent = kappa_t >= min_kappa_per_mm
    psi = np.angle(
        np.exp(1j * (bending_direction(m[bent, 1], m[bent, 2]) - bending_direction(*t[bent, 1:].T)))
    )
    return {
        "measured": int(found.sum()),
        "frames": len(true),
        "lambda_rms_mm": _rms(m[:, 0] - t[:, 0]),
        "kappa_rms_per_m": 1e3 * _rms(kappa_m - kappa_t),
        "psi_rms_deg": float(np.rad2deg(_rms(psi))),
        "psi_frames": int(bent.sum()),
    }


def _rms(errors: NDArray) -> float:
    return float(np.sqrt(np.mean(np.square(errors)))) if len(errors) else float("nan")


# -- held-out targets and their score -------------------------------------------------------
def held_out_targets(
    segment: SimulatedSegment, n: int = 300, p_max: float = 100.0, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random pressures ``(n, 3)``, uniform in the cube [0, ``p_max``]³ (drawn with ``seed``),
    and the steady states ``(n, 3)`` (λ, κx, κy) they hold: hysteresis-free truth."""
    checks.integer("n", n, 1)
    checks.positive("p_max", p_max)
    pressures = np.random.default_rng(seed).uniform(0.0, p_max, (n, 3))
    return pressures, segment.equilibrium(pressures)


def inverse_query(states: ArrayLike) -> NDArray[np.float64]:
    """Spatial rows [NaN, NaN, NaN, λ, κx, κy]: which pressures hold these states ``(n, 3)``?"""
    q = np.atleast_2d(np.asarray(states, dtype=float))
    return SPATIAL.query(**dict(zip(SPATIAL.shape, q.T, strict=True)))


def forward_query(pressures: ArrayLike) -> NDArray[np.float64]:
    """Spatial rows [p1, p2, p3, NaN, NaN, NaN]: which shape do these pressures ``(n, 3)`` give?"""
    p = np.atleast_2d(np.asarray(pressures, dtype=float))
    return SPATIAL.query(**dict(zip(SPATIAL.pressures, p.T, strict=True)))


def reached(
    segment: SimulatedSegment, pressures_kpa: ArrayLike, near: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Steady states (λ, κx, κy) ``(n, 3)`` under predicted pressures, clamped to
    [0, the segment's maximum] as a rig clamps them (NaN rows stay NaN). ``near``
    (optional, ``(n, 3)``): states to start each solve from, e.g. the targets."""
    p = np.clip(np.atleast_2d(np.asarray(pressures_kpa, dtype=float)), 0.0, None)
    p = np.minimum(p, segment.params.max_pressure_kpa)
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p).all(axis=1)
    if ok.any():
        start = None if near is None else np.asarray(near, dtype=float)[ok]
        out[ok] = segment.equilibrium(p[ok], start=start)
    return out


def score(
    predicted_kpa: ArrayLike,
    pressures_kpa: ArrayLike,
    states: ArrayLike,
    span: ArrayLike,
    segment: SimulatedSegment | None = None,
) -> dict[str, float]:
    """The errors of pressures ``(n, 3)`` predicted for target states ``(n, 3)`` whose true
    pressures are ``pressures_kpa``, in % of each column's training range (``span``, the
    six of :func:`pdmap.analysis.metrics.training_span`): ``heldout_p_{rms,max}_p1`` ..
    ``_p3``, and with a ``segment`` the shape it reaches under the predicted pressures
    (:func:`reached`) against the target, ``reached_q_{rms,max}_lambda``, ``_kappa_x``,
    ``_kappa_y`` (NaN without one). A perfect predictor scores 0 everywhere.
    """
    predicted, pressures, targets = (
        np.atleast_2d(np.asarray(a, dtype=float)) for a in (predicted_kpa, pressures_kpa, states)
    )
    span = np.asarray(span, dtype=float)
    if span.shape != (len(SPATIAL),):
        raise ValueError(f"span must hold the {len(SPATIAL)} training ranges, got {span.shape}")
    stats = summarise(percent_of_range(predicted, pressures, span[P]))
    shape_stats = None
    if segment is not None:
        shapes = reached(segment, predicted, near=targets)
        shape_stats = summarise(percent_of_range(shapes, targets, span[Q]))
    row: dict[str, float] = {}
    for prefix, values, keys in (
        ("heldout_p", stats, COLUMN_KEYS[:3]),
        ("reached_q", shape_stats, COLUMN_KEYS[3:]),
    ):
        for stat in ("rms", "max"):
            for i, key in enumerate(keys):
                row[f"{prefix}_{stat}_{key}"] = float(values[stat][i]) if values else np.nan
    return row


def split_held_out(
    X: ArrayLike, share: float = 0.2, seed: int = 0, run_id: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """For spatial data without a simulator behind it: the training rows, and the pressures
    ``(m, 3)`` and shapes ``(m, 3)`` of held-out rows, the measured ones as the truth.

    The rule of :func:`pdmap.analysis.robots.split_held_out`: whole runs (``run_id``, one
    per row) in a seeded order until ``share`` of the rows is held out, or for a single
    run one seeded contiguous block of ``share`` of its rows (a random split would leak
    a held-out sample's neighbours on its ramp into training).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != len(SPATIAL):
        raise ValueError(f"expected spatial rows (n, {len(SPATIAL)}), got {X.shape}")
    held = held_out_runs(len(X), share, seed, run_id)
    return X[~held], X[np.ix_(held, P)], X[np.ix_(held, Q)]


# -- the clusters of Figure 2, in 3-D -------------------------------------------------------
def sector_names(n_sectors: int = 6) -> tuple[str, ...]:
    """Names of :func:`sectors`' labels: each sector by its centre, ψ = 360°·k/n (for six,
    with what drives it, :data:`SECTOR_DRIVES`), then "straight"."""
    checks.integer("n_sectors", n_sectors, 2)
    centres = [f"ψ {360 * k / n_sectors:g}°" for k in range(n_sectors)]
    if n_sectors == len(SECTOR_DRIVES):
        centres = [f"{c} ({d})" for c, d in zip(centres, SECTOR_DRIVES, strict=True)]
    return (*centres, "straight")


def sectors(
    kappa_x: ArrayLike,
    kappa_y: ArrayLike,
    n_sectors: int = 6,
    straight_fraction: float = STRAIGHT_FRACTION,
) -> NDArray[np.int64]:
    """The bending-direction sector of each curvature vector (κx, κy), shaped like them.

    Sector k (0 .. n − 1) is centred on ψ = 360°·k/n, ψ = atan2(κy, κx), and holds the
    directions within half a sector of its centre (a direction on a boundary goes to the
    sector it opens). Label n, "straight", is a curvature below ``straight_fraction`` of
    the largest κ = ‖(κx, κy)‖ given (default :data:`STRAIGHT_FRACTION`, a tenth): the direction of a nearly
    straight segment says little. (A direction needs less bending to be read than a
    side does: the planar clusters' C takes a third of the largest κ, which would call
    straight every shape of a ring of ψ at half the largest pressure.) With six sectors, sector 3 (ψ = 180°) is where chamber 1
    alone bends the segment, 5 chamber 2, 1 chamber 3 (:data:`CHAMBER_SECTORS`).
    """
    checks.integer("n_sectors", n_sectors, 2)
    if not 0 <= straight_fraction < 1:
        raise ValueError(f"straight_fraction must lie in [0, 1), got {straight_fraction}")
    kx, ky = np.broadcast_arrays(np.asarray(kappa_x, dtype=float), np.asarray(kappa_y, dtype=float))
    width = 2 * np.pi / n_sectors
    turned = np.mod(bending_direction(kx, ky) + width / 2, 2 * np.pi)
    labels = np.minimum(np.floor(turned / width), n_sectors - 1).astype(np.int64)
    kappa = np.hypot(kx, ky)
    largest = float(kappa.max()) if kappa.size else 0.0
    labels[kappa < straight_fraction * largest] = n_sectors
    if largest == 0:
        labels[...] = n_sectors
    return labels


def dominant_chamber(pressures_kpa: ArrayLike, dominance: float = 0.5) -> NDArray[np.int64]:
    """Each pressure vector's dominant chamber, ``pressures_kpa`` ``(..., 3)`` -> ``(...)``:
    chamber i (0, 1, 2) when its share p_i / (p1 + p2 + p3) of the (non-negative part of
    the) pressures is at least ``dominance`` (default 1/2: more than the other two
    together), else 3, "combined", which also takes the vectors at rest (a sum below 2 %
    of the largest sum given)."""
    if not 1 / 3 < dominance <= 1:
        raise ValueError(f"dominance must lie in (1/3, 1], got {dominance}")
    p = np.clip(np.asarray(pressures_kpa, dtype=float), 0.0, None)
    if p.shape[-1:] != (3,):
        raise ValueError(f"expected three pressures in the last axis, got shape {p.shape}")
    total = p.sum(axis=-1)
    share = np.divide(p, total[..., None], out=np.zeros_like(p), where=total[..., None] > 0)
    labels = np.where(share.max(axis=-1) >= dominance, share.argmax(axis=-1), 3)
    labels[total <= 0.02 * max(float(total.max()) if total.size else 0.0, 1e-12)] = 3
    return labels.astype(np.int64)


def _spatial_codebook(som: SOM) -> NDArray[np.float64]:
    """The map's codebook ``(*shape, 6)`` in physical units, refused unless its columns are
    the spatial ones (by its feature names; an unnamed map must have six columns)."""
    names = tuple(som.feature_names or SPATIAL.names)
    codebook = som.codebook
    if names != SPATIAL.names or codebook.shape[-1] != len(SPATIAL):
        raise ValueError(
            f"the map's columns {list(names)} are not the spatial {list(SPATIAL.names)}"
        )
    return codebook


def node_sectors(
    som: SOM, n_sectors: int = 6, straight_fraction: float = STRAIGHT_FRACTION
) -> NDArray[np.int64]:
    """:func:`sectors` of every node's weights (κx, κy), the lattice's shape."""
    w = _spatial_codebook(som)
    return sectors(w[..., Q[1]], w[..., Q[2]], n_sectors, straight_fraction)


def node_chambers(som: SOM, dominance: float = 0.5) -> NDArray[np.int64]:
    """:func:`dominant_chamber` of every node's pressure weights, the lattice's shape."""
    return dominant_chamber(_spatial_codebook(som)[..., P], dominance)


def single_chamber_ramps(p_max: float, n_points: int) -> dict[str, NDArray[np.float64]]:
    """Pressures ``(n_points, 3)`` of each chamber alone from 0 to ``p_max``, by name."""
    checks.integer("n_points", n_points, 2)
    checks.positive("p_max", p_max)
    ramp = np.linspace(0.0, p_max, n_points)
    return {
        f"p{i + 1} alone": np.column_stack([ramp if j == i else 0 * ramp for j in range(3)])
        for i in range(3)
    }
