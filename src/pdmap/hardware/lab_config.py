"""The lab rig's configuration: a declarative model of the file, checked once, key by key.

A lab writes one file (TOML, so that it can comment it; JSON still loads)::

    failsafe_ms = 1000                       # the Phidget failsafe: 0 V if the process dies

    [valves]
    part_number = "VPPE-3-1-1/8-2-010-E1"   # a 2-bar VPPE, 0-10 V setpoint
    outputs = [{serial = 527000, channel = 0}, {serial = 527000, channel = 1},
               {serial = 527000, channel = 2}]   # one per chamber: 1 to 8 of them
    inputs = [{serial = 527100, channel = 0}, {serial = 527100, channel = 1},
              {serial = 527100, channel = 2}]    # none, or one per output

    [robot]
    max_pressure_kpa = 120

    [camera]
    serial = "843112070000"
    width = 640                              # optional: a colour + depth mode (CAMERA_MODES)
    height = 480
    fps = 30

    [calibration]
    base_px = [320, 60]
    tangent = [0, 1]
    normal = [-1, 0]

    [vision]
    marker_green_margin = 60

    [spatial]                                # optional: a depth camera measuring in 3-D
    rotation = [[1, 0, 0], [0, -0.6428, 0.7660], [0, -0.7660, -0.6428]]
    translation_mm = [0, -57.5, 548.2]       # X_c = R x + t: the base frame in the camera's
    body_radius_mm = 15
    marker_radius_mm = 7

Every section is a pydantic model that forbids keys it does not declare;
types and ranges are declared once, on the fields. An error names the file,
the key path and the problem; an unknown key gets the closest known one, a
key in the wrong section the section it belongs to.

A robot may have 1 to :data:`~pdmap.hardware.valves.MAX_CHAMBERS` chambers, one output
each (and none or one input each): the valve bank, jogging, holding and venting work for
any of them. What needs the paper's three chambers (the babbling schedules, recorded
sessions) asks :meth:`LabConfig.require_chambers`, which names the file and the problem. The checks that concern
the objects built from the file (:class:`LabConfig`, :class:`pdmap.hardware.valves.ValveBank`,
:class:`pdmap.vision.Calibration`, :class:`pdmap.vision3d.CameraPose`) are theirs, so code
that builds them without a file gets them too.

The optional ``[spatial]`` section makes the rig a 3-D one (:attr:`LabConfig.spatial`, a
:class:`pdmap.vision3d.SpatialCalibration`): the camera's pose (``rotation`` R, three rows,
and ``translation_mm`` t of the robot's base frame in camera coordinates, X_c = R x + t),
the body's and the tip marker's radii and, optionally, the workspace a measurement must fall
in. It needs three outputs (the spatial babbling drives three independent chambers). A
rotation off orthonormal by at most :data:`ROTATION_TOLERANCE` (one typed to three decimals)
is replaced by the nearest rotation; values that look like another unit (a translation in
metres, radii in metres) load with a :class:`pdmap.errors.UnitsWarning` naming the key.
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, get_origin

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    ValidationError,
    model_validator,
)

from pdmap import checks
from pdmap.errors import UnitsWarning
from pdmap.hardware.valves import (
    FAILSAFE_RANGE_MS,
    MAX_CHAMBERS,
    Channel,
    ValveBank,
    ValveModel,
    valve_model,
)
from pdmap.vision import Calibration, Segmentation
from pdmap.vision3d import CameraPose, SpatialCalibration


def _integer(low: int, high: int | None = None) -> BeforeValidator:
    def check(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"must be an integer, got {value!r}")  # noqa: TRY004 (pydantic wants ValueError)
        if value < low or (high is not None and value > high):
            raise ValueError(
                f"must lie in {low} .. {high if high is not None else '∞'}, got {value}"
            )
        return value

    return BeforeValidator(check)


def _number(positive: bool) -> BeforeValidator:
    def check(value: Any) -> float:
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not math.isfinite(value)
        ):
            raise ValueError(f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise ValueError(f"must be positive, got {value}")
        return float(value)

    return BeforeValidator(check)


def _pair(value: Any) -> Any:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise ValueError(f"must be a list of 2 numbers, got {value!r}")
    return value


def _triple(value: Any) -> Any:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ValueError(f"must be a list of 3 numbers, got {value!r}")
    return value


def _three_rows(value: Any) -> Any:
    if not isinstance(value, list | tuple) or len(value) != 3:
        raise ValueError(f"must be 3 rows of 3 numbers (a 3x3 matrix), got {value!r}")
    return value


def _text(value: Any) -> str:
    if not isinstance(value, str):
        raise ValueError(f"must be a string, got {value!r}")  # noqa: TRY004 (as above)
    return value


Integer = Annotated[int, _integer(0)]
Channel3 = Annotated[int, _integer(0, 2)]  # a colour channel of a BGR image
Positive = Annotated[float, _number(positive=True)]
Finite = Annotated[float, _number(positive=False)]
Pair = Annotated[tuple[Finite, Finite], BeforeValidator(_pair)]
Triple = Annotated[tuple[Finite, Finite, Finite], BeforeValidator(_triple)]
Text = Annotated[str, BeforeValidator(_text)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ChannelSection(_Section):
    """One Phidget channel: the board's serial number, the channel, the VINT hub port (-1: none)."""

    serial: Integer
    channel: Annotated[int, _integer(0, 63)]
    hub_port: Annotated[int, _integer(-1, 63)] = -1


def _channels(least: int) -> BeforeValidator:
    """A list of ``least`` to :data:`MAX_CHAMBERS` channels, one per chamber."""

    def check(value: Any) -> Any:
        if not isinstance(value, list):
            raise ValueError("must be a list of channels")  # noqa: TRY004 (as above)
        if not least <= len(value) <= MAX_CHAMBERS:
            raise ValueError(
                f"need {least} to {MAX_CHAMBERS} channels (one per chamber), got {len(value)}"
            )
        return value

    return BeforeValidator(check)


def _distinct(channels: tuple[ChannelSection, ...]) -> tuple[ChannelSection, ...]:
    seen: dict[tuple[int, int, int], int] = {}
    for i, ch in enumerate(channels):
        key = (ch.serial, ch.hub_port, ch.channel)
        if key in seen:
            raise ValueError(f"[{i}]: same serial, hub port and channel as [{seen[key]}]")
        seen[key] = i
    return channels


def _part_number(value: Any) -> str:
    return valve_model(_text(value)).part_number  # a ValueError says what it knows


class ValvesSection(_Section):
    """The valves: the Festo part number, the outputs driving them, their actual-value inputs."""

    part_number: Annotated[str, BeforeValidator(_part_number)]
    outputs: Annotated[tuple[ChannelSection, ...], _channels(1), AfterValidator(_distinct)]
    inputs: Annotated[tuple[ChannelSection, ...], _channels(0), AfterValidator(_distinct)] = ()
    input_gain: Positive = 1.0


class RobotSection(_Section):
    max_pressure_kpa: Positive


#: Resolutions a RealSense D400 streams both colour and depth at (the camera streams the two
#: at one size, depth then aligned to colour), and their frame rates.
CAMERA_MODES = {
    (424, 240): (6, 15, 30, 60, 90),
    (640, 360): (6, 15, 30, 60, 90),
    (640, 480): (6, 15, 30, 60, 90),
    (848, 480): (6, 15, 30, 60, 90),
    (1280, 720): (6, 15, 30),
}


class CameraSection(_Section):
    serial: Text | None = None
    width: Annotated[int, _integer(1)] = 640
    height: Annotated[int, _integer(1)] = 480
    fps: Annotated[int, _integer(1)] = 30

    @model_validator(mode="after")
    def _a_mode_the_camera_has(self) -> CameraSection:
        rates = CAMERA_MODES.get((self.width, self.height))
        if rates is None:
            modes = ", ".join(f"{w}x{h}" for w, h in CAMERA_MODES)
            raise ValueError(
                f"{self.width}x{self.height} is not a colour + depth mode of a RealSense "
                f"D400; use one of {modes}"
            )
        if self.fps not in rates:
            raise ValueError(
                f"{self.fps} fps is not a rate of the {self.width}x{self.height} mode; use one of {rates}"
            )
        return self


class CalibrationSection(_Section):
    base_px: Pair
    tangent: Pair = (0.0, 1.0)
    normal: Pair = (-1.0, 0.0)
    mm_per_px: Positive | None = None
    lambda_range_mm: Pair = (30.0, 500.0)
    max_abs_kappa_per_mm: Positive = 0.05
    body_diameter_mm: Positive | None = None
    marker_diameter_mm: Positive | None = None


class VisionSection(_Section):
    """Colour rules (:class:`pdmap.vision.Segmentation`), each optional."""

    body_red_minus_blue: Annotated[int, _integer(-255, 255)] = 110
    body_red_min: Annotated[int, _integer(-255, 255)] = 150
    marker_green_margin: Annotated[int, _integer(-255, 255)] = 80
    marker_green_min: Annotated[int, _integer(-255, 255)] = 120
    body_channels: tuple[Channel3, Channel3, Channel3] = (0, 1, 2)
    marker_channels: tuple[Channel3, Channel3, Channel3] = (0, 1, 2)


#: Chambers a spatial (3-D) rig drives: the spatial babbling's p1, p2, p3.
SPATIAL_CHAMBERS = 3


def _why_spatial_chambers(n: int) -> str:
    return (
        f"3-D babbling drives three independent chambers (p1, p2, p3, one each), and "
        f"valves.outputs has {n}; remove [spatial] to jog or hold this robot"
    )


#: How far from orthonormal (the largest entry of RᵀR − I) a configured rotation may be; the
#: nearest rotation replaces it (a rotation typed to three decimals is about 2e-4 off).
ROTATION_TOLERANCE = 1e-3


def _proper_rotation(rows: tuple[tuple[float, float, float], ...]) -> tuple:
    """``rows`` as given if :class:`CameraPose` takes them; else, within
    :data:`ROTATION_TOLERANCE` of orthonormal and not a mirror, the nearest rotation
    (U Vᵀ of the singular value decomposition); else a ValueError saying what is wrong."""
    r = np.asarray(rows, dtype=float)
    off = float(np.abs(r.T @ r - np.eye(3)).max())
    if off > ROTATION_TOLERANCE:
        raise ValueError(
            f"not a rotation: RᵀR differs from I by up to {off:.2g} (rows must have unit "
            f"length and be at right angles; give them to 3 decimals or better)"
        )
    if np.linalg.det(r) < 0:
        raise ValueError(
            "det R = -1: a mirror image, not a camera pose (one row has the wrong sign)"
        )
    try:
        CameraPose(rows, (0.0, 0.0, 0.0))
    except ValueError:
        u, _, vt = np.linalg.svd(r)
        return tuple(map(tuple, (u @ vt).tolist()))
    return rows


def _workspace(value: tuple[float, float]) -> tuple[float, float]:
    low, high = value
    if not 0 <= low < high:
        raise ValueError(f"must be (low, high) with 0 <= low < high, got {list(value)}")
    return value


class SpatialSection(_Section):
    """The depth camera's pose in the robot's base frame, the radii and the workspace
    (:class:`pdmap.vision3d.SpatialCalibration`): present, the rig measures in 3-D."""

    rotation: Annotated[
        tuple[Triple, Triple, Triple],
        BeforeValidator(_three_rows),
        AfterValidator(_proper_rotation),
    ]
    translation_mm: Triple
    body_radius_mm: Positive
    marker_radius_mm: Positive
    lambda_range_mm: Annotated[Pair, AfterValidator(_workspace)] = (30.0, 500.0)
    max_abs_kappa_per_mm: Positive = 0.05


#: Values of ``[spatial]`` that load but look like another unit: key, test, what it suggests.
SPATIAL_UNITS_CHECKS = (
    (
        "translation_mm",
        lambda s: float(np.linalg.norm(s.translation_mm)) < 5.0,
        "the camera less than 5 mm from the base: is it given in metres, not mm?",
    ),
    (
        "translation_mm",
        lambda s: float(np.linalg.norm(s.translation_mm)) > 5000.0,
        (
            "the camera over 5 m from the base, beyond a RealSense's depth range: is it "
            "given in µm, not mm?"
        ),
    ),
    (
        "body_radius_mm",
        lambda s: s.body_radius_mm < 1.0,
        "a body under 1 mm in radius: is it given in metres, not mm?",
    ),
    (
        "marker_radius_mm",
        lambda s: s.marker_radius_mm < 1.0,
        "a marker under 1 mm in radius: is it given in metres, not mm?",
    ),
    (
        "lambda_range_mm",
        lambda s: s.lambda_range_mm[1] < 5.0,
        "lengths under 5 mm: are they given in metres, not mm?",
    ),
    (
        "max_abs_kappa_per_mm",
        lambda s: s.max_abs_kappa_per_mm > 1.0,
        "a bend radius under 1 mm: is the curvature given in 1/m, not 1/mm?",
    ),
)


class LabFile(_Section):
    """The whole file."""

    valves: ValvesSection
    robot: RobotSection
    calibration: CalibrationSection
    camera: CameraSection = CameraSection()
    vision: VisionSection = VisionSection()
    spatial: SpatialSection | None = None
    failsafe_ms: Annotated[int, _integer(*FAILSAFE_RANGE_MS)] = 1000

    @model_validator(mode="after")
    def _within_the_valve(self) -> LabFile:
        n_out, n_in = len(self.valves.outputs), len(self.valves.inputs)
        if n_in not in (0, n_out):
            raise ValueError(f"valves.inputs: need none or one per output ({n_out}), got {n_in}")
        full_scale = valve_model(self.valves.part_number).full_scale_kpa
        if self.robot.max_pressure_kpa > full_scale:
            raise ValueError(
                f"robot.max_pressure_kpa: {self.robot.max_pressure_kpa} kPa exceeds the valve's "
                f"{full_scale} kPa"
            )
        x, y = self.calibration.base_px
        if not (0 <= x < self.camera.width and 0 <= y < self.camera.height):
            raise ValueError(
                f"calibration.base_px: ({x:g}, {y:g}) lies outside the "
                f"{self.camera.width}x{self.camera.height} image"
            )
        if self.spatial is not None and n_out != SPATIAL_CHAMBERS:
            raise ValueError(f"spatial: {_why_spatial_chambers(n_out)}")
        return self


def _sections(model: type[BaseModel], prefix: str = "") -> dict[str, set[str]]:
    """Every key each section may hold ("" is the top level; lists of sections end in [])."""
    keys = {prefix: set(model.model_fields)}
    for name, info in model.model_fields.items():
        inner = _section_of(info.annotation)
        if inner is not None:
            many = get_origin(info.annotation) is tuple  # a list of sections, not one
            keys |= _sections(inner, f"{prefix}.{name}".lstrip(".") + ("[]" if many else ""))
    return keys


def _section_of(annotation: Any) -> type[BaseModel] | None:
    """The section model an annotation holds, directly or as tuple[Section, ...]."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in getattr(annotation, "__args__", ()):
        found = _section_of(arg)
        if found is not None:
            return found
    return None


#: Every key the lab configuration may hold, by section (from the models above).
LAB_CONFIG_KEYS = _sections(LabFile)


@dataclass(frozen=True)
class LabConfig:
    """What the lab rig needs to know, read from a file by :func:`load_lab_config`."""

    valve_part_number: str
    outputs: tuple[Channel, ...]
    max_pressure_kpa: float
    calibration: Calibration
    inputs: tuple[Channel, ...] = ()
    input_gain: float = 1.0  # valve volts per volt read on the inputs (2.0 behind a 2:1 divider)
    camera_serial: str | None = None
    failsafe_ms: int = 1000
    camera_width: int = 640
    camera_height: int = 480
    camera_fps: int = 30
    #: the depth camera's 3-D calibration (``[spatial]``): the rig measures in 3-D; None: planar
    spatial: SpatialCalibration | None = None
    #: the file it was read from (:func:`load_lab_config`), named by its errors; None: built in code
    source: Path | None = field(default=None, compare=False)
    full_scale_kpa: float = field(init=False)
    valve: ValveModel = field(init=False)  # what the part number's signals mean

    def __post_init__(self) -> None:
        """The checks of the configuration file, for a configuration built in code too."""
        object.__setattr__(self, "valve", valve_model(self.valve_part_number))
        object.__setattr__(self, "full_scale_kpa", self.valve.full_scale_kpa)
        checks.positive("max_pressure_kpa", self.max_pressure_kpa)
        if self.max_pressure_kpa > self.full_scale_kpa:
            raise ValueError(
                f"max_pressure_kpa = {self.max_pressure_kpa} exceeds the "
                f"{self.valve_part_number}'s full scale of {self.full_scale_kpa} kPa"
            )
        low, high = FAILSAFE_RANGE_MS
        if not low <= checks.integer("failsafe_ms", self.failsafe_ms, least=None) <= high:
            raise ValueError(f"failsafe_ms must lie in {low}-{high} ms, got {self.failsafe_ms}")
        checks.positive("input_gain", self.input_gain)
        n_out, n_in = len(self.outputs), len(self.inputs)
        if not 1 <= n_out <= MAX_CHAMBERS or n_in not in (0, n_out):
            raise ValueError(
                f"need 1 to {MAX_CHAMBERS} output channels (one per chamber) and none or one "
                f"input channel per output, got {n_out} and {n_in}"
            )
        if self.spatial is not None:
            if not isinstance(self.spatial, SpatialCalibration):
                raise TypeError(
                    f"spatial must be a SpatialCalibration or None, got {type(self.spatial).__name__}"
                )
            if n_out != SPATIAL_CHAMBERS:
                raise ValueError(f"spatial: {_why_spatial_chambers(n_out)}")

    @property
    def n_chambers(self) -> int:
        """How many chambers the configuration drives (one output each)."""
        return len(self.outputs)

    def require_chambers(self, n: int, purpose: str) -> LabConfig:
        """This configuration, if it drives ``n`` chambers; else a ValueError naming the file,
        the key and the problem (``purpose``: what needs ``n``, e.g. "the planar babbling
        drives 3 chambers ...")."""
        if self.n_chambers != n:
            where = f"{self.source}: " if self.source is not None else ""
            chambers = f"{self.n_chambers} chamber{'s' if self.n_chambers != 1 else ''}"
            raise ValueError(
                f"{where}valves.outputs: {purpose}, and this configuration has {chambers} "
                f"(one output each). Jogging, holding and venting work with any number "
                f"(pdmap jog), and a robot's own data can be imported and mapped "
                f"(docs/lab.md); pdmap's babbling and recorded sessions need {n}"
            )
        return self


def load_lab_config(path: str | Path) -> LabConfig:
    """Read and validate a lab configuration (``.toml``, or JSON); every error names the file
    and the key (see the module's docstring for the file)."""
    path = Path(path)
    raw = _read(path)
    try:
        parsed = LabFile.model_validate(raw)
    except ValidationError as error:
        # every problem, a misspelt or misplaced key first (it often explains a "missing")
        found = sorted(error.errors(), key=lambda e: _PRIORITY.get(e["type"], 2))
        raise ValueError(f"{path}: " + "; ".join(_explain(e) for e in found[:5])) from None
    try:
        calibration = _calibration(parsed)
    except ValueError as error:
        raise ValueError(f"{path}: calibration: {error}") from None
    spatial = parsed.spatial
    if spatial is not None:
        for key, implausible, why in SPATIAL_UNITS_CHECKS:
            if implausible(spatial):
                warnings.warn(
                    f"{path}: spatial.{key} = {_shown(getattr(spatial, key))}: {why}",
                    UnitsWarning,
                    stacklevel=2,
                )
    valves = parsed.valves
    return LabConfig(
        valve_part_number=valves.part_number,
        outputs=tuple(Channel(c.serial, c.channel, c.hub_port) for c in valves.outputs),
        inputs=tuple(Channel(c.serial, c.channel, c.hub_port) for c in valves.inputs),
        input_gain=valves.input_gain,
        max_pressure_kpa=parsed.robot.max_pressure_kpa,
        calibration=calibration,
        camera_serial=parsed.camera.serial,
        failsafe_ms=parsed.failsafe_ms,
        camera_width=parsed.camera.width,
        camera_height=parsed.camera.height,
        camera_fps=parsed.camera.fps,
        spatial=None if spatial is None else _spatial(spatial, calibration.segmentation),
        source=path,
    )


def _shown(value: Any) -> str:
    """A key's value as the file writes it (a list for a tuple)."""
    return json.dumps(list(value) if isinstance(value, tuple) else value)


def _spatial(section: SpatialSection, segmentation: Segmentation) -> SpatialCalibration:
    """The 3-D calibration of a checked ``[spatial]`` section, with ``[vision]``'s colours."""
    return SpatialCalibration(
        CameraPose(section.rotation, section.translation_mm),
        body_radius_mm=section.body_radius_mm,
        marker_radius_mm=section.marker_radius_mm,
        lambda_range_mm=section.lambda_range_mm,
        max_abs_kappa_per_mm=section.max_abs_kappa_per_mm,
        segmentation=segmentation,
    )


def _read(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: lab configuration not found") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: is a folder, not a lab configuration file") from None
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not a text (UTF-8) file ({error})") from None
    try:
        if path.suffix.lower() == ".toml":
            return tomllib.loads(text)  # refuses a key given twice
        return json.loads(text, object_pairs_hook=_unique_keys)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"{path}: (file): not valid TOML ({error})") from None
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: (file): not valid JSON ({error})") from None
    except RecursionError:
        raise ValueError(f"{path}: (file): nested too deeply to be a lab configuration") from None
    except ValueError as error:  # a key given twice
        raise ValueError(f"{path}: (file): {error}") from None


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object whose keys are all different (JSON would keep the last silently)."""
    keys = [key for key, _ in pairs]
    twice = sorted({key for key in keys if keys.count(key) > 1})
    if twice:
        raise ValueError(f"key {twice[0]!r} is given twice in one object")
    return dict(pairs)


def _calibration(parsed: LabFile) -> Calibration:
    cal, rules = parsed.calibration, parsed.vision
    try:
        segmentation = Segmentation(**rules.model_dump())
    except ValueError as error:
        raise ValueError(f"vision: {error}") from None
    return Calibration(
        base_px=cal.base_px,
        tangent=cal.tangent,
        normal=cal.normal,
        mm_per_px=cal.mm_per_px,
        lambda_range_mm=cal.lambda_range_mm,
        max_abs_kappa_per_mm=cal.max_abs_kappa_per_mm,
        segmentation=segmentation,
        body_diameter_mm=cal.body_diameter_mm,
        marker_diameter_mm=cal.marker_diameter_mm,
    )


_PRIORITY = {"extra_forbidden": 0, "model_type": 1, "missing": 3}


def _where(loc: tuple) -> str:
    """A key path as the file writes it: ``valves.outputs[1].serial``."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out.lstrip(".")


def _explain(error: dict) -> str:
    """One pydantic error in the file's words: the key path, then the problem."""
    loc, kind = tuple(error["loc"]), error["type"]
    where = _where(loc)
    if kind == "extra_forbidden":
        return f"{where}: {_unknown_key(loc)}"
    if kind == "missing":
        return f"{where}: missing"
    if kind in ("model_type", "model_attributes_type"):
        section = LAB_CONFIG_KEYS.get(
            _where(tuple("[]" if isinstance(p, int) else p for p in loc)).replace(".[]", "[]"),
            set(),
        )
        return f"{where or '(file)'}: must be an object with keys {sorted(section)}"
    message = error["msg"].removeprefix("Value error, ")
    if not where:
        return message
    return f"{where}{'' if message.startswith('[') else ': '}{message}"


def _unknown_key(loc: tuple) -> str:
    """Why a key is refused: the closest key of its section, or the section it belongs to."""
    key = loc[-1]
    section = _where(tuple("[]" if isinstance(p, int) else p for p in loc[:-1])).replace(
        ".[]", "[]"
    )
    allowed = sorted(LAB_CONFIG_KEYS.get(section, set()))
    prefix = f"{section.replace('[]', f'[{loc[-2]}]') if section.endswith('[]') else section}."
    prefix = "" if prefix == "." else prefix
    hint = difflib.get_close_matches(key, allowed, n=1)
    if hint:
        return f"unknown key; did you mean '{prefix}{hint[0]}'?"
    homes = [s for s, keys in LAB_CONFIG_KEYS.items() if key in keys]
    if homes:
        home = homes[0].replace("[]", "[i]")
        return f"misplaced: this key belongs under {home or 'the top level'!r}"
    return f"unknown key; allowed here: {allowed}"


def valve_bank(config: LabConfig, api: Any = None) -> ValveBank:
    """The configuration's valves, opened (``api``: stand-ins for the Phidget22 classes)."""
    return ValveBank(
        list(config.outputs),
        config.valve,
        config.max_pressure_kpa,
        inputs=list(config.inputs) or None,
        input_gain=config.input_gain,
        failsafe_ms=config.failsafe_ms,
        api=api,
    )
