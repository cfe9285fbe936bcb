"""The ``[cell]`` settings of the periodic box (``kind = "box"``): homogeneous granular gas."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator, model_validator

from granflow.sections import (
    CELL_SIDE,
    CLOSE_PACKING,
    MAX_CELLS,
    MAX_PARTICLES,
    MAX_START_FRACTION,
    RSA_MAX_FRACTION,
    SCALE_MAX,
    SCALE_MIN,
    _CellBase,
    _custom,
    _fmt,
    _note,
    cells_along,
    check_cell_grid,
)

__all__ = ["BoxCell"]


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
        ge=SCALE_MIN,
        le=SCALE_MAX,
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

    @model_validator(mode="after")
    def _check_cell_grid(self) -> BoxCell:
        # the grid covers the area N pi / nu, whatever the aspect: nu sets its size
        low = self.particles * math.pi / (CELL_SIDE**2 * MAX_CELLS)
        what = f"a box {self.lx:.3g} x {self.ly:.3g} R for {self.particles} disks"
        nx, ny = self.cell_grid
        check_cell_grid(nx, ny, "cell.solid_fraction", self.solid_fraction, f">= {low:.4g}", what)
        return self

    @property
    def cell_grid(self) -> tuple[float, float]:
        """Columns and rows of the engine's cell grid (floats: inf for a box too large to
        build)."""
        return cells_along(self.lx), cells_along(self.ly)

    @property
    def lx(self) -> float:
        """Box length Lx = sqrt(N pi / (nu aspect)), in R."""
        denominator = self.solid_fraction * self.aspect
        if denominator > 0.0:
            return math.sqrt(self.particles * math.pi / denominator)
        # nu aspect underflows: two square roots (inf, if need be; the grid check refuses it)
        return math.sqrt(self.particles * math.pi / self.solid_fraction) / math.sqrt(self.aspect)

    @property
    def ly(self) -> float:
        """Box height Ly = aspect Lx, in R."""
        return self.aspect * self.lx

    @property
    def area(self) -> float:
        """Box area Lx Ly, in R^2."""
        return self.lx * self.ly
