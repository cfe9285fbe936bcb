"""Run configuration: validated settings from a TOML file or a dict with the same keys.

Engine units: disk radius R = 1, disk mass m = 1, upper-wall speed U = 1. Stresses are
sigma = sigma* / (rho_p U^2) with rho_p = m / (pi R^2), the disk's own areal density; with this
choice sigma_N is dimensionless in 2-D and f_yy = sigma_N (H/R)^2 (the paper's eq. 3 and 7; its
text's sigma_N* R/(m U) is not dimensionless in 2-D).

A config has five sections::

    [cell]      geometry and disk count; ``kind`` selects the model ("box", "couette")
    [material]  collision rule (Walton's e, mu, b; the paper's fully rough rule by default)
    [run]       seed, durations, sampling, inelastic-collapse guard, stress control
    [output]    trajectory, snapshot and checkpoint cadence
    [measure]   histogram and strip settings

Durations are in collisions per particle. Every invalid value raises :class:`ConfigError` with
one line naming the dotted setting and its allowed range.

Cell kinds are a discriminated union on ``kind``: each kind is its own model (only its keys are
accepted, each with its own bounds and checks). To add a kind, subclass :class:`_CellBase` with
``kind: Literal["chute"]``, its fields and its checks, and add it to :data:`CELL_MODELS`: the
``Cell`` union, the error messages, the override checks and :func:`docs_table` all follow.
"""

from __future__ import annotations

import math
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, NamedTuple, Union

import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from granflow.errors import ConfigError

__all__ = [
    "CELL_MODELS",
    "CLOSE_PACKING",
    "MAX_PARTICLES",
    "MAX_START_FRACTION",
    "RSA_MAX_FRACTION",
    "SECTIONS",
    "SQUARE_PACKING",
    "BoxCell",
    "Config",
    "CouetteCell",
    "Lattice",
    "Material",
    "Measure",
    "Output",
    "Run",
    "docs_table",
    "load_config",
    "parse_override",
    "square_lattice",
]

#: Close packing of equal disks, pi / (2 sqrt 3).
CLOSE_PACKING = math.pi / (2.0 * math.sqrt(3.0))
#: Highest solid fraction a random start can reach (a perturbed triangular lattice).
MAX_START_FRACTION = 0.85
#: Up to this solid fraction the box start is random sequential placement; above, a lattice.
RSA_MAX_FRACTION = 0.45
#: Upper bound on the number of disks.
MAX_PARTICLES = 50_000_000
#: A square lattice of disks cannot be denser than pi/4.
SQUARE_PACKING = math.pi / 4.0

_INF = math.inf


def _note(text: str) -> dict[str, str]:
    """Extra text appended to the out-of-range message of a field."""
    return {"note": text}


class _Section(BaseModel):
    """Base of every config model: strict types, no unknown keys, immutable."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        frozen=True,
        allow_inf_nan=False,
        validate_default=False,
    )
    _section: ClassVar[tuple[str, ...]] = ()

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise _config_error(exc, prefix=self._section) from None

    # Direct construction converts errors; nested validation must not call this __init__
    # (pydantic's own marker for "the base __init__").
    __init__.__pydantic_base_init__ = True  # type: ignore[attr-defined]

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any) -> Any:
        """Pydantic's ``model_validate``, raising :class:`ConfigError`."""
        try:
            return super().model_validate(obj, **kwargs)
        except ValidationError as exc:
            raise _config_error(exc, prefix=cls._section) from None


# --------------------------------------------------------------------------------------------
# [cell]


class _CellBase(_Section):
    """Base of the cell models; each has ``kind: Literal[...]`` and ``particles``."""

    kind: str
    particles: int


class BoxCell(_CellBase):
    """A periodic box of homogeneous granular gas (no walls)."""

    _section: ClassVar[tuple[str, ...]] = ("cell", "box")

    kind: Literal["box"] = Field(description="Cell kind: a periodic box with no walls.")
    particles: int = Field(
        ge=2, le=MAX_PARTICLES, description="Number of disks N (radius R = 1, mass m = 1)."
    )
    solid_fraction: float = Field(
        gt=0.0,
        le=MAX_START_FRACTION,
        description=(
            "Solid fraction nu = N pi R^2 / (Lx Ly). The start is random sequential placement "
            f"for nu <= {RSA_MAX_FRACTION} and a randomly perturbed triangular lattice above, "
            f"which reaches at most {MAX_START_FRACTION} (close packing is {CLOSE_PACKING:.4f})."
        ),
        json_schema_extra=_note(
            f"{MAX_START_FRACTION} is the highest start density: a perturbed triangular lattice "
            f"cannot be built above it; close packing is {CLOSE_PACKING:.4f}"
        ),
    )
    aspect: float = Field(1.0, gt=0.0, description="Box aspect ratio Ly / Lx (height / length).")
    temperature: float = Field(
        1.0,
        gt=0.0,
        description="Initial translational temperature per component <u'^2> = <v'^2>, in U^2.",
    )

    @field_validator("solid_fraction", mode="before")
    @classmethod
    def _below_close_packing(cls, value: Any) -> Any:
        if isinstance(value, int | float) and not isinstance(value, bool):
            if value >= CLOSE_PACKING:
                raise _custom(
                    "cell.solid_fraction",
                    f"cell.solid_fraction = {_fmt(value)} is at or above close packing "
                    f"pi/(2 sqrt 3) = {CLOSE_PACKING:.4f}, which no disk packing exceeds; "
                    f"the highest start density is {MAX_START_FRACTION}",
                )
        return value

    @model_validator(mode="after")
    def _check_fits(self) -> BoxCell:
        side = min(self.lx, self.ly)
        if side <= 2.0:
            raise _custom(
                "cell.aspect",
                f"cell.aspect = {_fmt(self.aspect)} with {self.particles} disks at solid fraction "
                f"{_fmt(self.solid_fraction)} gives a box {self.lx:.3g} x {self.ly:.3g}: each "
                "side must exceed a diameter (2); use more disks or an aspect nearer 1",
            )
        from granflow.initial import max_start_fraction

        if self.solid_fraction > RSA_MAX_FRACTION:
            top = max_start_fraction(self.particles, self.aspect)
            if self.solid_fraction > top:
                raise _custom(
                    "cell.solid_fraction",
                    f"cell.solid_fraction = {_fmt(self.solid_fraction)} cannot be reached by the "
                    f"random start with {self.particles} disks at aspect {_fmt(self.aspect)}: "
                    f"at most {top:.4f} (more disks or another aspect reach higher)",
                )
        return self

    @property
    def lx(self) -> float:
        """Box length Lx = sqrt(N pi / (nu aspect)), in R."""
        return math.sqrt(self.particles * math.pi / (self.solid_fraction * self.aspect))

    @property
    def ly(self) -> float:
        """Box height Ly = aspect Lx, in R."""
        return self.aspect * self.lx

    @property
    def area(self) -> float:
        """Box area Lx Ly, in R^2."""
        return self.lx * self.ly


class Lattice(NamedTuple):
    """A rectangular start lattice: ``columns`` x ``rows`` sites at spacings ``dx``, ``dy``."""

    columns: int
    rows: int
    dx: float
    dy: float

    @property
    def spacing(self) -> float:
        """The smaller of the two spacings (>= 2 for non-overlapping disks)."""
        return min(self.dx, self.dy)


def square_lattice(n: int, length: float, height: float) -> Lattice:
    """The most nearly square lattice of at least ``n`` sites in a ``length`` x ``height`` cell.

    Chooses the column count c maximizing min(length / c, height / ceil(n / c)); the sites sit at
    ((i + 1/2) dx, (j + 1/2) dy), so disks of radius 1 fit without overlap, and clear of walls at
    y = 0 and y = height, exactly when ``spacing >= 2``.
    """
    if n < 1 or length <= 0 or height <= 0:
        raise ValueError("square_lattice needs n >= 1 and a positive length and height")

    def crossed(c: int) -> bool:  # length / c is decreasing, height / ceil(n / c) is not
        return length / c <= height / math.ceil(n / c)

    lo, hi = 1, n
    while lo < hi:
        mid = (lo + hi) // 2
        if crossed(mid):
            hi = mid
        else:
            lo = mid + 1
    lattices = [
        Lattice(c, math.ceil(n / c), length / c, height / math.ceil(n / c))
        for c in {lo, lo - 1}
        if c >= 1
    ]
    return max(lattices, key=lambda lat: (lat.spacing, -lat.columns))


class CouetteCell(_CellBase):
    """Plane Couette flow between two walls, periodic in x (the paper's figure 1)."""

    _section: ClassVar[tuple[str, ...]] = ("cell", "couette")

    kind: Literal["couette"] = Field(
        description="Cell kind: shear between a fixed lower wall and an upper wall moving at U."
    )
    particles: int = Field(
        ge=1, le=MAX_PARTICLES, description="Number of disks N (radius R = 1, mass m = 1)."
    )
    length: float = Field(
        60.0,
        gt=0.0,
        description="Period L/R along the flow; the paper chooses it long enough not to matter.",
    )
    wall: Literal["A", "B"] = Field(
        description=(
            "Wall condition (case-insensitive): A fully rough (no slip at the contact point, "
            "uses material.wall_tangential_restitution), B the centre takes the wall's velocity."
        )
    )
    normal_stress: float | None = Field(
        None,
        gt=0.0,
        description=(
            "Normal stress sigma_N = sigma_N* / (rho_p U^2), rho_p = m / (pi R^2), held by "
            "moving the upper wall (stress control). Give this or gap, not both."
        ),
    )
    gap: float | None = Field(
        None,
        gt=2.0,
        description="Fixed wall separation H/R (fixed-gap mode). Give this or normal_stress.",
        json_schema_extra=_note("the gap must exceed one diameter 2R"),
    )
    start_solid_fraction: float = Field(
        0.5,
        gt=0.0,
        le=MAX_START_FRACTION,
        description=(
            "Solid fraction of the randomly perturbed square-lattice start; sets the start gap "
            "H0 = N pi / (L nu) under stress control (a square lattice holds at most pi/4)."
        ),
    )
    wall_speed: float = Field(1.0, gt=0.0, description="Upper-wall speed, in U.")

    @field_validator("wall", mode="before")
    @classmethod
    def _upper_wall(cls, value: Any) -> Any:
        return value.strip().upper() if isinstance(value, str) else value

    @model_validator(mode="after")
    def _check_mode_and_fit(self) -> CouetteCell:
        if (self.normal_stress is None) == (self.gap is None):
            raise _custom(
                "cell",
                "cell: give exactly one of normal_stress (stress control) or gap (fixed gap)",
            )
        n, length = self.particles, self.length
        if length < 2.0:
            raise _custom(
                "cell.length",
                f"cell.length = {_fmt(length)} is out of range: must be >= 2 (a diameter), "
                "or a disk overlaps its periodic image",
            )
        lattice = self.start_lattice
        if lattice.spacing >= 2.0 * (1.0 + 1e-9):  # the same margin as the start generator
            return self
        if self.gap is not None:
            nu = n * math.pi / (length * self.gap)
            if nu > CLOSE_PACKING:
                why = f"that is solid fraction {nu:.4g}, above close packing {CLOSE_PACKING:.4f}"
            else:
                side = 2.0 * (1.0 + 1e-9)  # a lattice site per diameter, with the margin above
                cap = math.floor(length / side) * math.floor(self.gap / side)
                why = f"a square-lattice start holds at most {cap} (solid fraction {nu:.4g})"
            raise _custom(
                "cell.gap",
                f"cell.gap = {_fmt(self.gap)} cannot hold {n} disks in length {_fmt(length)}: "
                f"{why}; widen the gap, lengthen the cell or use fewer disks",
            )
        h0 = self.start_height
        if h0 < 2.0:
            raise _custom(
                "cell.start_solid_fraction",
                f"cell.start_solid_fraction = {_fmt(self.start_solid_fraction)}: N = {n} disks in "
                f"length {_fmt(length)} start at height H0 = N pi / (L nu) = {h0:.3g}, less than "
                "a diameter; use more disks, a shorter cell.length or a lower start fraction",
            )
        raise _custom(
            "cell.start_solid_fraction",
            f"cell.start_solid_fraction = {_fmt(self.start_solid_fraction)} is too dense for a "
            f"square-lattice start of {n} disks in length {_fmt(length)} (lattice spacing "
            f"{lattice.spacing:.3g} < 2); a square lattice holds at most pi/4 = "
            f"{SQUARE_PACKING:.4f}",
        )

    @property
    def stress_control(self) -> bool:
        """True when the upper wall moves to hold ``normal_stress``; False for a fixed gap."""
        return self.normal_stress is not None

    @property
    def start_height(self) -> float:
        """Start wall separation H0/R: the fixed gap, or N pi / (L nu_start)."""
        if self.gap is not None:
            return self.gap
        return self.particles * math.pi / (self.length * self.start_solid_fraction)

    @property
    def start_lattice(self) -> Lattice:
        """The square-ish start lattice of N sites in L x H0 (see :func:`square_lattice`)."""
        return square_lattice(self.particles, self.length, self.start_height)


#: Cell models by ``kind``.
CELL_MODELS: dict[str, type[_CellBase]] = {"box": BoxCell, "couette": CouetteCell}

#: The ``[cell]`` section: one of :data:`CELL_MODELS`, chosen by ``kind``.
Cell = Annotated[Union[tuple(CELL_MODELS.values())], Field(discriminator="kind")]  # noqa: UP007


# --------------------------------------------------------------------------------------------
# [material], [run], [output], [measure]


class Material(_Section):
    """Collision rule: Walton's (e, mu, b) model for disk pairs and for walls."""

    _section: ClassVar[tuple[str, ...]] = ("material",)

    restitution: float = Field(
        0.6, gt=0.0, le=1.0, description="Normal coefficient of restitution e_p (1 is elastic)."
    )
    tangential_restitution: float = Field(
        0.0,
        ge=-1.0,
        le=1.0,
        description=(
            "Tangential restitution b: -1 smooth, 0 fully rough (the paper), +1 perfectly rough."
        ),
    )
    friction: float = Field(
        _INF,
        ge=0.0,
        le=_INF,
        allow_inf_nan=True,
        description="Coulomb friction coefficient mu between disks (inf: never slides).",
    )
    inertia: float = Field(
        0.5,
        gt=0.0,
        le=1.0,
        description=(
            "Moment of inertia I = beta m R^2: 0.5 a uniform disk; at most 1, a thin ring with "
            "all its mass at radius R."
        ),
        json_schema_extra=_note("beta = 1 is a ring with all mass at R, no body exceeds it"),
    )
    wall_restitution: float = Field(
        0.8, gt=0.0, le=1.0, description="Normal coefficient of restitution e_w at the walls."
    )
    wall_tangential_restitution: float = Field(
        0.0,
        ge=-1.0,
        le=1.0,
        description="Tangential restitution b at type-A walls (0 fully rough, the paper).",
    )
    wall_friction: float = Field(
        _INF,
        ge=0.0,
        le=_INF,
        allow_inf_nan=True,
        description="Coulomb friction coefficient mu at type-A walls (inf: never slides).",
    )


class Run(_Section):
    """Seed, durations, sampling, the inelastic-collapse guard and the stress control."""

    _section: ClassVar[tuple[str, ...]] = ("run",)

    seed: int = Field(
        1, ge=0, le=2**63 - 1, description="Seed of the random start (and nothing else)."
    )
    settle: float = Field(
        500.0, ge=0.0, description="Collisions per particle run before measuring."
    )
    average: float = Field(
        500.0, gt=0.0, description="Collisions per particle over which results are averaged."
    )
    sample_every: float = Field(
        0.2, gt=0.0, description="Collisions per particle between samples of the state."
    )
    strips: int = Field(
        20, ge=1, le=10_000, description="Number of strips across the gap for the profiles."
    )
    tc: float = Field(
        1e-6,
        ge=0.0,
        description=(
            "TC-model duration (Luding & McNamara 1998), in R/U: a collision within tc of a "
            "disk's previous collision is elastic, the guard against inelastic collapse; "
            "0 disables it. The count is reported (tc_elastic_collisions)."
        ),
    )
    control_every: float = Field(
        1.0,
        gt=0.0,
        description="Collisions per particle between normal-stress control steps.",
    )
    control_gain: float = Field(
        1.0,
        gt=0.0,
        le=100.0,
        description=(
            "Upper-wall speed per relative normal-stress error, in units of the disks' r.m.s. "
            "normal velocity (V = gain v_rms (sigma/sigma_N - 1), clipped to +-v_rms)."
        ),
    )
    control_memory: float = Field(
        20.0,
        gt=0.0,
        description=(
            "Memory of the wall-stress average the control compares with sigma_N, in "
            "collisions per particle (an exponentially weighted ratio of impulse to time)."
        ),
    )
    progress: bool = Field(True, description="Show a progress bar.")


class Output(_Section):
    """What is written during and after a run."""

    _section: ClassVar[tuple[str, ...]] = ("output",)

    gsd_every: float = Field(
        0.0,
        ge=0.0,
        description="Collisions per particle between GSD trajectory frames (0: no trajectory).",
    )
    snapshot: bool = Field(
        True, description="Draw the final state to snapshot.png (disks to scale, coloured by spin)."
    )
    checkpoint_every: float = Field(
        100.0, gt=0.0, description="Collisions per particle between restart checkpoints."
    )


class Measure(_Section):
    """Histogram and averaging settings of the measurements."""

    _section: ClassVar[tuple[str, ...]] = ("measure",)

    every: float = Field(
        1.0,
        gt=0.0,
        description=(
            "Collisions per particle between samples of the distributions and pair "
            "correlations (the profiles are sampled every run.sample_every)."
        ),
    )
    velocity_bins: int = Field(40, ge=1, description="Bins of each velocity distribution.")
    velocity_x_max: float = Field(
        4.0,
        gt=0.0,
        description="Velocity distributions span +-velocity_x_max standard deviations.",
    )
    angle_bins: int = Field(
        36, ge=2, description="Bins of the collision-angle distribution over (-pi/2, pi/2]."
    )
    pair_bins: int = Field(200, ge=1, description="Bins of the pair distribution g(r).")
    pair_r_max: float = Field(
        20.0, gt=2.0, description="Largest distance r/R of the pair distribution g(r)."
    )
    bulk_margin: float = Field(
        0.2,
        ge=0.0,
        lt=0.5,
        description=(
            "Fraction of H next to each wall left out of bulk averages (below 0.5, or nothing "
            "is left)."
        ),
    )


# --------------------------------------------------------------------------------------------
# The whole config


class Config(_Section):
    """A validated run configuration (immutable; see :func:`load_config`)."""

    cell: Cell = Field(description="Geometry and disk count; ``kind`` selects the cell model.")
    material: Material = Field(default_factory=Material, description="Collision rule.")
    run: Run = Field(default_factory=Run, description="Durations, sampling and control.")
    output: Output = Field(default_factory=Output, description="Output cadence.")
    measure: Measure = Field(default_factory=Measure, description="Measurement settings.")

    @model_validator(mode="before")
    @classmethod
    def _lower_kind(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and isinstance(data.get("cell"), Mapping):
            kind = data["cell"].get("kind")
            if isinstance(kind, str):
                data = {**data, "cell": {**data["cell"], "kind": kind.strip().lower()}}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Config:
        """Validate a dict with the TOML file's keys (raises :class:`ConfigError`)."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"a config must be a table of sections, not {type(data).__name__}")
        return cls(**_plain(data))

    @classmethod
    def from_toml(cls, text: str) -> Config:
        """Validate TOML text."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"invalid TOML: {exc}") from None
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of the settings (unset optional keys left out; inf stays float)."""
        return self.model_dump(mode="python", exclude_none=True)

    def to_toml(self) -> str:
        """TOML text that :func:`load_config` reads back to an equal config."""
        return tomli_w.dumps(self.to_dict())

    def flat(self) -> dict[str, str | int | float | bool]:
        """Dotted keys to scalar values, e.g. ``{"material.restitution": 0.6, ...}``."""
        return {
            f"{section}.{key}": value
            for section, table in self.to_dict().items()
            for key, value in table.items()
        }

    def with_overrides(self, overrides: Iterable[str]) -> Config:
        """A copy with ``section.key=value`` overrides applied (see :func:`load_config`)."""
        return load_config(self.to_dict(), overrides)


#: Section models by name (the cell section is the union of :data:`CELL_MODELS`).
SECTIONS: dict[str, type[_Section]] = {
    "material": Material,
    "run": Run,
    "output": Output,
    "measure": Measure,
}
_SECTION_NAMES = ("cell", "material", "run", "output", "measure")


# --------------------------------------------------------------------------------------------
# Loading and overrides


def load_config(
    source: str | Path | Mapping[str, Any] | Config, overrides: Iterable[str] = ()
) -> Config:
    """Load and validate a config.

    ``source`` is a TOML file path, a dict with the same keys, or a Config. ``overrides`` are
    strings ``"section.key=value"``; the value is read as a TOML value (``3``, ``0.5``, ``inf``,
    ``true``, ``"A"``), a bare word that is not valid TOML is taken as a string (``cell.wall=A``),
    and ``none`` removes the key (back to its default, e.g. ``cell.normal_stress=none`` with
    ``cell.gap=20``). Raises :class:`ConfigError` with a one-line message.
    """
    if isinstance(source, Config):
        data = source.to_dict()
    elif isinstance(source, str | Path):
        path = Path(source)
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ConfigError(f"config file not found: {path}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: invalid TOML: {exc}") from None
    elif isinstance(source, Mapping):
        data = _plain(source)
    else:
        raise ConfigError(
            f"a config source must be a path, a dict or a Config, not {type(source).__name__}"
        )
    for override in [overrides] if isinstance(overrides, str) else overrides:
        _apply_override(data, override)
    return Config.from_dict(data)


def parse_override(text: str) -> tuple[str, str, Any]:
    """Split ``"section.key=value"`` into (section, key, value); value None means "remove"."""
    name, sep, raw = text.partition("=")
    section, dot, key = name.strip().partition(".")
    if not sep or not dot or not section or not key or "." in key:
        raise ConfigError(f"override {text!r} must look like section.key=value")
    if section not in _SECTION_NAMES:
        raise ConfigError(
            f"unknown setting {section}.{key} in override {text!r} "
            f"(allowed sections: {', '.join(_SECTION_NAMES)})",
            key=f"{section}.{key}",
        )
    raw = raw.strip()
    if raw.lower() in ("none", "null"):
        return section, key, None
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return section, key, value


def _apply_override(data: dict[str, Any], text: str) -> None:
    section, key, value = parse_override(text)
    table = data.get(section)
    if table is None:
        table = data[section] = {}
    elif not isinstance(table, dict):
        raise ConfigError(f"cannot override {section}.{key}: [{section}] is not a table")
    if section == "cell":
        kind = value if key == "kind" else table.get("kind")
        model = CELL_MODELS.get(kind.strip().lower()) if isinstance(kind, str) else None
        allowed = list(model.model_fields) if model else None
    else:
        allowed = list(SECTIONS[section].model_fields)
    if value is not None and allowed is not None and key not in allowed:
        raise ConfigError(
            f"unknown setting {section}.{key} in override {text!r} (allowed: {', '.join(allowed)})",
            key=f"{section}.{key}",
        )
    if value is None:
        table.pop(key, None)
    else:
        table[key] = value


def _plain(data: Any) -> Any:
    """Deep copy of nested mappings, numpy scalars turned into Python scalars."""
    if isinstance(data, Mapping):
        return {k: _plain(v) for k, v in data.items()}
    item = getattr(data, "item", None)
    if item is not None and getattr(data, "shape", None) == ():
        return item()
    return data


# --------------------------------------------------------------------------------------------
# Error messages


def _custom(key: str, message: str) -> PydanticCustomError:
    """A validation error carrying a finished one-line message for ``key``."""
    return PydanticCustomError("granflow", "{message}", {"message": message, "key": key})


def _fmt(value: Any) -> str:
    """A value as it would be written in TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Mapping):
        return "{...}"
    return repr(value)


def _num(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if isinstance(x, int) or float(x).is_integer():
        return str(int(x))
    return f"{x:.6g}"


def _base_type(annotation: Any) -> Any:
    """``float | None`` -> float; other annotations unchanged."""
    origin = typing.get_origin(annotation)
    if origin is Union or origin is types.UnionType:
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return annotation


def allowed_text(field: FieldInfo) -> str:
    """What a field accepts, e.g. ``"a number in (0, 1]"`` or ``"an integer >= 1"``."""
    kind = _base_type(field.annotation)
    if typing.get_origin(kind) is Literal:
        return "one of " + ", ".join(_fmt(v) for v in typing.get_args(kind))
    if kind is bool:
        return "true or false"
    if kind is str:
        return "a string"
    lo = hi = None
    lo_open = hi_open = False
    for m in field.metadata:
        if getattr(m, "gt", None) is not None:
            lo, lo_open = m.gt, True
        elif getattr(m, "ge", None) is not None:
            lo, lo_open = m.ge, False
        elif getattr(m, "lt", None) is not None:
            hi, hi_open = m.lt, True
        elif getattr(m, "le", None) is not None:
            hi, hi_open = m.le, False
    noun = "an integer" if kind is int else "a number"
    if lo is not None and hi is not None:
        return f"{noun} in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{noun} {'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f"{noun} {'<' if hi_open else '<='} {_num(hi)}"
    return noun


def _range_only(field: FieldInfo) -> str:
    """``allowed_text`` without "a number", for "out of range" messages."""
    text = allowed_text(field)
    return text.removeprefix("a number ")


def _resolve(loc: tuple[Any, ...]) -> tuple[str, type[BaseModel] | None, FieldInfo | None]:
    """Dotted key, the model holding it and its field, for a pydantic error location."""
    parts = [str(p) for p in loc]
    model: type[BaseModel] | None
    if len(parts) >= 2 and parts[0] == "cell" and parts[1] in CELL_MODELS:
        model = CELL_MODELS[parts[1]]  # drop the union tag from the location
        parts = ["cell", *parts[2:]]
    elif parts and parts[0] in SECTIONS:
        model = SECTIONS[parts[0]]
    else:
        model = None
    if len(parts) == 1:
        return parts[0], model, Config.model_fields.get(parts[0])
    field = model.model_fields.get(parts[1]) if model is not None and len(parts) == 2 else None
    return ".".join(parts), model, field


_RANGE_ERRORS = {
    "greater_than",
    "greater_than_equal",
    "less_than",
    "less_than_equal",
    "finite_number",
}


def _message(err: Mapping[str, Any]) -> tuple[str, str | None]:
    """One-line message and dotted key for one pydantic error."""
    kind = err["type"]
    ctx = err.get("ctx") or {}
    if kind == "granflow":
        return str(ctx["message"]), str(ctx["key"])
    key, model, field = _resolve(tuple(err["loc"]))
    value = err.get("input")
    is_section = "." not in key
    if kind == "extra_forbidden":
        if is_section:
            return (
                f"unknown section [{key}] (allowed: {', '.join(_SECTION_NAMES)})",
                key,
            )
        allowed = ", ".join(model.model_fields) if model is not None else "?"
        return f"unknown setting {key} (allowed: {allowed})", key
    if kind in ("union_tag_invalid", "union_tag_not_found"):
        kinds = ", ".join(_fmt(k) for k in CELL_MODELS)
        if kind == "union_tag_not_found":
            return f"missing setting {key}.kind (must be one of {kinds})", f"{key}.kind"
        return (
            f"{key}.kind = {_fmt(ctx.get('tag'))} is not valid: must be one of {kinds}",
            f"{key}.kind",
        )
    if kind == "missing":
        if is_section:
            return f"missing section [{key}]", key
        what = f" (must be {allowed_text(field)})" if field is not None else ""
        return f"missing setting {key}{what}", key
    if is_section and kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"{key} = {_fmt(value)} is not valid: [{key}] must be a table of settings", key
    if field is None:
        return f"{key} = {_fmt(value)} is not valid: {err.get('msg', '')}", key
    if kind == "finite_number":
        text = f"{key} = {_fmt(value)} is out of range: must be finite, {_range_only(field)}"
    elif kind in _RANGE_ERRORS:
        text = f"{key} = {_fmt(value)} is out of range: must be {_range_only(field)}"
    else:
        text = f"{key} = {_fmt(value)} is not valid: must be {allowed_text(field)}"
    extra = field.json_schema_extra
    if isinstance(extra, dict) and extra.get("note") and kind in _RANGE_ERRORS:
        text += f" ({extra['note']})"
    return text, key


def _config_error(exc: ValidationError, prefix: tuple[str, ...] = ()) -> ConfigError:
    """Turn a pydantic ValidationError into a one-line ConfigError."""
    messages: list[str] = []
    keys: list[str | None] = []
    for err in exc.errors():
        err = {**err, "loc": (*prefix, *err["loc"])}
        text, key = _message(err)
        if text not in messages:
            messages.append(text)
            keys.append(key)
    if not messages:
        return ConfigError(str(exc).splitlines()[0])
    return ConfigError("; ".join(messages), key=keys[0])


# --------------------------------------------------------------------------------------------
# Documentation


def _default_text(field: FieldInfo) -> str:
    if field.default_factory is not None:
        return ""
    if field.is_required():
        return "required"
    if field.default is None:
        return "unset"
    return _fmt(field.default)


def docs_table() -> str:
    """A Markdown table of every setting: key, default, allowed values, description."""
    rows = ["| key | default | allowed | description |", "|---|---|---|---|"]

    def add(key: str, field: FieldInfo, where: str = "") -> None:
        desc = (field.description or "").replace("|", "\\|")
        allowed = allowed_text(field).replace("|", "\\|")
        rows.append(f"| `{key}` | `{_default_text(field)}` | {allowed} | {where}{desc} |")

    kinds = " \\| ".join(f'`"{k}"`' for k in CELL_MODELS)
    rows.append(f"| `cell.kind` | `required` | {kinds} | Cell model. |")
    for kind, model in CELL_MODELS.items():
        for name, field in model.model_fields.items():
            if name != "kind":
                add(f"cell.{name}", field, f"*{kind}:* ")
    for section, model in SECTIONS.items():
        for name, field in model.model_fields.items():
            add(f"{section}.{name}", field)
    return "\n".join(rows) + "\n"
