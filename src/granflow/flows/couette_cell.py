"""The ``[cell]`` settings of the Couette cell (``kind = "couette"``, the paper's figure 1)."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal, NamedTuple

from pydantic import Field, field_validator, model_validator

from granflow.sections import (
    CELL_SIDE,
    CLOSE_PACKING,
    MAX_CELLS,
    MAX_PARTICLES,
    MAX_START_FRACTION,
    SCALE_MAX,
    SCALE_MIN,
    SQUARE_PACKING,
    _CellBase,
    _custom,
    _fmt,
    _note,
    cells_along,
    check_cell_grid,
)

__all__ = ["PAPER_STRESS_FACTOR", "CouetteCell", "Lattice", "square_lattice"]

#: granflow's normal stress per unit of the paper's printed sigma_N. The paper divides
#: stresses by m U^2 / R^3 (section 2), a 3-D stress: the disks read as cylinders of
#: thickness d = 2R, sigma*_3D = sigma*_2D / d. With rho_p = m / (pi R^2),
#: sigma / (rho_p U^2) = sigma*_2D pi R^2 / (m U^2) = 2 pi sigma*_3D R^3 / (m U^2), so
#: ``normal_stress = 2 pi normal_stress_paper``. The captions then ask for
#: f_yy = sigma_N (H/R)^2 = 0.16 -> 1.005 in granflow's unit, just above the least value a
#: steady type-B flow reaches, and eq. (3)'s 0.567 -> 3.56, which gives nu = 0.59 where
#: figure 2(a) suggests 0.56 (docs/reproduction.md has the measurements behind this choice).
PAPER_STRESS_FACTOR = 2.0 * math.pi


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
        ge=SCALE_MIN,
        le=SCALE_MAX,
        description=(
            "Normal stress sigma_N = sigma_N* / (rho_p U^2), rho_p = m / (pi R^2), held by "
            "moving the upper wall (stress control). Give one of normal_stress, "
            "normal_stress_paper, gap."
        ),
    )
    normal_stress_paper: float | None = Field(
        None,
        gt=0.0,
        description=(
            "The normal stress in the unit of the paper's captions (sigma_N* R^3 / (m U^2) "
            "for disks read as cylinders of thickness 2R): normal_stress = 2 pi times it. "
            "Give one of normal_stress, normal_stress_paper, gap."
        ),
    )
    gap: float | None = Field(
        None,
        gt=2.0,
        description=(
            "Fixed wall separation H/R (fixed-gap mode). Give one of normal_stress, "
            "normal_stress_paper, gap."
        ),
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
    wall_speed: float = Field(
        1.0, ge=SCALE_MIN, le=SCALE_MAX, description="Upper-wall speed, in U."
    )

    @field_validator("wall", mode="before")
    @classmethod
    def _upper_wall(cls, value: Any) -> Any:
        return value.strip().upper() if isinstance(value, str) else value

    @model_validator(mode="after")
    def _check_mode_and_fit(self) -> CouetteCell:
        given = [v is not None for v in (self.normal_stress, self.normal_stress_paper, self.gap)]
        if sum(given) != 1:
            raise _custom(
                "cell",
                "cell: give exactly one of normal_stress (stress control), normal_stress_paper "
                "(the same in the paper's unit) or gap (fixed gap)",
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

    @model_validator(mode="after")
    def _check_cell_grid(self) -> CouetteCell:
        nx, ny = self.cell_grid
        if nx * ny <= MAX_CELLS:
            return self
        # the largest start height whose grid fits beside these columns (capacity 2 H0)
        h_max = 0.5 * CELL_SIDE * math.floor(MAX_CELLS / nx) if nx <= MAX_CELLS else 0.0
        if nx > MAX_CELLS or nx > ny:  # the length is what makes the grid large
            key, value, what = "cell.length", self.length, f"a length of {_fmt(self.length)} R"
            rows = 1.0 if nx > MAX_CELLS else ny  # the length alone, or beside these rows
            bound = f"<= {CELL_SIDE * MAX_CELLS / rows:.4g}"
        elif self.gap is not None:
            key, value, what = "cell.gap", self.gap, f"a gap of {_fmt(self.gap)} R"
            bound = f"<= {h_max:.4g}"
        else:
            key, value = "cell.start_solid_fraction", self.start_solid_fraction
            what = f"the start height H0 = N pi / (L nu) = {self.start_height:.3g} R"
            low = self.particles * math.pi / (self.length * h_max) if h_max > 0 else math.inf
            bound = f">= {low:.4g}"
        check_cell_grid(nx, ny, key, value, bound, what)
        return self

    @property
    def height_capacity(self) -> float:
        """The height, in R, that the engine's cell grid covers at the start (room for the gap
        to grow; it is enlarged when the gap outgrows it)."""
        h0 = self.start_height
        return max(2.0 * h0, h0 + 20.0)

    @property
    def cell_grid(self) -> tuple[float, float]:
        """Columns and rows of the engine's cell grid at the start (floats: they may be
        inf for a cell too large to build)."""
        return cells_along(self.length), cells_along(self.height_capacity)

    @property
    def stress_control(self) -> bool:
        """True when the upper wall moves to hold a normal stress; False for a fixed gap."""
        return self.gap is None

    @property
    def target_normal_stress(self) -> float | None:
        """The normal stress the upper wall holds, in granflow's unit sigma / (rho_p U^2):
        ``normal_stress``, or :data:`PAPER_STRESS_FACTOR` times ``normal_stress_paper``;
        None for a fixed gap."""
        if self.normal_stress_paper is not None:
            return PAPER_STRESS_FACTOR * self.normal_stress_paper
        return self.normal_stress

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
