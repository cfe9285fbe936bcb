"""The Python face of the engine: build a system, run it, read it, save it.

A :class:`Simulation` owns the engine state (the disk records, cell heads and calendar, see
:mod:`granflow.engine`), the geometry and material settings, and the accumulators that the
compiled loop fills (collision counts, wall impulses, collisional virial). ``run`` advances the
system by a number of collisions per particle or a span of time; reading positions, energies or
stresses never perturbs the trajectory, and :meth:`save` / :meth:`load` round-trip the complete
state, so a reloaded run continues bit for bit.

Collisions per particle are the mean of the disks' own collision counters: a disk-disk
collision adds one to each of its two disks, a wall collision one to its disk.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from time import perf_counter

import numpy as np

from granflow import engine as eg
from granflow import invariants
from granflow.calendar import new_queue, queue_nbytes, queue_rebuild
from granflow.engine import DONE_TIME, ERR_ESCAPE, ERR_OVERLAP, run_events
from granflow.errors import ConfigError, RunError, StateError
from granflow.io import load_npz, save_npz
from granflow.memory import packed
from granflow.sections import CELL_SIDE, Material

STATE_FIELDS = ("kin", "link", "head")  # the saved part of the engine state, in order
WRAP = 2**32  # the engine counts each disk's collisions modulo WRAP
#: the columns of the disk records, by name (see :mod:`granflow.engine`)
COLUMNS = {
    "t_coll": (eg.S_KIN, eg.K_TCOLL), "t_cross": (eg.S_KIN, eg.K_TCROSS),
    "x": (eg.S_KIN, eg.K_X), "y": (eg.S_KIN, eg.K_Y), "u": (eg.S_KIN, eg.K_U),
    "v": (eg.S_KIN, eg.K_V), "w": (eg.S_KIN, eg.K_W), "t": (eg.S_KIN, eg.K_T),
    "nxt": (eg.S_LINK, eg.L_NXT), "prv": (eg.S_LINK, eg.L_PRV),
    "cellx": (eg.S_LINK, eg.L_CX), "celly": (eg.S_LINK, eg.L_CY),
    "partner": (eg.S_LINK, eg.L_PARTNER), "cross_dir": (eg.S_LINK, eg.L_DIR),
    "ncol32": (eg.S_LINK, eg.L_NCOL), "p_ncol": (eg.S_LINK, eg.L_PNCOL),
}  # fmt: skip
OVERLAP_TOL = 1e-9  # relative to the diameter: what round-off may leave, never more
FORMAT_VERSION = 2  # 1: one array a field (read, and converted, by load)
NOTHING_TO_DO = np.empty(0, dtype=np.int64)
#: every attribute of a Simulation that :meth:`Simulation.state_arrays` restores (directly or
#: derived); checkpoints refuse a Simulation with any other, which a saved state would lose
SAVED_ATTRIBUTES = frozenset({
    "material", "periodic_y", "lx", "prm", "iprm", "state", "_ncol", "ids", "now", "counts",
    "acc", "_ncol_synced", "strip_vir", "angle_hist", "fixed",
})  # fmt: skip
#: attributes a loaded state starts afresh: the wall-clock time spent in the engine
CLOCK_ATTRIBUTES = frozenset({"wall_seconds"})
#: attributes a loaded state recomputes from the saved ones (the disk count, the increments,
#: the fixed disks' cell lists) or grows again when needed (the lab frame's records' room)
DERIVED_ATTRIBUTES = frozenset({"_n", "_increments", "_fixed_lists", "_still", "_lab"})
MATERIAL_FIELDS = tuple(Material.model_fields)
#: the settings the engine moves on as it runs: the Lees-Edwards offset's reference
LE_STATE = [eg.P_LE_T, eg.P_LE_CELL, eg.P_LE_ROW0]
#: ... and the moving grid's (what a snapshot takes with the disk records)
MOVING_STATE = [*LE_STATE, eg.P_TGRID]


#: Collisions per disk (and at least :data:`FROZEN_LEAST`) at one instant after which a run
#: is stopped as frozen (:meth:`Simulation._check_time_moves`): no flow collides that often
#: between two representable times (at t ~ 10 they are 2e-15 apart).
FROZEN_COLLISIONS = 16
FROZEN_LEAST = 2**20


class Simulation:
    """An event-driven simulation of rough inelastic disks (radius R = 1, mass m = 1).

    Build one with :meth:`box` (fully periodic), :meth:`from_config`, or
    :func:`granflow.flows.couette.couette_simulation`; then :meth:`run`.

    The cell is periodic in x; in y periodic (``periodic_y``) or closed by a floor at ``y_lo``
    and an upper wall at ``y_hi`` (type ``wall_type``: 1 rough, type A; 2 no-slip, type B), or
    only by the floor (``open_top``: a free surface; the cells cover ``height_capacity`` and
    their top row is open-ended, ``y_hi`` only bounds the strips of the stress profile). The
    sources of a chute (:mod:`granflow.engine`, "Gravity and the floor of a chute"):

    * ``gravity = (gx, gy)``: uniform gravity (per unit mass, in units of R and the time unit);
    * ``floor_disks``: fixed disks of radius R making a bumpy floor, an array of centres'
      x (centres on the floor line ``y_lo``, half sunk in it) or of centres ``(x, y)``; they
      take the wall's tangential rule and their own normal restitution
      ``floor_restitution`` (the material's ``wall_restitution`` if not given).

    ``shear_rate = gamma > 0`` (a box periodic in y, at least 3 cells high) gives it
    Lees-Edwards images: uniform simple shear with the streaming velocity
    ``gamma (y - Ly / 2)`` (:mod:`granflow.engine`, "Lees-Edwards images";
    :func:`granflow.flows.shear.shear_simulation`).

    The engine's cell grid may follow a walled cell's flow (no gravity, floor disks or open
    top): ``grid_speed`` moves it in x as a whole, ``grid_shear = gamma > 0`` slides its rows,
    the row at height y moving at ``gamma y`` (:mod:`granflow.engine`, "The moving grid",
    "Sliding rows between walls"). Neither changes a collision; the disks cross cells at their
    speed relative to the grid, so a grid that follows the flow spares the crossings its
    streaming makes. Positions and velocities read here are the lab's in every case.
    """

    radius = 1.0
    cell_size = CELL_SIDE  # smallest cell side, in R; at least a diameter for the 3 x 3 scan

    def __init__(self, x, y, u, v, w, *, lx, ly, periodic_y, material, wall_type=0,
                 y_lo=0.0, y_hi=None, wall_speed=0.0, tc=0.0, strips=0, angle_bins=0,
                 bulk=(0.0, 0.0), height_capacity=None, gravity=(0.0, 0.0), floor_disks=None,
                 floor_restitution=None, open_top=False, shear_rate=0.0, grid_speed=0.0,
                 grid_shear=0.0, check=True):  # fmt: skip
        n = len(x)
        if n < 1:
            raise StateError("cell.particles must be at least 1")
        gx, gy = _gravity(gravity)
        if open_top and periodic_y:
            raise ConfigError("open_top = True needs a floor: periodic_y must be False")
        if open_top and not gy < 0.0:
            raise ConfigError(
                f"open_top = True needs gravity into the floor: gravity[1] = {gy!r} must be < 0"
            )
        e_f = material.wall_restitution if floor_restitution is None else floor_restitution
        if not 0.0 < e_f <= 1.0:
            raise ConfigError(f"floor_restitution = {e_f!r} is out of range: must be in (0, 1]")
        self.material = material
        self.periodic_y = bool(periodic_y)
        self.lx = float(lx)
        r = self.radius
        self.prm = np.zeros(eg.P_SIZE)
        self.iprm = np.zeros(eg.IP_SIZE, dtype=np.int64)
        nxc = max(int(math.floor(lx / (self.cell_size * r))), 1)
        self.prm[eg.P_LX] = lx
        self.prm[eg.P_CW] = lx / nxc
        self.iprm[eg.IP_NX] = nxc
        if periodic_y:
            nyc = max(int(math.floor(ly / (self.cell_size * r))), 1)
            self.prm[eg.P_LY] = ly
            self.prm[eg.P_CH] = ly / nyc
            self.iprm[eg.IP_NY] = nyc
            self.iprm[eg.IP_PERIODIC_Y] = 1
        else:
            y_hi = float(ly if y_hi is None else y_hi)
            self.prm[eg.P_YLO] = y_lo
            self.prm[eg.P_YHI] = y_hi
            self.prm[eg.P_YREACH] = y_hi
            self._set_wall_grid(height_capacity or y_hi)
        self.iprm[eg.IP_WALL] = wall_type
        self.iprm[eg.IP_NSTRIP] = strips
        self.iprm[eg.IP_NANGLE] = angle_bins
        self.prm[eg.P_R] = r
        self.prm[eg.P_E] = material.restitution
        self.prm[eg.P_B] = material.tangential_restitution
        self.prm[eg.P_MU] = material.friction
        self.prm[eg.P_BETA] = material.inertia
        self.prm[eg.P_EW] = material.wall_restitution
        self.prm[eg.P_BW] = material.wall_tangential_restitution
        self.prm[eg.P_MUW] = material.wall_friction
        self.prm[eg.P_UWALL] = wall_speed
        self.prm[eg.P_TC] = tc
        self.prm[eg.P_BULK_LO], self.prm[eg.P_BULK_HI] = bulk
        self.prm[eg.P_GX] = gx
        self.prm[eg.P_GY] = gy
        self.prm[eg.P_EF] = e_f
        self.iprm[eg.IP_OPEN_TOP] = int(bool(open_top))
        self.fixed = _floor_disks(floor_disks, self.lx, self.prm[eg.P_LY], self.periodic_y, y_lo)
        self._set_shear(shear_rate)
        self._set_grid_speed(grid_speed)
        self._set_grid_shear(grid_shear)

        ncell = int(self.iprm[eg.IP_NX] * self.iprm[eg.IP_NY])
        f8 = np.float64
        kin = np.zeros((n, eg.K_SIZE), dtype=f8)
        kin[:, eg.K_TCOLL] = kin[:, eg.K_TCROSS] = np.inf
        for col, values in ((eg.K_X, x), (eg.K_Y, y), (eg.K_U, u), (eg.K_V, v), (eg.K_W, w)):
            kin[:, col] = values
        if self.sliding_rows:
            # in the frame of the bottom row (t = 0: the frames start aligned); the engine then
            # moves each disk into its own row's frame
            kin[:, eg.K_U] -= eg.row_velocity(self.prm, self.iprm, 0)
        link = np.zeros((n, eg.L_SIZE), dtype=np.int32)
        link[:, eg.L_PARTNER] = eg.NO_PARTNER
        self.state = packed((kin, link, np.full(ncell, -1, dtype=np.int32), *new_queue(n)))
        self._ncol = np.zeros(n, dtype=np.int64)
        self.ids = np.arange(n, dtype=np.int64)
        self.now = 0.0
        self.counts = np.zeros(eg.C_SIZE, dtype=np.int64)
        self.acc = np.zeros(eg.A_SIZE)
        self._ncol_synced = 0  # the increments at the last widening of the counts
        self.strip_vir = np.zeros((max(strips, 1), 4))
        self.angle_hist = np.zeros(max(angle_bins, 1), dtype=np.int64)
        self.wall_seconds = 0.0
        self._n = n
        self.rebuild()
        if check:
            self._check_no_overlap()

    def __setstate__(self, state):
        # (a simulation pickled before n and the increments were kept: find them)
        self.__dict__.update(state)
        self._n = self.state[eg.S_KIN].shape[0]
        self._count_increments()

    # ------------------------------------------------------------------------------ building
    def _set_grid_speed(self, grid_speed):
        """The cell grid moves at ``grid_speed`` in x (from t = 0): a disk crosses cells at its
        speed relative to the grid, so a grid moving with the mean flow spares the crossings
        the flow's own streaming makes (a walled cell without gravity, floor disks or shear)."""
        vg = float(grid_speed)
        if not math.isfinite(vg):
            raise ConfigError(f"grid_speed = {grid_speed!r} is out of range: must be finite")
        if vg != 0.0 and not self._grid_may_move():
            raise ConfigError("grid_speed != 0 needs a walled cell without gravity, floor disks, "
                              "an open top or shear")  # fmt: skip
        self.prm[eg.P_VGRID] = vg
        self.prm[eg.P_TGRID] = 0.0

    def _grid_may_move(self):
        # the engine moves the grid only in a walled cell without gravity, floor disks, an
        # open top or shear: elsewhere its cells would not be where it looks
        return not self.periodic_y and not self._chute()

    def _set_grid_shear(self, grid_shear):
        """The cell rows of a walled cell slide in x, the row at height y at ``grid_shear y``
        (from t = 0, the rows aligned then): a disk crosses cells at its speed relative to its
        row, so rows sliding with a sheared flow spare the crossings its streaming makes."""
        gamma = float(grid_shear)
        if not (math.isfinite(gamma) and gamma >= 0.0):
            raise ConfigError(f"grid_shear = {grid_shear!r} is out of range: must be finite, >= 0")
        if gamma == 0.0:
            return
        if not self._grid_may_move():
            raise ConfigError("grid_shear > 0 needs a walled cell without gravity, floor disks "
                              "or an open top")  # fmt: skip
        if self.prm[eg.P_VGRID] != 0.0:
            raise ConfigError("grid_shear > 0 and grid_speed != 0 exclude each other: the rows "
                              "slide from a bottom row at rest")  # fmt: skip
        if self.iprm[eg.IP_NX] < 3:
            raise ConfigError(
                f"grid_shear > 0 needs a cell at least 3 cells (3 diameters) long in x: "
                f"Lx = {self.lx:.4g} R holds {int(self.iprm[eg.IP_NX])}"
            )
        self.prm[eg.P_SHEAR] = gamma
        for k in LE_STATE:
            self.prm[k] = 0.0

    @property
    def sliding_rows(self) -> bool:
        """True if the engine's cell rows slide (Lees-Edwards shear, or ``grid_shear``): it
        then keeps each disk's x and u in its row's frame."""
        return bool(self.prm[eg.P_SHEAR] > 0.0)

    def lab_records(self):
        """The disk records as the compiled measurements read them (columns ``engine.K_*``):
        the engine's own (do not write) unless the cell rows slide, and then the lab frame's
        at the current time, in an array of this simulation's rewritten at each call."""
        if not self.sliding_rows:
            return self.state[eg.S_KIN]
        out = self.lab_scratch()
        eg.lab_records(self.state, self.now, self.prm, self.iprm, out)
        return out

    def lab_scratch(self):
        """Room for :func:`granflow.engine.lab_records` (the compiled loops write the lab
        frame's records into it where they sample)."""
        out = getattr(self, "_lab", None)
        if out is None or out.shape != (self._n, eg.K_SIZE):
            out = self._lab = np.empty((self._n, eg.K_SIZE))
        return out

    def grow_wall_grid(self, capacity):
        """Lay the walled cell's grid over ``capacity`` (R) in y and file every disk afresh
        (the gap outgrew the cells' room, or a chute's flow left most of them). On sliding
        rows the rows' frames change with the rows' height (see :meth:`_regrid`)."""
        self._regrid(lambda: self._set_wall_grid(capacity))

    def set_cell_grid(self, grid_speed=0.0, grid_shear=0.0):
        """From now on move the walled cell's grid at ``grid_speed``, or slide its rows at
        ``grid_shear`` (the constructor's settings; both 0: the grid at rest), every disk filed
        afresh. The cells are bookkeeping: the collisions are those of the grid before but for
        round-off."""
        if grid_speed != 0.0 and grid_shear != 0.0:
            raise ConfigError("grid_shear > 0 and grid_speed != 0 exclude each other: the rows "
                              "slide from a bottom row at rest")  # fmt: skip

        def change():
            self.prm[eg.P_VGRID] = 0.0
            self.prm[eg.P_SHEAR] = 0.0
            self._set_grid_speed(grid_speed)
            self.prm[eg.P_TGRID] = self.now  # a moving grid's columns begin at x = 0 now
            self._set_grid_shear(grid_shear)

        self._regrid(change)

    def _regrid(self, change):
        """``change()`` the cell grid's settings and file every disk afresh on the new grid.
        Where rows slide before or after, each disk is first moved into the lab frame on the
        old grid (from its row's frame, on sliding rows), then, on sliding rows after the
        change, into the bottom row's frame of the new rows, which are aligned now (the engine
        then moves each disk into its own row's), stored at its own time as before."""
        sliding = self.sliding_rows
        kin = self.state[eg.S_KIN]
        dt = self.now - kin[:, eg.K_T]
        if sliding:
            lab = eg.lab_records(self.state, self.now, self.prm, self.iprm,
                                 np.empty((self._n, eg.K_SIZE)))  # fmt: skip
            x_now, u_lab = lab[:, eg.K_X], lab[:, eg.K_U]
        else:  # (no gravity where rows may slide: straight flights)
            x_now, u_lab = kin[:, eg.K_X] + kin[:, eg.K_U] * dt, kin[:, eg.K_U].copy()
        change()
        ncell = int(self.iprm[eg.IP_NX] * self.iprm[eg.IP_NY])
        state = list(self.state)
        state[eg.S_HEAD] = np.full(ncell, -1, dtype=np.int32)
        self.state = tuple(state)
        if sliding or self.sliding_rows:
            kin, link = self.state[eg.S_KIN], self.state[eg.S_LINK]
            u_new = u_lab
            if self.sliding_rows:
                self.prm[eg.P_LE_T] = self.now
                self.prm[eg.P_LE_CELL] = 0.0
                self.prm[eg.P_LE_ROW0] = 0.0
                u_new = u_lab - eg.row_velocity(self.prm, self.iprm, 0)
                link[:, eg.L_CY] = 0
            kin[:, eg.K_U] = u_new
            kin[:, eg.K_X] = x_now - u_new * dt
        self.rebuild()

    def _set_shear(self, shear_rate):
        gamma = float(shear_rate)
        if not (math.isfinite(gamma) and gamma >= 0.0):
            raise ConfigError(f"shear_rate = {shear_rate!r} is out of range: must be finite, >= 0")
        if gamma > 0.0:
            if not self.periodic_y:
                raise ConfigError("shear_rate > 0 (Lees-Edwards images) needs a box periodic in y")
            if self._sources() is not eg.PLAIN:
                raise ConfigError("shear_rate > 0 (Lees-Edwards images) takes no gravity, "
                                  "floor disks or open top")  # fmt: skip
            for axis, cells, side in (("y", eg.IP_NY, eg.P_LY), ("x", eg.IP_NX, eg.P_LX)):
                if self.iprm[cells] < 3:
                    raise ConfigError(
                        f"Lees-Edwards shear needs a box at least 3 cells (3 diameters) across in "
                        f"{axis}: L{axis} = {self.prm[side]:.4g} R holds {int(self.iprm[cells])}"
                    )
        # the sliding cell rows start aligned at t = 0 (the engine moves their references on,
        # image shifts); cells 2 R / engine.LE_REACH wide in x (the sliding rows' stencil)
        self.prm[eg.P_SHEAR] = gamma
        for k in LE_STATE:
            self.prm[k] = 0.0
        if gamma > 0.0:
            nxc = max(int(math.floor(self.lx * eg.LE_REACH / (self.cell_size * self.radius))), 1)
            self.prm[eg.P_CW] = self.lx / nxc
            self.iprm[eg.IP_NX] = nxc

    def _set_wall_grid(self, capacity):
        r = self.radius
        nyc = max(int(math.floor(capacity / (self.cell_size * r))), 1)
        self.prm[eg.P_CH] = capacity / nyc
        self.prm[eg.P_LY] = capacity
        self.iprm[eg.IP_NY] = nyc

    @classmethod
    def box(cls, particles, solid_fraction, **settings):
        """N disks in a fully periodic box: :func:`granflow.flows.box.box_simulation`."""
        from granflow.flows.box import box_simulation

        return box_simulation(particles, solid_fraction, **settings)

    @classmethod
    def from_config(cls, config):
        """Build the system a validated :class:`granflow.config.Config` describes (the flow of
        its ``cell.kind`` builds it: :func:`granflow.flows.build_simulation`)."""
        from granflow.flows import build_simulation

        return build_simulation(config)

    def rebuild(self):
        """Re-locate every disk in its cell and predict all events afresh (after a change of
        geometry; not needed between runs)."""
        self._file_fixed()
        eg.build_events(self.state, self.now, self.prm, self.iprm, self.counts, self.acc,
                        self.strip_vir, self.angle_hist, self._fixed_lists,
                        self._sources())  # fmt: skip
        self._count_increments()

    def _sources(self):
        # the kernel for this cell: the plain one unless gravity, fixed disks or an open top,
        # or Lees-Edwards shear
        if self.prm[eg.P_SHEAR] > 0.0:
            return eg.SHEAR
        return eg.CHUTE if self._chute() else eg.PLAIN

    def _chute(self):
        # any of a chute's event sources: gravity, fixed disks, an open top
        return bool(self.prm[eg.P_GX] != 0.0 or self.prm[eg.P_GY] != 0.0 or len(self.fixed) > 0
                    or self.iprm[eg.IP_OPEN_TOP] == 1)  # fmt: skip

    def _file_fixed(self):
        # the fixed disks' lists on the present cell grid
        if len(self.fixed):
            self._fixed_lists = eg.fixed_disk_lists(self.fixed, self.prm, self.iprm)
        else:
            self._fixed_lists = eg.no_fixed_disks(int(self.iprm[eg.IP_NX] * self.iprm[eg.IP_NY]))

    @property
    def gravity(self) -> tuple[float, float]:
        """Uniform gravity ``(gx, gy)``."""
        return float(self.prm[eg.P_GX]), float(self.prm[eg.P_GY])

    @property
    def open_top(self) -> bool:
        """True if the cell has no upper wall (a free surface)."""
        return bool(self.iprm[eg.IP_OPEN_TOP])

    # ------------------------------------------------------------------------------ running
    @property
    def n(self) -> int:
        """Number of disks."""
        return self._n

    def column(self, name):
        """One column of the disk records by name (``x``, ``u``, ``t_coll``, ``cellx``, ...;
        see :data:`COLUMNS`): a view into the engine's own state, not to be written."""
        record, col = COLUMNS[name]
        return self.state[record][:, col]

    # the disks' columns, as views in engine order
    @property
    def u(self):
        """x velocities now (without gravity or shear the engine's own array: do not write;
        under shear in the lab frame, the engine keeping them in its cell rows' frames)."""
        if self.sliding_rows:
            return self.column("u") + self._row_frames()[1]
        if self.prm[eg.P_GX] == 0.0:
            return self.column("u")
        return self.column("u") + self.prm[eg.P_GX] * (self.now - self.column("t"))

    @property
    def v(self):
        """y velocities now (without gravity the engine's own array: do not write)."""
        if self.prm[eg.P_GY] == 0.0:
            return self.column("v")
        return self.column("v") + self.prm[eg.P_GY] * (self.now - self.column("t"))

    @property
    def w(self):
        """Spins (the engine's own array: do not write)."""
        return self.column("w")

    @property
    def ncol(self):
        """Each disk's collision count (a copy)."""
        self._sync_ncol()
        return self._ncol.copy()

    def _sync_ncol(self):
        # the engine keeps the counts modulo 2^32 (in the disks' records); they are widened
        # here before any disk can have wrapped (see _advance)
        now32 = self.column("ncol32").astype(np.int64) % WRAP
        self._ncol += (now32 - self._ncol) % WRAP
        self._ncol_synced = self.increments

    def memory_bytes(self) -> int:
        """Bytes held by the engine state, the disk ids and the collision counts."""
        return sum(a.nbytes for a in self.state) + self.ids.nbytes + self._ncol.nbytes

    @staticmethod
    def estimate_bytes(n: int, ncells: int) -> int:
        """What :meth:`memory_bytes` of ``n`` disks on a grid of ``ncells`` cells will be,
        without building them (to refuse a system that cannot fit before any work starts)."""
        per_disk = eg.K_SIZE * 8 + eg.L_SIZE * 4 + 8 + 8  # records, ids, collision counts
        return n * per_disk + ncells * 4 + queue_nbytes(n)

    @property
    def collisions_per_particle(self) -> float:
        """Mean number of collisions each disk has had."""
        return self._increments / self._n

    def run(
        self,
        collisions: float | None = None,
        time_span: float | None = None,
        chunk: float = 1.0,
        callback: Callable[[Simulation], None] | None = None,
    ) -> None:
        """Advance by ``collisions`` per particle or by ``time_span``, whichever comes first.

        The compiled loop returns every ``chunk`` collisions per particle (a progress bar or a
        callback can then look at a consistent state); where it returns does not change the
        trajectory.
        """
        if collisions is None and time_span is None:
            raise ValueError("run() needs collisions (per particle) or time_span")
        if collisions is not None and not collisions >= 0:
            raise ValueError(f"collisions = {collisions} must be >= 0")
        if time_span is not None and not time_span >= 0:
            raise ValueError(f"time_span = {time_span} must be >= 0")
        if not chunk > 0:
            raise ValueError(f"chunk = {chunk} must be > 0")
        t_stop = math.inf if time_span is None else self.now + float(time_span)
        n = self._n
        # the budget in whole disk-collisions (2 a pair, 1 a wall), fixed once so that
        # rounding in collisions * N can never depend on how the run is chunked
        budget = None if collisions is None else whole_collisions(collisions * n)
        target = None if budget is None else self._increments + budget
        per_chunk = max(1, budget if chunk == collisions else whole_collisions(chunk * n))
        while self.now < t_stop:
            remaining = per_chunk if target is None else target - self._increments
            if remaining <= 0:
                break
            code = self._advance(t_stop, min(remaining, per_chunk))
            if callback is not None:
                callback(self)
            if code == DONE_TIME:
                break

    @property
    def increments(self) -> int:
        """Sum of the disks' collision counters (2 per pair collision, 1 per collision with a
        wall or a fixed disk), counted from ``counts`` each time the compiled loop (their only
        writer) returns."""
        return self._increments

    def _count_increments(self):
        c = self.counts
        self._increments = (2 * c.item(eg.C_PAIR) + c.item(eg.C_WALL_LO) + c.item(eg.C_WALL_HI)
                            + c.item(eg.C_FIXED))  # fmt: skip

    def process(self, todo):
        """Re-predict the events of the disks listed in ``todo`` (after a change of the walls'
        motion) without advancing time."""
        self._advance(self.now, 0, todo)

    def run_with(self, driver, t_stop: float, max_collisions: int | None, *extra) -> int:
        """Advance with a compiled ``driver`` in place of :func:`run_events`: called with
        :func:`run_events`'s arguments followed by ``extra``, it calls :func:`run_events` (in
        steps, doing its own work between them, such as taking samples) and returns its
        ``(code, now)``. Stops at ``t_stop`` or after ``max_collisions`` disk-collisions
        (None: no budget); returns the code, checked as :meth:`run` checks it."""
        budget = WRAP // 2 if max_collisions is None else max_collisions
        return self._advance(t_stop, budget, NOTHING_TO_DO, driver, extra)

    def _advance(self, t_stop, max_collisions, todo=NOTHING_TO_DO, driver=run_events, extra=()):
        # no disk may add 2^32 collisions between two widenings of the counts: one call adds
        # at most 2^31 in all, and the counts are widened once 2^31 have been added
        max_collisions = min(max_collisions, WRAP // 2)
        if self._increments - self._ncol_synced >= WRAP // 2:
            self._sync_ncol()
        t0 = perf_counter()
        code, now = driver(
            self.state, self.now, t_stop, max_collisions, self.prm, self.iprm, self.counts,
            self.acc, self.strip_vir, self.angle_hist, todo, self._fixed_lists, self._sources(),
            *extra,
        )  # fmt: skip
        self.wall_seconds += perf_counter() - t0
        self.now = now
        self._count_increments()
        self._check_time_moves()
        if code == ERR_OVERLAP:
            raise StateError(f"overlapping disks found at t = {now:.17g}: the state is corrupt")
        if code == ERR_ESCAPE:
            raise StateError(f"a disk crossed a wall at t = {now:.17g}: the state is corrupt")
        return code

    def _check_time_moves(self):
        """Refuse to go on once :data:`FROZEN_COLLISIONS` collisions a disk have come at one
        instant (the float time bit for bit the same): collisions that no longer advance time
        (a Zeno cascade: a disk held against a fixed disk or a wall by gravity, whose contact
        lasts, or a collapsing cluster) would keep the run busy forever."""
        still = getattr(self, "_still", None)
        if still is None or self.now != still[0]:
            self._still = (self.now, self._increments)
            return
        stuck = self._increments - still[1]
        if stuck >= max(FROZEN_COLLISIONS * self._n, FROZEN_LEAST):
            raise RunError(
                f"time stopped advancing at t = {self.now:.17g}: {stuck} disk-collisions at that "
                "one instant (a disk held in contact by gravity, or a collapsing cluster: a "
                "lasting contact that hard-disk dynamics cannot follow); a larger run.tc may "
                "help"
            )

    # ------------------------------------------------------------------------------ reading
    def positions(self):
        """Disk centres ``(N, 2)`` at the current time, wrapped into the cell."""
        if self.sliding_rows:
            return self._sheared_positions()
        xs, ys = eg.synchronized(self.state, self.now, self.lx, self.prm[eg.P_LY],
                                 self.periodic_y, *self.gravity)  # fmt: skip
        return np.column_stack((xs, ys))

    # ------------------------------------------------------------------------------ shear
    @property
    def shear_rate(self) -> float:
        """The Lees-Edwards shear rate gamma (0: none; a walled cell's sliding rows are the
        grid's, :attr:`grid_shear`, not the flow's)."""
        return float(self.prm[eg.P_SHEAR]) if self.periodic_y else 0.0

    @property
    def grid_shear(self) -> float:
        """The rate at which a walled cell's cell rows slide (0: they do not)."""
        return 0.0 if self.periodic_y else float(self.prm[eg.P_SHEAR])

    @property
    def image_offset(self) -> float:
        """How far the image of the box above is shifted in x now, in [0, Lx)."""
        return float(eg.image_offset(self.prm, self.iprm, self.now))

    def _row_frames(self):
        """Per disk, where its row's frame begins in x now and the row's streaming velocity
        (on sliding rows the engine keeps x and u relative to the frame of the disk's cell
        row)."""
        ny = int(self.iprm[eg.IP_NY])
        starts = np.array([eg.row_offset(self.prm, self.iprm, r, self.now) for r in range(ny)])
        velocities = np.array([eg.row_velocity(self.prm, self.iprm, r) for r in range(ny)])
        rows = self.column("celly")
        return starts[rows], velocities[rows]

    def _sheared_positions(self):
        c = self.column
        dt = self.now - c("t")
        start, _ = self._row_frames()
        x = c("x") + c("u") * dt + start
        y = c("y") + c("v") * dt
        # a centre rounded across a y edge is its image's: shifted by the offset in x
        ly = float(self.prm[eg.P_LY])
        ky = np.floor(y / ly)
        y = y - ky * ly
        x = x - ky * self.image_offset
        x = x - self.lx * np.floor(x / self.lx)
        return np.column_stack((x, y))

    def streaming_velocity(self, y):
        """The imposed mean flow ``gamma (y - Ly / 2)`` in x at heights ``y`` (0 without
        shear)."""
        return self.shear_rate * (np.asarray(y, dtype=np.float64) - 0.5 * float(self.prm[eg.P_LY]))

    def peculiar_velocities(self):
        """``(N, 2)`` velocities relative to the imposed flow, ``(u - gamma (y - Ly/2), v)``:
        the same for a disk and its Lees-Edwards images (the lab frame's without shear)."""
        u = self.u
        if self.shear_rate > 0.0:
            u = u - self.streaming_velocity(self.positions()[:, 1])
        return np.column_stack((u, self.v))

    def velocities(self):
        """Translational velocities ``(N, 2)`` now."""
        return np.column_stack((self.u, self.v))

    def spins(self):
        """Angular velocities ``w`` (positive counter-clockwise)."""
        return self.w.copy()

    def min_gap(self):
        """Smallest surface gap between two disks and between a disk and a wall (the overlap
        invariant, checked on a fresh cell grid; ``inf`` where there is no such pair).
        Negative means overlap."""
        return invariants.min_gap(self)

    def _check_no_overlap(self):
        gap, wall_gap = self.min_gap()
        tol = OVERLAP_TOL * 2.0 * self.radius
        if gap < -tol:
            raise StateError(f"disks overlap (smallest gap {gap:.3g} R): not a valid state")
        if wall_gap < -tol:
            raise StateError(f"a disk overlaps a wall or a floor disk (gap {wall_gap:.3g} R): "
                             "not a valid state")  # fmt: skip

    def potential_energy(self):
        """Potential energy per disk in the gravity normal to the floor, ``-g_y <y>`` (m = 1;
        the component along the periodic x axis has no potential: its work is the flow's
        driving). Zero without gravity."""
        gy = self.prm[eg.P_GY]
        return 0.0 if gy == 0.0 else -float(gy) * float(np.mean(self.positions()[:, 1]))

    def kinetic_energy(self):
        """Translational and rotational kinetic energy per disk (m = R = 1), now."""
        u, v, w = self.u, self.v, self.w
        beta = self.material.inertia
        return 0.5 * float(np.mean(u * u + v * v)), 0.5 * beta * float(np.mean(w * w))

    def temperatures(self):
        """``(T_u, T_v, T_w)``: ``<u'^2>``, ``<v'^2>``, ``beta R^2 <w'^2>`` over all disks
        (eq. 1 and 2 of the paper with one strip; under shear ``u'`` is the peculiar
        velocity); their sum is T."""
        u, v, w = self.u, self.v, self.w
        if self.shear_rate > 0.0:
            u = self.peculiar_velocities()[:, 0]
        beta = self.material.inertia
        return float(np.var(u)), float(np.var(v)), beta * float(np.var(w))

    def area(self):
        """Area of the cell (with an open top: up to ``y_hi``, the strips' top)."""
        if self.periodic_y:
            return self.lx * self.prm[eg.P_LY]
        top = self.prm[eg.P_YHI] if self.open_top else self.upper_wall
        return self.lx * (top - self.prm[eg.P_YLO])

    @property
    def upper_wall(self) -> float:
        """Position of the upper wall now (walled cells; ``inf`` with an open top)."""
        if self.open_top:
            return math.inf
        return float(eg.upper_wall_position(self.prm, self.now))

    def kinetic_pressure(self):
        """Kinetic (streaming) pressure tensor ``sum m C C / A`` now, 2 x 2 (under shear ``C``
        is the peculiar velocity, :meth:`peculiar_velocities`, less its mean)."""
        u, v = self.u, self.v
        if self.shear_rate > 0.0:
            u = self.peculiar_velocities()[:, 0]
        cu = u - u.mean()
        cv = v - v.mean()
        return np.array([[cu @ cu, cu @ cv], [cv @ cu, cv @ cv]]) / self.area()

    def virial_sum(self):
        """Accumulated ``sum (r_i - r_j) J_i`` over all collisions so far, 2 x 2."""
        a = self.acc
        return np.array([[a[eg.A_VIR_XX], a[eg.A_VIR_XY]], [a[eg.A_VIR_YX], a[eg.A_VIR_YY]]])

    def stats(self):
        """Counters of what the engine did."""
        c = self.counts
        return {
            "pair_collisions": int(c[eg.C_PAIR]),
            "wall_collisions_lower": int(c[eg.C_WALL_LO]),
            "wall_collisions_upper": int(c[eg.C_WALL_HI]),
            "floor_disk_collisions": int(c[eg.C_FIXED]),
            "tc_elastic_collisions": int(c[eg.C_TC]),
            "cell_crossings": int(c[eg.C_CROSS]),
            "stale_events": int(c[eg.C_STALE]),
            "image_shifts": int(c[eg.C_SHIFT]),
            "collisions_per_particle": self.collisions_per_particle,
            "time": self.now,
            "engine_seconds": self.wall_seconds,
        }

    # ------------------------------------------------------------------------------ save/load
    def save(self, path):
        """Write the complete state (atomically) so that :meth:`load` continues exactly."""
        save_npz(path, **self.state_arrays())

    def state_arrays(self) -> dict[str, np.ndarray]:
        """The complete state as named arrays, what :meth:`save` writes and
        :meth:`from_state_arrays` reads (checkpoints store the same arrays)."""
        # the calendar is not saved: it is rebuilt from the disks' keys, in the same order
        arrays = dict(zip(STATE_FIELDS, self.state[: len(STATE_FIELDS)], strict=True))
        self._sync_ncol()
        return dict(
            format_version=np.array(FORMAT_VERSION), prm=self.prm, iprm=self.iprm,
            counts=self.counts, acc=self.acc, strip_vir=self.strip_vir,
            angle_hist=self.angle_hist, ids=self.ids, ncol=self._ncol, now=np.array(self.now),
            lx=np.array(self.lx), periodic_y=np.array(self.periodic_y),
            material=np.array([getattr(self.material, f) for f in MATERIAL_FIELDS]),
            fixed=self.fixed, **arrays,
        )  # fmt: skip

    def snapshot(self):
        """A copy of the engine state in memory, for :meth:`restore`: to run again from one
        state (benchmarks, ensembles). The counters and accumulators are not part of it; the
        references of the Lees-Edwards offset and of the moving grid are (the settings are
        not)."""
        self._sync_ncol()
        return [a.copy() for a in self.state], self.now, self._ncol.copy(), self.prm[MOVING_STATE]

    def restore(self, snap):
        """Go back to a state taken by :meth:`snapshot` of this system; the counters and
        accumulators keep running."""
        arrays, now, ncol, references = snap
        for dst, src in zip(self.state, arrays, strict=True):
            dst[...] = src
        self.prm[MOVING_STATE[: len(references)]] = references
        self.now = now
        self._ncol[...] = ncol
        self._ncol_synced = self.increments
        self._still = None  # the same times come again, with the counters running on

    @classmethod
    def load(cls, path):
        """Read a state written by :meth:`save`; refuses one with overlapping disks."""
        return cls.from_state_arrays(load_npz(path), path)

    @classmethod
    def from_state_arrays(cls, d, path):
        """The simulation whose :meth:`state_arrays` are ``d``, checked as :meth:`load` checks
        a file (``path`` names the source in the messages)."""
        version = int(d.get("format_version", -1))
        if version not in (1, FORMAT_VERSION):
            raise StateError(f"{path}: not a granflow state file (or an unknown version)")
        self = cls.__new__(cls)
        self.material = Material(
            **dict(zip(MATERIAL_FIELDS, map(float, d["material"]), strict=True))
        )
        # settings added since the file was written (gravity, fixed disks, an open top) are
        # off: zero
        self.prm = _widened(d["prm"], eg.P_SIZE, "prm", path, least=eg.P_SIZE_V2)
        self.iprm = _widened(d["iprm"], eg.IP_SIZE, "iprm", path, least=eg.IP_SIZE_V2)
        self.lx = float(d["lx"])
        self.periodic_y = bool(d["periodic_y"])
        self.fixed = np.asarray(d.get("fixed", np.zeros((0, 2))), dtype=np.float64)
        if self.fixed.ndim != 2 or self.fixed.shape[1] != 2 or not np.isfinite(self.fixed).all():
            raise StateError(f"{path}: fixed has shape {self.fixed.shape}, (M, 2) finite expected")
        try:
            fields = _records_v1(d) if version == 1 else tuple(d[k] for k in STATE_FIELDS)
            ncol = d["ncol"].astype(np.int64)
        except KeyError as err:
            raise StateError(f"{path}: not a complete granflow state (no {err})") from None
        _check_indexed(path, self.prm, self.iprm, *fields, d["strip_vir"], d["angle_hist"],
                       d["ids"], ncol, len(self.fixed))  # fmt: skip
        self.state = packed((*fields, *new_queue(fields[0].shape[0])))
        self._file_fixed()
        vg, tg = float(self.prm[eg.P_VGRID]), float(self.prm[eg.P_TGRID])
        if vg != 0.0 and not (math.isfinite(vg) and self._grid_may_move()):
            raise StateError(f"{path}: the cell grid moves (grid speed {vg!r}) in a cell "
                             "whose grid must stay at rest")  # fmt: skip
        if not math.isfinite(tg):
            raise StateError(f"{path}: the cell grid's reference time is {tg!r}, must be finite")
        gs = float(self.prm[eg.P_SHEAR])
        if gs != 0.0 and not self.periodic_y and not (
            math.isfinite(gs) and gs > 0.0 and self._grid_may_move() and vg == 0.0
            and self.iprm[eg.IP_NX] >= 3
        ):  # fmt: skip
            raise StateError(f"{path}: the cell rows slide (grid shear {gs!r}) in a cell "
                             "whose rows must stay at rest")  # fmt: skip
        if gs != 0.0 and not np.isfinite(self.prm[LE_STATE]).all():
            raise StateError(f"{path}: the sliding rows' references {self.prm[LE_STATE]} must "
                             "be finite")  # fmt: skip
        self.counts = _widened(d["counts"], eg.C_SIZE, "counts", path)
        self._n = fields[0].shape[0]
        self._count_increments()
        self.acc = _widened(d["acc"], eg.A_SIZE, "acc", path)
        self.strip_vir = d["strip_vir"].copy()
        self.angle_hist = d["angle_hist"].copy()
        self.ids = d["ids"].copy()
        self._ncol = ncol
        self._ncol_synced = self.increments
        if not np.array_equal(self.column("ncol32").astype(np.int64) % WRAP, ncol % WRAP):
            raise StateError(f"{path}: the collision counts disagree with the disk records")
        self.now = float(d["now"])
        self.wall_seconds = 0.0
        try:
            self._check_no_overlap()
        except StateError as err:
            raise StateError(f"{path}: {err}") from None
        if not invariants.cells_consistent(self):
            # a valid state whose cell lists were not saved with it (edited by hand):
            # file every disk afresh
            self.rebuild()
        else:
            queue_rebuild(self.state[eg.S_QUEUE :], self.state[eg.S_KIN], self.now, 0.0)
        return self


def _check_indexed(path, prm, iprm, kin, link, head, strip_vir, angle_hist, ids, ncol, n_fixed):
    """Refuse a state file whose arrays the compiled loop would index out of their bounds
    (a file of another version, cut short or edited by hand): shapes and every stored index,
    each named, before any compiled code sees them."""

    def bad(what):
        raise StateError(f"{path}: {what}")

    if prm.shape != (eg.P_SIZE,) or iprm.shape != (eg.IP_SIZE,):
        bad(f"prm / iprm have shapes {prm.shape} / {iprm.shape}, "
            f"({eg.P_SIZE},) / ({eg.IP_SIZE},) expected")  # fmt: skip
    n = kin.shape[0]
    nx, ny = int(iprm[eg.IP_NX]), int(iprm[eg.IP_NY])
    expected = {
        "kin": (kin, (n, eg.K_SIZE)), "link": (link, (n, eg.L_SIZE)),
        "head": (head, (nx * ny,)), "ids": (ids, (n,)), "ncol": (ncol, (n,)),
    }  # fmt: skip
    for name, (a, shape) in expected.items():
        if a.shape != shape:
            bad(f"{name} has shape {a.shape}, {shape} expected")
    # one row a strip, one bin an angle class (at least one of each is kept)
    if strip_vir.ndim != 2 or strip_vir.shape[1] != 4 or strip_vir.shape[0] < iprm[eg.IP_NSTRIP]:
        bad(f"strip_vir has shape {strip_vir.shape}, ({int(iprm[eg.IP_NSTRIP])}, 4) expected")
    if angle_hist.ndim != 1 or angle_hist.shape[0] < iprm[eg.IP_NANGLE]:
        bad(f"angle_hist has shape {angle_hist.shape}, ({int(iprm[eg.IP_NANGLE])},) expected")
    ranges = {
        "nxt": (link[:, eg.L_NXT], -1, n), "prv": (link[:, eg.L_PRV], -1, n),
        "cellx": (link[:, eg.L_CX], 0, nx), "celly": (link[:, eg.L_CY], 0, ny),
        "partner": (link[:, eg.L_PARTNER], eg.FIXED_BASE + 1 - n_fixed, n),
        "head": (head, -1, n),
    }  # fmt: skip
    for name, (a, lo, hi) in ranges.items():
        if a.size and (a.min() < lo or a.max() >= hi):
            bad(f"{name} holds indices outside [{lo}, {hi})")


def _widened(saved, size, name, path, least=0):
    """A saved counter (or settings) array at this version's ``size`` (entries added since the
    file was written start at zero); a longer one, or one shorter than ``least``, is refused
    before the compiled loop could index it."""
    if saved.ndim != 1 or not least <= saved.shape[0] <= size:
        raise StateError(f"{path}: {name} has {saved.shape} entries, "
                         f"{least} to {size} expected")  # fmt: skip
    out = np.zeros(size, dtype=saved.dtype)
    out[: saved.shape[0]] = saved
    return out


def _gravity(gravity):
    """``(gx, gy)`` as two finite floats, or a one-line error naming the setting."""
    try:
        gx, gy = (float(g) for g in gravity)
    except (TypeError, ValueError):
        raise ConfigError(f"gravity = {gravity!r} must be a pair of numbers (gx, gy)") from None
    if not (math.isfinite(gx) and math.isfinite(gy)):
        raise ConfigError(f"gravity = {gravity!r} must be finite")
    return gx, gy


def _floor_disks(floor_disks, lx, ly, periodic_y, y_lo):
    """The fixed disks' centres (M, 2): from x positions (centres on the floor line) or from
    centres; each in the cell, x in [0, Lx) (and y in [0, Ly) if periodic in y)."""
    if floor_disks is None:
        return np.zeros((0, 2))
    a = np.asarray(floor_disks, dtype=np.float64)
    if a.ndim == 1:
        if periodic_y:
            raise ConfigError("floor_disks as x positions needs a floor: give centres (x, y)")
        a = np.column_stack((a, np.full(a.shape, float(y_lo))))
    if a.ndim != 2 or a.shape[1] != 2:
        raise ConfigError(f"floor_disks has shape {a.shape}: x positions (M,) or centres (M, 2)")
    if not np.isfinite(a).all():
        raise ConfigError("floor_disks must be finite")
    if a.size and not (a[:, 0].min() >= 0.0 and a[:, 0].max() < lx):
        raise ConfigError(f"floor_disks: every x must be in [0, {lx:g}) (the period)")
    if periodic_y and a.size and not (a[:, 1].min() >= 0.0 and a[:, 1].max() < ly):
        raise ConfigError(f"floor_disks: every y must be in [0, {ly:g}) (the period)")
    return np.ascontiguousarray(a)


def _records_v1(d):
    """The state arrays of a version-1 file (one array a field) as records."""
    n = d["x"].shape[0]
    kin = np.empty((n, eg.K_SIZE))
    link = np.empty((n, eg.L_SIZE), dtype=np.int32)
    for name, (record, col) in COLUMNS.items():
        if name != "ncol32":
            {eg.S_KIN: kin, eg.S_LINK: link}[record][:, col] = d[name]
    link[:, eg.L_NCOL] = d["ncol"].astype(np.int32)  # the same wrap as p_ncol
    link[:, eg.L_PNCOL] = d["p_ncol"].astype(np.int32)
    return kin, link, d["head"]


def whole_collisions(x: float) -> int:
    """``ceil(x)``, but an ``x`` within round-off of a whole number is that number."""
    k = round(x)
    return int(k) if abs(x - k) <= 1e-9 * max(1.0, abs(x)) else math.ceil(x)


def next_multiple(cpp: float, every: float, n: int) -> float:
    """The first multiple of ``every`` collisions per particle beyond ``cpp``, where a multiple
    within half a disk-collision (0.5 / n) of ``cpp`` counts as reached: schedules of samples,
    control steps and checkpoints advance by at least one collision and never stall on
    round-off."""
    return (math.floor((cpp + 0.5 / n) / every) + 1) * every
