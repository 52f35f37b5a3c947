"""Pressure schedules for motor babbling: slow ramps, as in section 3.2 of the paper."""

from __future__ import annotations

import math
import warnings

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.errors import UnitsWarning

#: Chambers every babbling schedule and recorded session drives: the paper's segment's.
SCHEDULE_CHAMBERS = 3
#: Why a schedule drives three chambers, by its protocol name (the message a rig with another
#: number of chambers refuses it with: :meth:`pdmap.hardware.rig.Rig.require_chambers`).
WHY_THREE_CHAMBERS = {
    "planar_babbling": (
        "the planar babbling drives 3 chambers (p1 on chamber 1, p23 on chambers 2 and 3 "
        "tied, p2 = p3)"
    ),
    "spatial_babbling": "the spatial babbling drives 3 chambers (p1, p2, p3, one each)",
}


def why_three_chambers(protocol_name: object) -> str:
    """What a schedule of protocol ``protocol_name`` needs, in words (:data:`WHY_THREE_CHAMBERS`;
    any other schedule: three pressures a sample, as a session's log records them)."""
    return WHY_THREE_CHAMBERS.get(
        str(protocol_name),
        f"the schedule {protocol_name!r} gives {SCHEDULE_CHAMBERS} pressures a sample "
        f"(a recorded session logs p1, p2, p3)",
    )


def checked_schedule(
    times_s: ArrayLike, commands_kpa: ArrayLike, least: int = 1
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A schedule as arrays, refused before any rig moves if a rig could not run it.

    ``times_s`` ``(n,)``: finite and strictly increasing, at least ``least`` of them;
    ``commands_kpa`` ``(n, 3)``: finite (a rig clamps them to its range; a NaN would
    silently vent). Errors name the row.
    """
    times = np.asarray(times_s, dtype=float)
    commands = np.asarray(commands_kpa, dtype=float)
    if times.ndim != 1 or len(times) < least:
        raise ValueError(f"a schedule needs at least {least} sample times, got shape {times.shape}")
    if commands.shape != (len(times), 3):
        raise ValueError(
            f"commands must be (n, 3) for n = {len(times)} times, got {commands.shape}"
        )
    for name, values in (("time", times), ("command", commands)):
        bad = np.flatnonzero(~np.isfinite(values).reshape(len(times), -1).all(axis=1))
        if bad.size:
            raise ValueError(f"schedule row {bad[0]}: {name} {values[bad[0]]} is not finite")
    back = np.flatnonzero(np.diff(times) <= 0)
    if back.size:
        k = int(back[0]) + 1
        raise ValueError(
            f"schedule row {k}: time {times[k]} s does not come after {times[k - 1]} s "
            "(times must increase)"
        )
    return times, commands


def piecewise_linear(
    knot_times_s: ArrayLike, knot_pressures_kpa: ArrayLike, dt_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Sample straight ramps between knots every ``dt_s``.

    ``knot_pressures_kpa`` is ``(n_knots,)`` or ``(n_knots, n_channels)``;
    returns times ``(n,)`` and pressures ``(n, n_channels)`` from the first
    knot to the last.
    """
    checks.positive("dt_s", dt_s)
    knots_t = np.asarray(knot_times_s, dtype=float)
    knots_p = np.asarray(knot_pressures_kpa, dtype=float)
    if knots_p.ndim == 1:
        knots_p = knots_p[:, None]
    if knots_t.ndim != 1 or len(knots_t) != len(knots_p) or np.any(np.diff(knots_t) < 0):
        raise ValueError("knot times must be one non-decreasing value per knot")
    t = np.arange(knots_t[0], knots_t[-1] + 0.5 * dt_s, dt_s)
    p = np.column_stack([np.interp(t, knots_t, col) for col in knots_p.T])
    return t, p


#: The planar protocol: (p1, p23) knots as fractions of the maximum pressure.
#: p1 alone, p23 alone, both together, then crossings (one rising as the other falls).
PLANAR_KNOTS = (
    (0, 0),
    (1, 0),
    (0, 0),  # p1 alone: right bending
    (0, 1),
    (0, 0),  # p23 alone: left bending
    (1, 1),
    (0, 0),  # both: extension
    (1, 0),
    (0, 1),
    (1, 0),
    (0, 0),  # crossings through the centre
    (0.5, 0.5),
    (1, 0.5),
    (0.5, 1),
    (0, 0),  # partial pressures
)


def planar_babbling(
    n_samples: int = 734, sample_rate_hz: float = 4.0, max_pressure_kpa: float = 100.0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The planar babbling schedule of section 3.2: slow ramps with p2 = p3.

    Equal-duration ramps through :data:`PLANAR_KNOTS`, sampled ``n_samples``
    times at ``sample_rate_hz``. Returns sample times ``(n,)`` [s] and
    commanded pressures ``(n, 3)`` [kPa] for chambers 1, 2, 3.
    """
    if n_samples < 2 or sample_rate_hz <= 0 or max_pressure_kpa <= 0:
        raise ValueError("need at least 2 samples, a positive rate and a positive pressure")
    times = np.arange(n_samples) / sample_rate_hz
    knots = max_pressure_kpa * np.asarray(PLANAR_KNOTS, dtype=float)
    knot_times = np.linspace(0.0, times[-1], len(knots))
    p1 = np.interp(times, knot_times, knots[:, 0])
    p23 = np.interp(times, knot_times, knots[:, 1])
    return times, np.column_stack([p1, p23, p23])


#: Ramps of :data:`PLANAR_KNOTS` that show one motion each (knot from, knot to).
PLANAR_MOTIONS = {
    "right bending (p1 alone)": (0, 1),
    "left bending (p23 alone)": (2, 3),
    "extension (both pressures)": (4, 5),
}


def planar_motion_rows(times_s: ArrayLike, motion: str) -> NDArray[np.int64]:
    """Indices of the samples of a planar babbling run (its sample times ``times_s`` [s],
    from the start of the schedule) that lie on one ramp of :data:`PLANAR_MOTIONS`."""
    if motion not in PLANAR_MOTIONS:
        raise ValueError(f"unknown motion {motion!r}; available: {list(PLANAR_MOTIONS)}")
    times = np.asarray(times_s, dtype=float)
    if times.ndim != 1 or len(times) < 2:
        raise ValueError("need the sample times of a whole run (at least 2)")
    knot_times = np.linspace(times[0], times[-1], len(PLANAR_KNOTS))
    first, last = PLANAR_MOTIONS[motion]
    return np.flatnonzero((times >= knot_times[first]) & (times <= knot_times[last]))


#: The babbling rate of maps with memory [kPa/s]: the planar schedule's ramps (100 kPa in
#: about 13 s), so that a history lag means the same pressure change on both schedules.
SLOW_RATE_KPA_PER_S = 8.0


#: The most samples :func:`ramp` makes for one move (an hour at 100 Hz): more means units gone wrong.
MAX_MOVE_SAMPLES = 360_000


def hold_samples(hold_s: float, sample_rate_hz: float) -> int:
    """The samples of a hold of ``hold_s`` at ``sample_rate_hz``, rounded half up (Python's
    ``round`` takes 0.5 samples to none)."""
    return math.floor(hold_s * sample_rate_hz + 0.5)


def _check_max_pressure(max_pressure_kpa: float) -> None:
    """A positive maximum pressure; a warning where it looks like bar or Pa, not kPa."""
    checks.positive("max_pressure_kpa", max_pressure_kpa)
    if not 5.0 <= max_pressure_kpa <= 1000.0:
        warnings.warn(
            f"max_pressure_kpa = {max_pressure_kpa:g}: a soft robot's chambers take 5-1000 kPa; "
            "bar or Pa? (1 bar = 100 kPa)",
            UnitsWarning,
            stacklevel=3,
        )


def ramp(
    start_kpa: ArrayLike,
    end_kpa: ArrayLike,
    sample_rate_hz: float,
    rate_kpa_per_s: float = SLOW_RATE_KPA_PER_S,
    hold_s: float = 0.0,
) -> NDArray[np.float64]:
    """The samples ``(n, c)`` of one move: a straight ramp from ``start_kpa`` to ``end_kpa``
    at ``rate_kpa_per_s`` (the channel that moves most sets the duration), then ``hold_s``
    at the end. The first sample is one step after the start; the ramp's last sample is
    ``end_kpa`` exactly.

    This is how a map with memory assumes a commanded move is made
    (:mod:`pdmap.analysis.memory`), and how its evaluation makes them.
    """
    start, end = (
        np.atleast_1d(np.asarray(start_kpa, float)),
        np.atleast_1d(np.asarray(end_kpa, float)),
    )
    if start.shape != end.shape or start.ndim != 1 or not len(start):
        raise ValueError(
            f"start and end must be pressure vectors of one shape, got {start.shape} and {end.shape}"
        )
    checks.positive("sample_rate_hz", sample_rate_hz)
    checks.positive("rate_kpa_per_s", rate_kpa_per_s)
    if not (np.isfinite(checks.number("hold_s", hold_s)) and hold_s >= 0):
        raise ValueError(f"hold_s must be zero or more, got {hold_s}")
    distance = float(np.max(np.abs(end - start))) if np.isfinite(end).all() else np.nan
    if not np.isfinite(distance) or not np.isfinite(start).all():
        raise ValueError(f"start {start} and end {end} must be finite")
    n_ramp = max(1, int(np.ceil(distance / rate_kpa_per_s * sample_rate_hz)))
    n_hold = hold_samples(hold_s, sample_rate_hz)
    if n_ramp + n_hold > MAX_MOVE_SAMPLES:
        raise ValueError(
            f"a move of {distance:g} kPa at {rate_kpa_per_s:g} kPa/s and {sample_rate_hz:g} Hz "
            f"would take {n_ramp + n_hold} samples (more than {MAX_MOVE_SAMPLES}): units?"
        )
    fraction = np.minimum(np.arange(1, n_ramp + n_hold + 1) / n_ramp, 1.0)
    return start + fraction[:, None] * (end - start)


#: The probability that a waypoint coordinate of :func:`waypoint_babbling` is 0 (and, as
#: much, the maximum) rather than uniform in between. Chosen from 0.15, 0.25 and 0.35 by the
#: forward error of a map with memory on a held-out run of notebook 09's "hysteretic" robot
#: (a map's border nodes need the corners), then checked on robots drawn with seed 1.
WAYPOINT_FACE_SHARE = 0.35


def waypoint_babbling(
    n_samples: int,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float = 100.0,
    n_channels: int = 2,
    rate_kpa_per_s: float = SLOW_RATE_KPA_PER_S,
    hold_s: float = 1.0,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Babbling for maps with memory: slow ramps between seeded random waypoints, each
    held for ``hold_s``.

    The waypoints are drawn uniformly from the pressure box [0, max]^c, except
    that each coordinate lies on the box's lower or upper face with probability
    :data:`WAYPOINT_FACE_SHARE` each (the edges and corners, where the largest
    bends are, are rare otherwise). Every pressure is reached from below, from
    above, from near and from far: a map
    with memory has to see both branches of a hysteresis loop, which the planar
    protocol's ramps along the edges and diagonals of the square do not give for
    the interior. Ramps run at ``rate_kpa_per_s`` (the planar schedule's rate),
    from the vented robot; the holds are those of the moves a map with memory
    commands (:class:`pdmap.analysis.memory.Move`), so its queries look like its data. Returns sample times ``(n,)`` [s] and pressures
    ``(n, n_channels)`` [kPa] (for the planar robot: p1 and p23).
    """
    checks.integer("n_samples", n_samples, 2)
    checks.integer("n_channels", n_channels, 1)
    checks.integer("seed", seed, 0)
    _check_max_pressure(max_pressure_kpa)
    rng = np.random.default_rng(seed)
    pieces, current, total = [], np.zeros(n_channels), 0
    while total < n_samples:
        waypoint = rng.uniform(0.0, max_pressure_kpa, n_channels)
        face = rng.uniform(size=n_channels) < 2 * WAYPOINT_FACE_SHARE
        waypoint[face] = max_pressure_kpa * rng.integers(0, 2, face.sum())
        pieces.append(ramp(current, waypoint, sample_rate_hz, rate_kpa_per_s, hold_s))
        current, total = waypoint, total + len(pieces[-1])
    pressures = np.vstack([np.zeros((1, n_channels)), *pieces])[:n_samples]
    return np.arange(n_samples) / sample_rate_hz, pressures


#: The fixed part of :func:`spatial_babbling`: pressure knots (p1, p2, p3) as fractions of
#: the maximum, each reached by a slow ramp from the one before and held. Each chamber
#: alone, each pair, all three, every one from the vented robot and back.
SPATIAL_KNOTS = (
    (1, 0, 0),
    (0, 0, 0),
    (0, 1, 0),
    (0, 0, 0),
    (0, 0, 1),
    (0, 0, 0),  # single chambers: bending away from each
    (1, 1, 0),
    (0, 0, 0),
    (0, 1, 1),
    (0, 0, 0),
    (1, 0, 1),
    (0, 0, 0),  # pairs: bending towards the third chamber
    (1, 1, 1),
    (0, 0, 0),  # all three: extension
)

#: The pressure levels (fractions of the maximum) of the rings of :func:`spatial_babbling`.
SPATIAL_RING_LEVELS = (0.5, 1.0)


def pressure_ring(level: float, n_points: int) -> NDArray[np.float64]:
    """Pressures ``(n_points + 1, 3)`` (fractions of the maximum) once round a ring, closed.

    p_i(θ) = L (1 + cos(θ − φ_i)) / 2 for θ = 2π k / n_points, k = 0 .. n_points, with
    the chamber angles φ_i = 0°, 120°, 240°: chamber i peaks at L where θ = φ_i and the
    segment bends away from it, towards ψ ≈ θ + π, so one turn of θ sweeps every bending
    direction. The pressures stay in [0, L]; their sum is 3L/2 all round (about one
    extension, one curvature magnitude).
    """
    checks.integer("n_points", n_points, 3)
    if not (np.isfinite(checks.number("level", level)) and 0 < level <= 1):
        raise ValueError(f"level must be a fraction of the maximum in (0, 1], got {level}")
    theta = 2.0 * np.pi * np.arange(n_points + 1) / n_points
    chambers = np.deg2rad([0.0, 120.0, 240.0])
    return 0.5 * level * (1.0 + np.cos(theta[:, None] - chambers))


def spatial_babbling(
    n_samples: int = 2400,
    sample_rate_hz: float = 4.0,
    max_pressure_kpa: float = 100.0,
    rate_kpa_per_s: float = SLOW_RATE_KPA_PER_S,
    hold_s: float = 1.0,
    ring_points: int = 24,
    seed: int = 0,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Babbling in three pressures: the whole cube [0, max]³, not only its edges and diagonals.

    Slow ramps (:func:`ramp`, at ``rate_kpa_per_s``, the planar schedule's rate) from
    the vented robot through, in order:

    1. :data:`SPATIAL_KNOTS`: each chamber alone, each pair and all three at the
       maximum, each from 0 and back to 0, held ``hold_s`` at every knot;
    2. a ring of bending directions at each of :data:`SPATIAL_RING_LEVELS`
       (:func:`pressure_ring` with ``ring_points`` chords, not held along the way),
       then back to 0;
    3. seeded space-filling waypoints through the interior: a scrambled Halton
       sequence in [0, max]³ (``scipy.stats.qmc.Halton``, seeded by ``seed``), whose
       successive points lie far apart, so the ramps between them cross the cube;
       each held ``hold_s``, until ``n_samples`` samples (the last ramp is cut there).

    Parts 1 and 2 do not depend on the seed and must fit in ``n_samples``. Every
    pressure lies in [0, max] (the ramps join points of the cube) and no channel
    moves faster than ``rate_kpa_per_s``. Returns sample times ``(n,)`` [s] and
    commanded pressures ``(n, 3)`` [kPa], through :func:`checked_schedule`.
    """
    checks.integer("n_samples", n_samples, 2)
    checks.integer("ring_points", ring_points, 3)
    checks.integer("seed", seed, 0)
    checks.positive("sample_rate_hz", sample_rate_hz)
    _check_max_pressure(max_pressure_kpa)
    pieces, current = [np.zeros((1, 3))], np.zeros(3)

    def go(target: NDArray, hold: float) -> None:
        nonlocal current
        pieces.append(ramp(current, target, sample_rate_hz, rate_kpa_per_s, hold))
        current = target

    for knot in SPATIAL_KNOTS:
        go(max_pressure_kpa * np.asarray(knot, dtype=float), hold_s)
    for level in SPATIAL_RING_LEVELS:
        for point in max_pressure_kpa * pressure_ring(level, ring_points):
            go(point, 0.0)
    go(np.zeros(3), hold_s)
    fixed = sum(len(piece) for piece in pieces)
    if fixed > n_samples:
        raise ValueError(
            f"n_samples = {n_samples} is shorter than the schedule's fixed part ({fixed} "
            f"samples at {sample_rate_hz:g} Hz and {rate_kpa_per_s:g} kPa/s): ask for more"
        )
    from scipy.stats import qmc  # here: importing scipy.stats costs every kernel 0.4 s

    halton = qmc.Halton(3, rng=np.random.default_rng(seed))
    total = fixed
    while total < n_samples:
        go(max_pressure_kpa * halton.random(1)[0], hold_s)
        total += len(pieces[-1])
    pressures = np.vstack(pieces)[:n_samples]
    return checked_schedule(np.arange(n_samples) / sample_rate_hz, pressures, least=2)


def cube_coverage(
    commands_kpa: ArrayLike, max_pressure_kpa: float, cells_per_axis: int = 5
) -> float:
    """The share of the cells of a ``cells_per_axis``³ grid over [0, max]³ that a schedule's
    commands ``(n, 3)`` [kPa] visit (a sample on a cell boundary counts for the cell above,
    the maximum for the top cell)."""
    checks.positive("max_pressure_kpa", max_pressure_kpa)
    checks.integer("cells_per_axis", cells_per_axis, 1)
    commands = np.asarray(commands_kpa, dtype=float)
    if commands.ndim != 2 or commands.shape[1] != 3 or not np.isfinite(commands).all():
        raise ValueError(f"commands must be finite (n, 3) pressures, got shape {commands.shape}")
    cells = np.clip(
        np.floor(commands / max_pressure_kpa * cells_per_axis), 0, cells_per_axis - 1
    ).astype(int)
    visited = np.unique(cells @ [cells_per_axis**2, cells_per_axis, 1])
    return len(visited) / cells_per_axis**3
