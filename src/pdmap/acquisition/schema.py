"""The column schema: the one description of a training vector x^k (equation 4).

A :class:`Schema` names each column of a dataset or map, with its unit, its
role and the range its values plausibly take. Code addresses columns by name
(``schema.take(X, "p1_kpa")``), never by position, and the units checks come
from the schema (:meth:`Schema.check`), so a dataset of any width is checked,
or told why it cannot be.

* :data:`PLANAR`: the paper's [p1, p23, λ, κ], chambers 2 and 3 tied together;
* :data:`SPATIAL`: [p1, p2, p3, λ, κx, κy], three independent chambers and the
  curvature vector (never the bending direction ψ itself, which is circular);
* :meth:`Schema.from_names`: a lab's own columns (``tip_y_mm``), their unit
  read from the name's suffix;
* :meth:`Schema.with_history`: any of these with lagged copies of columns.

Pressure columns say which chambers they stand for: p23 is **the mean of the
pressures of chambers 2 and 3**, on every rig, live and replayed
(:meth:`Schema.vector`), and a command for p23 sets both chambers to it
(:meth:`Schema.chamber_command`).
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pdmap import checks
from pdmap.errors import UnitsWarning

#: What a column is: a commanded or a measured pressure, a shape coordinate, or a
#: lagged copy of another column (memory).
ROLES = ("command", "pressure", "shape", "history")
#: Unit of a column, from the suffix of its name (the longest suffix that matches).
UNIT_SUFFIXES = {"_per_mm": "1/mm", "_kpa": "kPa", "_mm": "mm", "_rad": "rad", "_s": "s"}
#: Plausible values in each unit for a soft continuum segment (wider ones can be declared).
PLAUSIBLE = {
    "kPa": (-1.0, 1000.0),  # gauge pressure; 10 bar is far above any elastomer segment
    "mm": (-2000.0, 2000.0),
    "1/mm": (-0.2, 0.2),  # a 5 mm bend radius
    "rad": (-2 * np.pi, 2 * np.pi),
    "s": (0.0, 1e7),
}


def unit_of(name: str) -> str | None:
    """The unit a column name declares by its suffix (``lambda_mm`` → mm), or None."""
    for suffix, unit in UNIT_SUFFIXES.items():  # "_per_mm" before "_mm"
        if name.endswith(suffix):
            return unit
    return None


@dataclass(frozen=True)
class Column:
    """One column of a training vector.

    ``chambers`` (pressure columns): the chambers (0-based) whose mean pressure the
    column holds; ``lag``/``source`` (history columns): the column this one copies,
    ``lag`` samples back.
    """

    name: str
    role: str
    label: str
    unit: str | None = None
    plausible: tuple[float, float] | None = None
    chambers: tuple[int, ...] = ()
    lag: int = 0
    source: str | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(
                f"column {self.name!r}: role must be one of {ROLES}, got {self.role!r}"
            )
        if self.unit is None:
            object.__setattr__(self, "unit", unit_of(self.name))
        if self.plausible is None and self.unit is not None:
            object.__setattr__(self, "plausible", PLAUSIBLE[self.unit])


def pressure(name: str, chambers: Sequence[int], label: str) -> Column:
    return Column(name, "pressure", label, chambers=tuple(chambers))


def shape(name: str, label: str, plausible: tuple[float, float] | None = None) -> Column:
    return Column(name, "shape", label, plausible=plausible)


#: A backbone shorter than 2 cm is more likely a length in cm or inches than a soft segment.
LAMBDA = shape("lambda_mm", "λ [mm]", plausible=(20.0, 2000.0))
#: Bending tighter than a 20 mm radius is more likely a curvature in 1/cm (warned, not refused).
TIGHT_BEND_PER_MM = 0.05


@dataclass(frozen=True)
class Schema:
    """Named columns of a training vector, in order."""

    columns: tuple[Column, ...]
    name: str = "custom"

    def __post_init__(self) -> None:
        names = [c.name for c in self.columns]
        if len(set(names)) != len(names):
            raise ValueError(f"schema {self.name!r}: column names repeat: {names}")
        if not names:
            raise ValueError("a schema needs at least one column")

    # -- names ---------------------------------------------------------------------------
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    def __len__(self) -> int:
        return len(self.columns)

    def __getitem__(self, name: str) -> Column:
        return self.columns[self.index(name)[0]]

    @property
    def pressures(self) -> tuple[str, ...]:
        """Names of the pressure columns (commanded or measured), in order."""
        return tuple(c.name for c in self.columns if c.role in ("command", "pressure"))

    @property
    def shape(self) -> tuple[str, ...]:
        """Names of the shape columns, in order."""
        return tuple(c.name for c in self.columns if c.role == "shape")

    @property
    def labels(self) -> dict[str, str]:
        """Axis label of each column, e.g. ``"λ [mm]"``."""
        return {c.name: c.label for c in self.columns}

    def index(self, *names: str | Iterable[str]) -> list[int]:
        """Positions of the named columns (names, or one sequence of names)."""
        flat = [n for item in names for n in ([item] if isinstance(item, str) else item)]
        unknown = [n for n in flat if n not in self.names]
        if unknown:
            raise ValueError(
                f"schema {self.name!r} has no column {unknown[0]!r}; its columns: {list(self.names)}"
            )
        return [self.names.index(n) for n in flat]

    def take(self, X: ArrayLike, *names: str | Iterable[str]) -> NDArray[np.float64]:
        """The named columns of X, ``(n, k)`` (``(n,)`` for a single name given as a string)."""
        data = self._rows(X)
        index = self.index(*names)
        single = len(names) == 1 and isinstance(names[0], str)
        return data[:, index[0]] if single else data[:, index]

    def query(self, n: int | None = None, **known: ArrayLike) -> NDArray[np.float64]:
        """Rows for :meth:`pdmap.SOM.complete`: the given columns filled, the others NaN.

        ``PLANAR.query(lambda_mm=λ, kappa_per_mm=κ)`` asks for the pressures of a shape.
        """
        self.index(list(known))
        values = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in known.items()}
        size = n if n is not None else max((len(v) for v in values.values()), default=1)
        out = np.full((size, len(self)), np.nan)
        for name, column in values.items():
            out[:, self.names.index(name)] = column
        return out

    # -- the training vector -------------------------------------------------------------
    def vector(self, chamber_kpa: ArrayLike, shape: ArrayLike) -> NDArray[np.float64]:
        """Training vectors from chamber pressures ``(n, n_chambers)`` and shapes ``(n, k)``.

        Each pressure column takes the mean pressure of its chambers (p23 = (p2 + p3) / 2);
        ``shape`` gives the schema's shape columns in order. Schemas with history
        columns are built with :meth:`with_history` from vectors without them.
        """
        p = np.atleast_2d(np.asarray(chamber_kpa, dtype=float))
        q = np.asarray(shape, dtype=float)
        if any(c.role == "history" for c in self.columns):
            raise ValueError("build the vector without history, then add it (with_history)")
        if p.ndim != 2 or q.shape != (len(p), len(self.shape)):
            raise ValueError(
                f"expected chamber pressures (n, chambers) and shapes (n, {len(self.shape)}) "
                f"{self.shape}, one row per sample; got {p.shape} and {q.shape}"
            )
        out = np.empty((len(p), len(self)))
        shapes = iter(range(q.shape[1]))
        for j, column in enumerate(self.columns):
            if column.role == "shape":
                out[:, j] = q[:, next(shapes)]
            else:
                if max(column.chambers, default=-1) >= p.shape[1] or not column.chambers:
                    raise ValueError(
                        f"column {column.name!r} stands for chambers {column.chambers}; "
                        f"pressures were given for {p.shape[1]}"
                    )
                out[:, j] = p[:, list(column.chambers)].mean(axis=1)
        return out

    def chamber_command(self, X_pressures: ArrayLike, n_chambers: int = 3) -> NDArray[np.float64]:
        """Chamber pressures ``(n, n_chambers)`` that realise the schema's pressure columns.

        ``X_pressures`` holds the pressure columns in order (``(n, len(pressures))``);
        each chamber takes the value of the column that stands for it (p23 → p2 = p3).
        """
        values = np.atleast_2d(np.asarray(X_pressures, dtype=float))
        if values.shape[1] != len(self.pressures):
            raise ValueError(
                f"expected {len(self.pressures)} pressures {self.pressures}, got {values.shape[1]}"
            )
        needed = 1 + max(max(self[n].chambers, default=-1) for n in self.pressures)
        if checks.integer("n_chambers", n_chambers, least=1) < needed:
            raise ValueError(f"schema {self.name!r} drives {needed} chambers, not {n_chambers}")
        out = np.full((len(values), n_chambers), np.nan)
        for j, name in enumerate(self.pressures):
            for chamber in self[name].chambers:
                out[:, chamber] = values[:, j]
        if np.isnan(out).all(axis=0).any():
            missing = np.flatnonzero(np.isnan(out).all(axis=0)).tolist()
            raise ValueError(f"schema {self.name!r} commands no pressure for chambers {missing}")
        return out

    # -- checks --------------------------------------------------------------------------
    def check(
        self, X: ArrayLike, source: str = "data", max_pressure_kpa: float | None = None
    ) -> list[str]:
        """Warn (:class:`UnitsWarning`) about values implausible for each column's unit.

        Returns the messages. A table of the wrong width is an error, never a
        silent pass; a column whose unit is unknown is named in a warning as
        unchecked. ``max_pressure_kpa``: the rig's limit, if known.
        """
        data = self._rows(X)
        messages = []
        for j, column in enumerate(self.columns):
            messages += _findings(column, data[:, j], source, max_pressure_kpa)
        for message in messages:
            warnings.warn(message, UnitsWarning, stacklevel=2)
        return messages

    def _rows(self, X: ArrayLike) -> NDArray[np.float64]:
        data = np.asarray(X, dtype=float)
        if data.ndim != 2 or data.shape[1] != len(self):
            raise ValueError(
                f"schema {self.name!r} has {len(self)} columns {list(self.names)}; "
                f"got an array of shape {data.shape}"
            )
        return data

    # -- other schemas -------------------------------------------------------------------
    def with_history(self, lags: Sequence[int], columns: Sequence[str]) -> Schema:
        """This schema followed by, for each lag l and column c, ``lag<l>_<c>`` (see
        :func:`pdmap.acquisition.history.with_history` for the values)."""
        self.index(list(columns))
        lags = [checks.integer("lag", lag, least=1) for lag in lags]
        extra = tuple(
            replace(
                self[c],
                name=f"lag{lag}_{c}",
                role="history",
                lag=int(lag),
                source=c,
                label=f"{self[c].label} (t - {lag})",
            )
            for lag in lags
            for c in columns
        )
        return Schema(self.columns + extra, f"{self.name}+history")

    @classmethod
    def from_names(cls, names: Sequence[str], name: str = "custom") -> Schema:
        """The schema of a table with these column names: pdmap's own columns as
        :data:`KNOWN` defines them, a lab's own (``tip_y_mm``) by their suffix (pressures,
        ``_kpa``, stand for chambers in the order they come; the rest are shape)."""
        if any(not isinstance(n, str) or not n.strip() for n in names):
            raise ValueError(f"column names must be non-empty text, got {list(names)}")
        # chambers: pdmap's own pressure columns say theirs; a lab's own take the next free one
        taken = {c for n in names if n in KNOWN for c in KNOWN[n].chambers}
        free = (k for k in range(len(names) + len(taken) + 1) if k not in taken)
        columns = []
        for column_name in names:
            history = re.fullmatch(r"lag(\d+)_(.+)", column_name)
            if column_name in KNOWN:
                column = KNOWN[column_name]
            elif history:
                base = history[2]
                template = KNOWN.get(base) or Column(base, "shape", base)
                column = replace(
                    template, name=column_name, role="history", lag=int(history[1]), source=base
                )
            elif unit_of(column_name) == "kPa":
                column = pressure(column_name, (next(free),), f"{column_name[:-4]} [kPa]")
            else:
                unit = unit_of(column_name)
                label = f"{column_name} [{unit}]" if unit else column_name
                column = Column(column_name, "shape", label)
            columns.append(column)
        return cls(tuple(columns), name)


def _findings(
    column: Column, values: NDArray, source: str, max_pressure_kpa: float | None
) -> list[str]:
    """What is implausible about one column's values for its unit."""
    name, unit = column.name, column.unit
    finite = values[np.isfinite(values)]
    if column.plausible is None or not finite.size:
        why = (
            "no unit pdmap knows (suffixes " + ", ".join(UNIT_SUFFIXES) + ")"
            if column.plausible is None
            else "no finite values"
        )
        return [f"{source}: {name}: {why}; not checked for plausibility"]
    low, high = float(finite.min()), float(finite.max())
    lo, hi = column.plausible
    found = []
    if unit == "kPa":
        if low < lo:
            found.append(
                f"{source}: {name} has {low:g} kPa: gauge pressures are not negative (a sensor offset, or vacuum?)"
            )
        if high > hi:
            found.append(
                f"{source}: {name} reaches {high:g} kPa: pressures in Pa? (1 kPa = 1000 Pa)"
            )
        elif 0 < high < 5.0:
            found.append(
                f"{source}: {name} never exceeds {high:g} kPa: pressures in bar or MPa? (1 bar = 100 kPa)"
            )
        if max_pressure_kpa is not None and high > max_pressure_kpa * 1.02:
            found.append(
                f"{source}: {name} reaches {high:g} kPa, above the configured maximum {max_pressure_kpa:g} kPa"
            )
    elif unit == "mm":
        top = float(np.abs(finite).max())
        if top < max(lo, 5.0):  # a backbone's lower bound, or a few mm for any length
            found.append(
                f"{source}: {name} never exceeds {top:g}: lengths in m, cm or inches? "
                f"({name} is in mm)"
            )
        elif top > max(abs(lo), abs(hi)):
            found.append(
                f"{source}: {name} reaches {top:g}: lengths in µm or px? ({name} is in mm)"
            )
        if lo > 0 and low <= 0:
            found.append(f"{source}: {name} has {low:g}: a backbone length must be positive")
    elif unit == "1/mm":
        top = float(np.abs(finite).max())
        if top > hi:
            found.append(
                f"{source}: {name} reaches {top:g}: curvature in 1/m? ({name} is in 1/mm; 1/m = 0.001 1/mm)"
            )
        elif top > TIGHT_BEND_PER_MM:
            found.append(
                f"{source}: {name} reaches {top:g}, a bend radius of {1 / top:.0f} mm: curvature "
                f"in 1/cm? ({name} is in 1/mm; 1/cm = 0.1 1/mm)"
            )
    elif low < lo or high > hi:
        found.append(
            f"{source}: {name} spans {low:g} .. {high:g} {unit}, outside the plausible {lo:g} .. {hi:g}"
        )
    return found


#: The planar schema of the paper: x = [p1, p23, λ, κ] (equation 4), κ signed (pdmap.physics.kinematics).
PLANAR = Schema(
    (
        pressure("p1_kpa", (0,), "p1 [kPa]"),
        pressure("p23_kpa", (1, 2), "p23 [kPa]"),
        LAMBDA,
        shape("kappa_per_mm", "κ [1/mm]"),
    ),
    "planar",
)
#: Three independent chambers and the curvature vector: x = [p1, p2, p3, λ, κx, κy].
SPATIAL = Schema(
    (
        pressure("p1_kpa", (0,), "p1 [kPa]"),
        pressure("p2_kpa", (1,), "p2 [kPa]"),
        pressure("p3_kpa", (2,), "p3 [kPa]"),
        LAMBDA,
        shape("kappa_x_per_mm", "κx [1/mm]"),
        shape("kappa_y_per_mm", "κy [1/mm]"),
    ),
    "spatial",
)
#: Every column pdmap defines, by name.
KNOWN = {c.name: c for schema in (PLANAR, SPATIAL) for c in schema.columns}
