"""The config sections every flow shares, and the machinery behind their one-line errors.

This module sits below :mod:`granflow.config` and the flows' own cell models
(``granflow.flows.*_cell``), so both import from it and neither from the other: the base of
every section model (:class:`_Section`, strict, immutable, unknown keys refused), the base of
the cell models (:class:`_CellBase`), the shared sections ``[material]``, ``[run]``,
``[output]``, ``[measure]``, and the translation of pydantic's errors into one line that names
the dotted setting and its allowed range. :data:`CELL_MODELS` is filled by
:mod:`granflow.config` with the cell model of each flow.
"""

from __future__ import annotations

import json
import math
import sys
import types
import typing
from collections.abc import Mapping
from typing import Any, ClassVar, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator
from pydantic.fields import FieldInfo
from pydantic_core import PydanticCustomError

from granflow.errors import ConfigError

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
#: Default shear strains of the two phases and TC duration (see docs/tc_study.md and the
#: README's "run lengths"; measured on dense type-B flows, e_p = 0.6, nu up to 0.74).
DEFAULT_SETTLE_STRAIN = 50.0
DEFAULT_AVERAGE_STRAIN = 100.0
DEFAULT_TC_RELATIVE = 1e-6

# What the engine and the schedule can represent (see the checks at the end of the sections)
#: Positive physical scales (speeds, stresses, temperatures) lie in [SCALE_MIN, SCALE_MAX]:
#: their squares and products then stay far inside float64's range.
SCALE_MIN = 1e-100
SCALE_MAX = 1e100
#: float64's smallest normal number: a smaller non-zero setting (subnormal) has lost precision.
SMALLEST_NORMAL = sys.float_info.min
#: Longest phase, in collisions per particle.
MAX_DURATION = 1e12
#: Most disk-collisions in a run (the engine counts them in 64-bit integers).
MAX_INCREMENTS = 2**62
#: Most samples, control steps, checkpoints or frames in a run (each is Python work).
MAX_STOPS = 10**8
#: Most a phase may be lengthened past its lengths (run.settle_limit, run.average_limit).
MAX_LIMIT = 1000.0
#: Most bins of a histogram.
MAX_BINS = 10**6
#: Smallest side of a cell of the engine's grid, in R (a diameter, for the 3 x 3 scan).
CELL_SIDE = 2.0
#: Most cells of the grid (the engine indexes them with 32-bit integers).
MAX_CELLS = 2**31 - 1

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

    @field_validator("*", mode="after")
    @classmethod
    def _normal_float(cls, value: Any, info: Any) -> Any:
        """A non-zero number below float64's smallest normal one (1e-320, say) is refused: it
        has lost its precision, and the arithmetic built on it divides by zero."""
        if isinstance(value, float) and value != 0.0 and abs(value) < SMALLEST_NORMAL:
            key = ".".join((*cls._section[:1], info.field_name))
            field = cls.model_fields[info.field_name]
            zero = ", and 0 or" if _admits(field, 0.0) else ", and"
            raise _custom(
                key,
                f"{key} = {_fmt(value)} is out of range: must be {_range_only(field)}{zero} at "
                f"least {SMALLEST_NORMAL:.4g} in size (smaller numbers are subnormal in float64 "
                "and have lost their precision)",
            )
        return value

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
    """Seed, durations, sampling, the inelastic-collapse guard and the stress control.

    Durations are given in collisions per particle and, for the sheared flows, in shear strain
    (the integral of U/H dt); a phase ends when both of its lengths are reached. Everything is
    *scheduled in time*: the sampling, control and TC intervals given in collisions per
    particle are converted to intervals of time from the collision rate the run measures (see
    :mod:`granflow.flows.schedule`).
    """

    _section: ClassVar[tuple[str, ...]] = ("run",)

    seed: int = Field(
        1, ge=0, le=2**63 - 1, description="Seed of the random start (and nothing else)."
    )
    settle: float = Field(
        500.0, ge=0.0, le=MAX_DURATION, description="Collisions per particle run before measuring."
    )
    settle_strain: float = Field(
        DEFAULT_SETTLE_STRAIN,
        ge=0.0,
        description=(
            "Shear strain (integral of U/H dt) run before measuring, beside run.settle: "
            "settling ends when both are reached (a dense flow collides thousands of times "
            "per strain). Ignored by the box, which is not sheared."
        ),
    )
    average: float = Field(
        500.0,
        gt=0.0,
        le=MAX_DURATION,
        description="Collisions per particle over which results are averaged.",
    )
    average_strain: float = Field(
        DEFAULT_AVERAGE_STRAIN,
        ge=0.0,
        description=(
            "Shear strain over which results are averaged, beside run.average: averaging "
            "ends when both are reached (at the next sample). Ignored by the box."
        ),
    )
    settle_limit: float | None = Field(
        None,
        ge=1.0,
        le=MAX_LIMIT,
        description=(
            "Most the settling may take, as a multiple of its lengths: once run.settle and "
            "run.settle_strain are reached it goes on until the drift test "
            "(granflow.flows.convergence) judges the flow steady, or until this many times "
            "both. None: settling ends at its lengths whatever the test says. Not for the box."
        ),
    )
    average_limit: float | None = Field(
        None,
        ge=1.0,
        le=MAX_LIMIT,
        description=(
            "Most the averaging may take, as a multiple of its lengths: when the window at "
            "run.average and run.average_strain fails its drift test (steady_while_averaging), "
            "both lengths are multiplied by the factor the failing tests' errors call for, "
            "until the window passes or this many times both. None: averaging ends at its "
            "lengths. Not for the box."
        ),
    )
    sample_every: float = Field(
        0.2,
        gt=0.0,
        description=(
            "Collisions per particle between samples of the state, converted once (at the end "
            "of settling, from the collision rate measured then) to a fixed interval of time."
        ),
    )
    sample_strain: float = Field(
        0.01,
        gt=0.0,
        description=(
            "Least shear strain between samples: the sampling interval is the longer of this "
            "one's and run.sample_every's (a dense flow changes with strain, not collisions)."
        ),
    )
    sample_time: float | None = Field(
        None,
        gt=0.0,
        description=(
            "Interval of time between samples, in R/U; when set it replaces run.sample_every "
            "and run.sample_strain."
        ),
    )
    strips: int = Field(
        20, ge=1, le=10_000, description="Number of strips across the gap for the profiles."
    )
    tc: float | None = Field(
        None,
        ge=0.0,
        description=(
            "TC-model duration (Luding & McNamara 1998) in R/U, fixed: a collision within tc "
            "of a disk's previous collision is made elastic and smooth, the guard against "
            "inelastic collapse; 0 disables it. Give this or run.tc_relative, not both."
        ),
    )
    tc_relative: float | None = Field(
        None,
        ge=0.0,
        description=(
            "TC-model duration relative to Enskog's mean time between a disk's collisions at "
            "the measured (bulk) solid fraction and temperature (default "
            f"{DEFAULT_TC_RELATIVE:g} when run.tc is not set, from docs/tc_study.md): "
            "converted at every control step while settling, then fixed for the averaging. "
            "Its share of collisions is reported (tc_fraction)."
        ),
    )
    control_every: float = Field(
        1.0,
        gt=0.0,
        description=(
            "Collisions per particle between control steps (normal-stress control, TC "
            "duration), converted to time from the recent collision rate while settling and "
            "fixed at the end of settling."
        ),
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
    control_memory_strain: float = Field(
        0.1,
        gt=0.0,
        description=(
            "Least memory of the control's stress average, in shear strain: the memory is the "
            "longer of this and run.control_memory, and the control interval grows with it "
            "(a dense flow's wall stress comes in bursts over strains, not collisions)."
        ),
    )
    progress: bool = Field(True, description="Show a progress bar.")

    @model_validator(mode="after")
    def _check_sampling(self) -> Run:
        check_sampling(self)
        return self

    @property
    def settle_most(self) -> float:
        """The most collisions per particle the settling may be asked for (its cpp length
        times ``settle_limit``)."""
        return self.settle * (self.settle_limit or 1.0)

    @property
    def average_most(self) -> float:
        """The most collisions per particle the averaging may be asked for."""
        return self.average * (self.average_limit or 1.0)

    @model_validator(mode="after")
    def _one_tc(self) -> Run:
        if self.tc is not None and self.tc_relative is not None:
            raise _custom(
                "run.tc",
                f"run.tc = {_fmt(self.tc)} and run.tc_relative = {_fmt(self.tc_relative)}: "
                "give one of them (a fixed duration or one relative to the collision time)",
            )
        return self

    @property
    def tc_relative_or_default(self) -> float | None:
        """The relative TC duration in force (None when ``tc`` fixes it)."""
        if self.tc is not None:
            return None
        return DEFAULT_TC_RELATIVE if self.tc_relative is None else self.tc_relative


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
    checkpoint_every: float | None = Field(
        None,
        gt=0.0,
        description=(
            "Collisions per particle between restart checkpoints; unset: a checkpoint every "
            "output.checkpoint_seconds of wall time instead."
        ),
    )
    checkpoint_seconds: float = Field(
        60.0,
        gt=0.0,
        allow_inf_nan=False,
        description=(
            "Wall-clock seconds between restart checkpoints (at the first stop of the run "
            "after them) when output.checkpoint_every is unset."
        ),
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
    velocity_bins: int = Field(
        40, ge=1, le=MAX_BINS, description="Bins of each velocity distribution."
    )
    velocity_x_max: float = Field(
        4.0,
        gt=0.0,
        le=SCALE_MAX,
        description="Velocity distributions span +-velocity_x_max standard deviations.",
    )
    angle_bins: int = Field(
        36,
        ge=2,
        le=MAX_BINS,
        description="Bins of the collision-angle distribution over (-pi/2, pi/2].",
    )
    pair_bins: int = Field(
        200, ge=1, le=MAX_BINS, description="Bins of the pair distribution g(r)."
    )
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
# Checks across settings: a run that spans no time, takes no sample, or counts past what the
# engine and the schedule can represent


def check_sampling(run: Run) -> None:
    """The averaging phase takes at least one sample (``sample_every <= average``: the first
    multiple of ``sample_every`` past the settling phase falls inside it) and at most
    :data:`MAX_STOPS`."""
    low = run.average / MAX_STOPS
    if not low <= run.sample_every <= run.average:
        raise _custom(
            "run.sample_every",
            f"run.sample_every = {_fmt(run.sample_every)} is out of range: must be in "
            f"[{_num(low)}, {_num(run.average)}], at most run.average (or the averaging phase "
            f"may take no sample) and at least run.average / {MAX_STOPS:.0e} (samples)",
        )


def check_run_length(config: Any) -> None:
    """Across sections: the averaging phase spans at least one collision, the run fits the
    engine's 64-bit collision counts, and no schedule makes more than :data:`MAX_STOPS` stops.
    ``config`` is a :class:`granflow.config.Config`."""
    run, n = config.run, config.cell.particles
    if run.average * n < 1.0:
        raise _custom(
            "run.average",
            f"run.average = {_fmt(run.average)} is out of range: must be >= 1 / cell.particles "
            f"= {_num(1.0 / n)} (one collision), or the averaging phase spans no time",
        )
    if config.cell.kind == "box":
        for key in ("settle_limit", "average_limit"):
            if getattr(run, key) is not None:
                raise _custom(
                    f"run.{key}",
                    f"run.{key} = {_fmt(getattr(run, key))}: the box's phases are not judged by "
                    "a drift test, so they cannot end by one; leave it unset for cell.kind = box",
                )
    # the longest the run may be asked for: each phase's lengths times its limit, if set
    limited = {p: getattr(run, f"{p}_limit") is not None for p in ("settle", "average")}
    settle_key, average_key = (f"run.{p}_limit" if on else f"run.{p}" for p, on in limited.items())
    span = " + ".join(f"run.{p} * run.{p}_limit" if on else f"run.{p}"
                      for p, on in limited.items())  # fmt: skip
    total = run.settle_most + run.average_most
    if total * n > MAX_INCREMENTS:
        key = settle_key if run.settle_most >= run.average_most else average_key
        raise _custom(
            key,
            f"{key} = {_fmt(getattr(run, key[4:]))} is out of range: {span} "
            f"must be <= {_num(MAX_INCREMENTS / n)} collisions per particle with {n} disks "
            "(the engine counts collisions in 64-bit integers)",
        )
    schedules = {
        "run.control_every": run.control_every,
        "measure.every": config.measure.every,
        "output.checkpoint_every": config.output.checkpoint_every,
        "output.gsd_every": config.output.gsd_every,
    }
    low = total / MAX_STOPS
    for key, every in schedules.items():
        if every is not None and every != 0.0 and every < low:  # gsd_every = 0: none
            raise _custom(
                key,
                f"{key} = {_fmt(every)} is out of range: must be >= ({span}) "
                f"/ {MAX_STOPS:.0e} = {_num(low)} (at most {MAX_STOPS:.0e} stops a run)",
            )


def cells_along(extent: float) -> float:
    """How many cells of the engine's grid span ``extent`` (R): as
    :class:`granflow.simulation.Simulation` lays them out, at least :data:`CELL_SIDE` wide;
    inf for an infinite extent."""
    return float(max(math.floor(extent / CELL_SIDE), 1)) if math.isfinite(extent) else math.inf


def check_cell_grid(nx: float, ny: float, key: str, value: Any, bound: str, what: str) -> None:
    """The engine's cell grid, ``nx`` by ``ny`` cells (floats: they may be inf), is
    indexable with 32-bit integers; ``key = value`` is the setting that sizes it, ``bound``
    the range it must keep to (``"<= 4e9"``), ``what`` what it makes."""
    cells = nx * ny
    if not cells <= MAX_CELLS:  # also refuses nan
        raise _custom(
            key,
            f"{key} = {_fmt(value)} is out of range: must be {bound} ({what} would need a cell "
            f"grid of {nx:.3g} x {ny:.3g} = {cells:.3g} cells, more than {MAX_CELLS})",
        )


#: Section models by name (the cell section is the union of :data:`CELL_MODELS`).
SECTIONS: dict[str, type[_Section]] = {
    "material": Material,
    "run": Run,
    "output": Output,
    "measure": Measure,
}
SECTION_NAMES = ("cell", "material", "run", "output", "measure")
#: Cell models by ``kind``; filled by :mod:`granflow.config` from the flows.
CELL_MODELS: dict[str, type[_CellBase]] = {}
#: The fields of the whole config (its sections); filled by :mod:`granflow.config`.
TOP_FIELDS: dict[str, FieldInfo] = {}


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
        # a TOML basic string: quotes, backslashes and control characters escaped, so a
        # message quoting the value stays on one line
        return json.dumps(value, ensure_ascii=False)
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


def _admits(field: FieldInfo, x: float) -> bool:
    """Does ``x`` lie within the bounds of ``field``?"""
    for m in field.metadata:
        for name, ok in (("gt", lambda b: x > b), ("ge", lambda b: x >= b),
                         ("lt", lambda b: x < b), ("le", lambda b: x <= b)):  # fmt: skip
            bound = getattr(m, name, None)
            if bound is not None and not ok(bound):
                return False
    return True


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
        return parts[0], model, TOP_FIELDS.get(parts[0])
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
                f"unknown section [{key}] (allowed: {', '.join(SECTION_NAMES)})",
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
