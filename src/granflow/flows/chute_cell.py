"""The ``[cell]`` settings of the inclined chute (``kind = "chute"``, the paper's second flow).

The chute is periodic in x with length L, closed below by a floor and open above (a free
surface), tilted by ``angle`` degrees: in the chute's frame (x down the slope, y normal to the
floor) gravity is ``g (sin(angle), -cos(angle))``.

Units: g = 1 and R = 1 (and m = 1). The velocity unit is sqrt(g R), in place of the Couette
cell's wall speed U, the time unit sqrt(R / g) (so ``run.tc`` is in sqrt(R / g) here), and
stresses are reported in rho_p g R with rho_p = m / (pi R^2), the disk's own areal density.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from granflow.flows.couette_cell import Lattice, square_lattice
from granflow.sections import (
    MAX_CELLS,
    MAX_PARTICLES,
    MAX_START_FRACTION,
    SQUARE_PACKING,
    _CellBase,
    _custom,
    _fmt,
    _note,
    cells_along,
    check_cell_grid,
)

__all__ = ["FLOOR_START_GAP", "ChuteCell"]

#: The start lattice's lowest row of disks clears the top of the floor by this much, in R.
FLOOR_START_GAP = 0.05


class ChuteCell(_CellBase):
    """Gravity-driven flow down an incline, periodic in x, with a floor and a free surface."""

    _section: ClassVar[tuple[str, ...]] = ("cell", "chute")

    kind: Literal["chute"] = Field(
        description=(
            "Cell kind: flow down an incline under gravity, a floor below and a free surface "
            "above (units g = R = 1: velocities in sqrt(g R), times in sqrt(R / g))."
        )
    )
    particles: int = Field(
        ge=1, le=MAX_PARTICLES, description="Number of disks N (radius R = 1, mass m = 1)."
    )
    length: float = Field(40.0, gt=0.0, description="Period L/R along the slope.")
    angle: float = Field(
        gt=0.0,
        lt=90.0,
        description=(
            "Inclination of the chute, in degrees: gravity is g (sin(angle), -cos(angle)) in "
            "the chute's frame (x down the slope, y normal to the floor)."
        ),
        json_schema_extra=_note("degrees; 0 is a level floor with no flow, 90 a vertical wall"),
    )
    floor: Literal["A", "B", "bumpy"] = Field(
        description=(
            'Floor (case-insensitive): "A" flat and fully rough (the rule of type-A walls), '
            '"B" flat, the centre takes the floor\'s velocity (type-B walls), "bumpy" a row of '
            "fixed disks of radius R centred on the floor line, floor_spacing apart, with the "
            "type-A rule (a flat type-A floor lies beneath them)."
        )
    )
    floor_spacing: float | None = Field(
        None,
        ge=2.0,
        description=(
            "Bumpy floor: centre spacing of the fixed floor disks, in R (>= 2R, touching). "
            "The floor holds floor(L / floor_spacing) disks spaced evenly over L, so the "
            "spacing is L over that number (floor_spacing itself when it divides L)."
        ),
        json_schema_extra=_note("fixed disks of radius R closer than 2R would overlap"),
    )
    floor_restitution: float | None = Field(
        None,
        gt=0.0,
        le=1.0,
        description=(
            "Normal coefficient of restitution of the floor (flat, or its fixed disks); "
            "default material.wall_restitution."
        ),
    )
    start_solid_fraction: float = Field(
        0.5,
        gt=0.0,
        le=MAX_START_FRACTION,
        description=(
            "Solid fraction of the start: a randomly perturbed square lattice of height "
            "H0 = N pi R^2 / (L nu) just above the floor (a square lattice holds at most "
            "pi/4), velocities randomly perturbed about rest."
        ),
    )
    strip_height: float | None = Field(
        None,
        gt=2.0,
        description=(
            "Top of the strips of the profiles, in R above the floor line (the strips span "
            "[0, strip_height] and stay fixed while averaging). Default: set when averaging "
            "starts, 1.25 times the highest disk top seen over the end of the settling phase "
            "plus 2R; nu falls to 0 above the free surface."
        ),
    )

    @field_validator("floor", mode="before")
    @classmethod
    def _floor_name(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            return text.lower() if text.lower() == "bumpy" else text.upper()
        return value

    @model_validator(mode="after")
    def _check_floor_and_fit(self) -> ChuteCell:
        n, length = self.particles, self.length
        if length < 2.0:
            raise _custom(
                "cell.length",
                f"cell.length = {_fmt(length)} is out of range: must be >= 2 (a diameter), "
                "or a disk overlaps its periodic image",
            )
        if self.floor == "bumpy":
            if self.floor_spacing is None:
                raise _custom(
                    "cell.floor_spacing",
                    'missing setting cell.floor_spacing (needed with cell.floor = "bumpy": the '
                    "centre spacing of the fixed floor disks, a number >= 2)",
                )
            if self.floor_spacing > length:
                raise _custom(
                    "cell.floor_spacing",
                    f"cell.floor_spacing = {_fmt(self.floor_spacing)} is out of range: must be "
                    f"in [2, {_fmt(length)}] (at most cell.length, or no floor disk fits)",
                )
        elif self.floor_spacing is not None:
            raise _custom(
                "cell.floor_spacing",
                f"cell.floor_spacing = {_fmt(self.floor_spacing)} applies only to a bumpy "
                f"floor (cell.floor = {_fmt(self.floor)}): remove it or set "
                'cell.floor = "bumpy"',
            )
        h0 = self.start_height
        if h0 < 2.0:
            raise _custom(
                "cell.start_solid_fraction",
                f"cell.start_solid_fraction = {_fmt(self.start_solid_fraction)}: N = {n} disks "
                f"in length {_fmt(length)} start in a layer H0 = N pi / (L nu) = {h0:.3g} "
                "high, less than a diameter; use more disks, a shorter cell.length or a lower "
                "start fraction",
            )
        if self.start_lattice.spacing < 2.0 * (1.0 + 1e-9):  # the start generator's margin
            raise _custom(
                "cell.start_solid_fraction",
                f"cell.start_solid_fraction = {_fmt(self.start_solid_fraction)} is too dense "
                f"for a square-lattice start of {n} disks in length {_fmt(length)} (lattice "
                f"spacing {self.start_lattice.spacing:.3g} < 2); a square lattice holds at "
                f"most pi/4 = {SQUARE_PACKING:.4f}",
            )
        nx, ny = self.cell_grid
        if not nx * ny <= MAX_CELLS:
            check_cell_grid(nx, ny, "cell.length", length,
                            f"<= {2.0 * MAX_CELLS / max(ny, 1.0):.4g}",
                            f"a chute of length {_fmt(length)} R")  # fmt: skip
        return self

    @property
    def height_capacity(self) -> float:
        """The height, in R, that the engine's cell grid covers at the start: twice the start
        layer's top, at least 20 R above it (it is regridded when the flow rises higher)."""
        top = self.floor_top + FLOOR_START_GAP + self.start_height
        return max(2.0 * top, top + 20.0)

    @property
    def cell_grid(self) -> tuple[float, float]:
        """Columns and rows of the engine's cell grid at the start."""
        return cells_along(self.length), cells_along(self.height_capacity)

    @property
    def floor_count(self) -> int:
        """Number of fixed disks of a bumpy floor (0 for a flat floor)."""
        if self.floor != "bumpy":
            return 0
        return max(int(math.floor(self.length / self.floor_spacing * (1.0 + 1e-12))), 1)

    @property
    def floor_pitch(self) -> float:
        """Actual centre spacing of the floor disks, L / floor_count (nan for a flat floor)."""
        count = self.floor_count
        return self.length / count if count else math.nan

    @property
    def floor_top(self) -> float:
        """Height of the floor's top above the floor line: R for a bumpy floor, 0 if flat."""
        return 1.0 if self.floor == "bumpy" else 0.0

    @property
    def start_height(self) -> float:
        """Thickness H0 / R of the start layer, N pi / (L nu_start)."""
        return self.particles * math.pi / (self.length * self.start_solid_fraction)

    @property
    def start_lattice(self) -> Lattice:
        """The square-ish start lattice of N sites in L x H0 (see :func:`square_lattice`)."""
        return square_lattice(self.particles, self.length, self.start_height)

    @property
    def gravity(self) -> tuple[float, float]:
        """Gravity (g_x, g_y) = (sin(angle), -cos(angle)) in the chute's frame (g = 1)."""
        a = math.radians(self.angle)
        return math.sin(a), -math.cos(a)
