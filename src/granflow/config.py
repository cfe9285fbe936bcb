"""Run configuration: validated settings from a TOML file or a dict with the same keys.

Engine units: disk radius R = 1, disk mass m = 1, upper-wall speed U = 1 (in the chute, g = 1:
the velocity unit is sqrt(g R) and the time unit sqrt(R / g) instead). Stresses are
sigma = sigma* / (rho_p U^2) with rho_p = m / (pi R^2), the disk's own areal density; with this
choice sigma_N is dimensionless in 2-D and f_yy = sigma_N (H/R)^2 (the paper's eq. 3 and 7; its
text's sigma_N* R/(m U) is not dimensionless in 2-D).

A config has five sections::

    [cell]      geometry and disk count; ``kind`` selects the model ("box", "couette",
                "chute", "shear")
    [material]  collision rule (Walton's e, mu, b; the paper's fully rough rule by default)
    [run]       seed, durations, sampling, inelastic-collapse guard, stress control
    [output]    trajectory, snapshot and checkpoint cadence
    [measure]   histogram and strip settings

Durations are in collisions per particle. Every invalid value raises :class:`ConfigError` with
one line naming the dotted setting and its allowed range.

Cell kinds are a discriminated union on ``kind``: each kind is its own model (only its keys are
accepted, each with its own bounds and checks), kept beside its flow in ``granflow/flows/``
(``box_cell.py``, ``couette_cell.py``, ``chute_cell.py``, ``shear_cell.py``). To add a kind,
subclass :class:`granflow.sections._CellBase` there with ``kind: Literal["chute"]``, its fields
and its checks, and list it in :data:`CELL_MODELS` below: the ``Cell`` union, the error
messages, the override checks and :func:`docs_table` all follow. The shared sections and the
error machinery live in :mod:`granflow.sections`.
"""

from __future__ import annotations

import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Annotated, Any, Union

import tomli_w
from pydantic import Field, model_validator
from pydantic.fields import FieldInfo

from granflow.errors import ConfigError
from granflow.flows.box_cell import BoxCell
from granflow.flows.chute_cell import ChuteCell
from granflow.flows.couette_cell import CouetteCell, Lattice, square_lattice
from granflow.flows.shear_cell import ShearCell
from granflow.sections import (
    CELL_MODELS,
    CLOSE_PACKING,
    MAX_PARTICLES,
    MAX_START_FRACTION,
    RSA_MAX_FRACTION,
    SECTION_NAMES,
    SECTIONS,
    SQUARE_PACKING,
    TOP_FIELDS,
    Material,
    Measure,
    Output,
    Run,
    _fmt,
    _Section,
    allowed_text,
    check_run_length,
)

__all__ = [
    "CELL_MODELS",
    "CLOSE_PACKING",
    "MAX_PARTICLES",
    "MAX_START_FRACTION",
    "RSA_MAX_FRACTION",
    "SECTIONS",
    "SQUARE_PACKING",
    "BoxCell",
    "ChuteCell",
    "Config",
    "CouetteCell",
    "Lattice",
    "Material",
    "Measure",
    "Output",
    "Run",
    "ShearCell",
    "docs_table",
    "load_config",
    "parse_override",
    "square_lattice",
]

CELL_MODELS.update(box=BoxCell, couette=CouetteCell, chute=ChuteCell, shear=ShearCell)

#: The ``[cell]`` section: one of :data:`CELL_MODELS`, chosen by ``kind``.
Cell = Annotated[Union[tuple(CELL_MODELS.values())], Field(discriminator="kind")]  # noqa: UP007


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

    @model_validator(mode="after")
    def _check_run_length(self) -> Config:
        check_run_length(self)
        return self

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


TOP_FIELDS.update(Config.model_fields)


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
    if section not in SECTION_NAMES:
        raise ConfigError(
            f"unknown setting {section}.{key} in override {text!r} "
            f"(allowed sections: {', '.join(SECTION_NAMES)})",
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
        raise ConfigError(
            f"cannot override {section}.{key}: [{section}] is not a table", key=f"{section}.{key}"
        )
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
