"""The ``[cell]`` settings of uniform simple shear (``kind = "shear"``): Lees-Edwards images."""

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
    _CellBase,
    _custom,
    _fmt,
    _note,
    cells_along,
    check_cell_grid,
)

__all__ = ["MIN_CELLS", "ShearCell"]

#: Fewest cells (of at least a diameter) the box must span in x and in y: the sliding cell
#: rows need a row above and below every row, distinct from it
MIN_CELLS = 3
CELL_SIZE = CELL_SIDE  # the engine's smallest cell side, in R (granflow.simulation.Simulation)


class ShearCell(_CellBase):
    """Uniform simple shear, u = gamma (y - Ly/2), in a box with Lees-Edwards images (no
    walls): the image of the box above is shifted by gamma Ly t in x and moves at gamma Ly."""

    _section: ClassVar[tuple[str, ...]] = ("cell", "shear")

    kind: Literal["shear"] = Field(
        description="Cell kind: uniform simple shear with Lees-Edwards images (no walls)."
    )
    particles: int = Field(
        ge=2, le=MAX_PARTICLES, description="Number of disks N (radius R = 1, mass m = 1)."
    )
    solid_fraction: float = Field(
        gt=0.0,
        le=MAX_START_FRACTION,
        description=(
            "Solid fraction nu = N pi R^2 / (Lx Ly), fixed (the box does not change). The start "
            f"is random sequential placement for nu <= {RSA_MAX_FRACTION} and a randomly "
            f"perturbed triangular lattice above, which reaches at most {MAX_START_FRACTION}."
        ),
        json_schema_extra=_note(
            f"{MAX_START_FRACTION} is the highest start density: a perturbed triangular lattice "
            f"cannot be built above it; close packing is {CLOSE_PACKING:.4f}"
        ),
    )
    aspect: float = Field(1.0, gt=0.0, description="Box aspect ratio Ly / Lx (height / length).")
    shear_rate: float = Field(
        1.0,
        gt=0.0,
        description=(
            "Shear rate gamma = du/dy, in U/R. Hard disks have no velocity scale of their own: "
            "U is the unit the results are given in (gamma = 1: U = gamma R), and the results "
            "scale exactly as gamma (velocities), gamma^2 (T, stresses)."
        ),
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
    def _check_fits(self) -> ShearCell:
        for axis, side, hint in (("y", self.ly, "a larger"), ("x", self.lx, "a smaller")):
            if cells_along(side) < MIN_CELLS:
                raise _custom(
                    "cell.aspect",
                    f"cell.aspect = {_fmt(self.aspect)} with {self.particles} disks at solid "
                    f"fraction {_fmt(self.solid_fraction)} gives a box {self.lx:.3g} x "
                    f"{self.ly:.3g}: L{axis} must be at least {MIN_CELLS * CELL_SIZE:g} R "
                    f"({MIN_CELLS} diameters) for Lees-Edwards shear; use more disks or {hint} "
                    "aspect",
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
    def _check_cell_grid(self) -> ShearCell:
        # the grid covers the area N pi / nu, whatever the aspect: nu sets its size
        low = self.particles * math.pi / (CELL_SIDE**2 * MAX_CELLS)
        what = f"a box {self.lx:.3g} x {self.ly:.3g} R for {self.particles} disks"
        nx, ny = self.cell_grid
        check_cell_grid(nx, ny, "cell.solid_fraction", self.solid_fraction, f">= {low:.4g}", what)
        return self

    @property
    def cell_grid(self) -> tuple[float, float]:
        """Columns and rows of the engine's cell grid (the sliding rows' cells are as wide as
        the box's, :data:`granflow.engine.LE_REACH` = 1)."""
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
