"""The figure registry: one small spec per figure of Campbell & Brennen (1985).

Each :class:`FigureSpec` names the studies it needs (:mod:`granflow.reproduce.studies`), the
paper's caption and finding, and a ``draw(ctx)`` that returns the matplotlib figure and the
figure's data as a Dataset (written beside the PNG and PDF as netCDF). The drawing itself is
:mod:`granflow.plot`'s; what is here is the choice of runs, theory curves and labels.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr

from granflow.errors import GranflowError
from granflow.flows.couette_cell import PAPER_STRESS_FACTOR
from granflow.reproduce.analysis import seed_mean

__all__ = ["FIGURES", "Context", "FigureSpec", "nu_3d_axis"]

NOT_AT_HAND = "experimental points of the paper (Bagnold 1954, Savage & Sayed) not at hand"
JS_NOTE = r"Jenkins & Savage (1983), spheres, at $\nu_{3D}$ of eq. (8) (equal mean spacing)"
KT_NOTE = "kinetic theory of smooth inelastic disks (Garzó & Dufty 1999, d = 2)"


class Context:
    """What the figures and claims read: the merged Dataset of each study (``data``), their
    seed averages (:meth:`study`), where the runs are (:meth:`run_dir`) and the mode."""

    def __init__(self, outdir: Path, data: dict[str, xr.Dataset], quick: bool = False):
        self.outdir = Path(outdir)
        self.data = data
        self.quick = quick
        self._means: dict[str, xr.Dataset] = {}

    def raw(self, name: str) -> xr.Dataset:
        if name not in self.data:
            raise GranflowError(f"study {name} was not run")
        return self.data[name]

    def study(self, name: str) -> xr.Dataset:
        """The study's points, averaged over seeds (with ``<name>_err``)."""
        if name not in self._means:
            self._means[name] = seed_mean(self.raw(name))
        return self._means[name]

    def run_dir(self, name: str, point: int = 0, seed: int = 0) -> Path:
        """The directory of one run of a study (its ``point``-th point, ``seed``-th seed)."""
        ds = self.raw(name)
        dirs = ds["point_dir"]
        sel = {}
        if "point" in dirs.dims:
            sel["point"] = point
        if "seed" in dirs.dims:
            sel["seed"] = seed
        return self.outdir / "runs" / name / str(dirs.isel(sel).values)


@dataclass(frozen=True)
class FigureSpec:
    """One figure: its number, file name, the paper's caption and finding, the studies behind
    it, and ``draw(ctx) -> (matplotlib figure, Dataset)``."""

    number: int
    slug: str
    title: str
    caption: str
    finding: str
    studies: tuple[str, ...]
    draw: Callable[[Context], tuple[Any, xr.Dataset]]

    @property
    def stem(self) -> str:
        return f"fig{self.number:02d}_{self.slug}"


# --------------------------------------------------------------------------------------------
# helpers


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def cases(ds: xr.Dataset, **labels: Sequence[Any]) -> xr.Dataset:
    """``ds`` (a seed-averaged study) with its point coordinates replaced by ``labels`` (one
    value per point each), which is what granflow.plot puts in its legends."""
    drop = [c for c in ds.coords if ds[c].dims == ("point",)]
    out = ds.drop_vars(drop)
    return out.assign_coords({k: ("point", list(v)) for k, v in labels.items()})


def _nc_safe(ds: xr.Dataset) -> xr.Dataset:
    """Names netCDF accepts ('/' separates groups there)."""
    names = {n: n.replace("/", "_over_") for n in ds.variables if "/" in str(n)}
    return ds.rename(names) if names else ds


def _keep(ds: xr.Dataset, names: Sequence[str]) -> xr.Dataset:
    """The variables ``names`` and their errors, where present."""
    want = [n for n in names if n in ds] + [f"{n}_err" for n in names if f"{n}_err" in ds]
    return ds[want]


def _nearest(values: np.ndarray, targets: Sequence[float]) -> list[int]:
    """Distinct indices of the entries nearest each target, in target order."""
    out: list[int] = []
    for t in targets:
        order = np.argsort(np.abs(np.asarray(values, dtype=float) - t))
        for i in order:
            if int(i) not in out and np.isfinite(values[i]):
                out.append(int(i))
                break
    return out


def _select(ds: xr.Dataset, indices: Sequence[int]) -> xr.Dataset:
    return ds.isel(point=list(indices))


def _rh(ds: xr.Dataset) -> list[float]:
    return [round(1.0 / float(h), 4) for h in np.atleast_1d(ds["H"].values)]


def nu_3d_axis(ax):
    """A top axis in nu_3D (eq. 8, the reading of :func:`granflow.theory.nu_3d`)."""
    from granflow.theory import nu_3d

    coef = float(nu_3d(1.0))

    def forward(nu):
        return coef * np.clip(nu, 0.0, None) ** 1.5

    def inverse(n3):
        return (np.clip(n3, 0.0, None) / coef) ** (2.0 / 3.0)

    top = ax.secondary_xaxis("top", functions=(forward, inverse))
    top.set_xlabel(r"$\nu_{3D}$ (eq. 8)")
    return top


def legend_below(fig, ax, ncol=3, artists=False):
    """Move ``ax``'s legend under the figure (profiles: the curves fill the panels); with
    ``artists``, its entries drawn afresh from the axes' artists (error bars keep their
    markers)."""
    leg = ax.get_legend()
    if leg is None:
        return
    handles, labels = leg.legend_handles, [t.get_text() for t in leg.get_texts()]
    if artists:
        handles, labels = ax.get_legend_handles_labels()
    leg.remove()
    fig.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, 0.02), ncol=ncol,
               fontsize="small", frameon=False)  # fmt: skip


def _errorbars(ax, ds: xr.Dataset, x: str, y: str, mark: bool = True, **style):
    """``y`` against ``x`` with their errors, a cross over each point that did not converge
    (``mark``)."""
    xs = np.asarray(ds[x].values, dtype=float)
    ys = np.asarray(ds[y].values, dtype=float)
    xe = ds.get(f"{x}_err")
    ye = ds.get(f"{y}_err")
    order = np.argsort(xs)
    ax.errorbar(xs[order], ys[order],
                xerr=None if xe is None else np.nan_to_num(np.asarray(xe)[order]),
                yerr=None if ye is None else np.nan_to_num(np.asarray(ye)[order]),
                capsize=2, markersize=4, **style)  # fmt: skip
    if mark and "converged" in ds:
        from granflow.plot import mark_unconverged

        mark_unconverged(ax, xs, ys, np.asarray(ds["converged"].values, dtype=float))


def _theory_grid(lo=0.05, hi=0.8, n=120) -> np.ndarray:
    return np.linspace(lo, hi, n)


STRAIN_VARS = ("settling_strain", "averaging_strain", "converged_at", "converged_at_strain",
               "converged")  # fmt: skip


def _with_strain(data: xr.Dataset, ds: xr.Dataset) -> xr.Dataset:
    """``data`` with each point's strains (settling, averaging, when judged converged) and its
    convergence flag from ``ds``, the study they come from."""
    return data.merge(ds[[n for n in STRAIN_VARS if n in ds]], compat="override")


# --------------------------------------------------------------------------------------------
# figures 1 and 13: drawings


def _fig01(ctx: Context):
    from granflow.config import load_config
    from granflow.plot import cell_schematic
    from granflow.reproduce.studies import study_sweep

    sweep = study_sweep("fig04", ctx.quick)
    base = sweep["base"]
    cfg = load_config(base)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.0, 6.5))
    cell_schematic(cfg, ax=ax)
    data = xr.Dataset(attrs={f"config.{k}": v for k, v in cfg.flat().items()})
    data.attrs["start_height"] = cfg.cell.start_height
    return fig, data


def _fig13(ctx: Context):
    from granflow.plot import collision_angle_definition

    plt = _plt()
    fig, ax = plt.subplots(figsize=(9.0, 4.2))
    collision_angle_definition(ax=ax, paper_convention=True)
    return fig, xr.Dataset(attrs={"convention": "theta measured clockwise, as the paper does"})


# --------------------------------------------------------------------------------------------
# figure 2: snapshots


SNAPSHOT_NU = (0.56, 0.63, 0.76)


def _fig02(ctx: Context):
    from granflow.plotting import snapshot
    from granflow.simulation import Simulation

    ds = ctx.study("nu_ep06")
    picks = _nearest(ds["nu_bulk"].values, SNAPSHOT_NU)
    plt = _plt()
    fig, axes = plt.subplots(len(picks), 1, figsize=(8.0, 3.2 * len(picks)), squeeze=False)
    xs, ys, ws, nus, heights = [], [], [], [], []
    for ax, i, target in zip(axes[:, 0], picks, SNAPSHOT_NU, strict=True):
        sim = Simulation.load(ctx.run_dir("nu_ep06", i, 0) / "state.npz")
        snapshot(sim, ax=ax)
        pos = sim.positions()
        nu = float(ds["nu_bulk"].values[i])
        ax.set_title(rf"({'abc'[len(nus)]}) $\nu$ = {nu:.3f} (paper: {target})")
        xs.append(pos[:, 0])
        ys.append(pos[:, 1])
        ws.append(sim.spins())
        nus.append(nu)
        heights.append(sim.upper_wall)
    n = max(len(x) for x in xs)

    def pad(arrs):
        out = np.full((len(arrs), n), np.nan)
        for k, a in enumerate(arrs):
            out[k, : len(a)] = a
        return out

    data = xr.Dataset(
        {"x": (("panel", "disk"), pad(xs), {"units": "R", "long_name": "disk centre x"}),
         "y": (("panel", "disk"), pad(ys), {"units": "R", "long_name": "disk centre y"}),
         "omega": (("panel", "disk"), pad(ws), {"units": "U/R", "long_name": "spin"}),
         "nu_bulk": ("panel", nus, {"units": "1", "long_name": "bulk solid fraction"}),
         "upper_wall": ("panel", heights, {"units": "R", "long_name": "upper wall y"}),
         "paper_nu": ("panel", list(SNAPSHOT_NU), {"units": "1", "long_name": "paper's nu"})},
    )  # fmt: skip
    return fig, data


# --------------------------------------------------------------------------------------------
# figures 3-5 and 8: profiles

PROFILE_VARS = ("u", "nu", "T", "spin_scaled", "H", "nu_bulk", "T_bulk", "converged_at")


def _profile_data(ds: xr.Dataset, caption_rh: Sequence[float], stress: Sequence[float]):
    data = _keep(ds, PROFILE_VARS)
    data = data.assign(caption_R_over_H=("point", list(caption_rh)),
                       sigma_N_paper=("point", list(stress)))  # fmt: skip
    return _with_strain(data, ds)


def _fig03(ctx: Context):
    from granflow.plot import profiles

    ds = ctx.study("fig03")
    stress = [1e-4, 1e-3, 1e-2]
    rh = [0.025, 0.042, 0.051]
    plot = cases(ds, **{"sigma_N": stress, "R/H": _rh(ds)})
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 4.2))
    profiles(plot, axes=axes, log_T=True, quantities=("u", "nu", "T"))
    legend_below(fig, axes[-1])
    fig.suptitle(r"type A, $\epsilon_w$ = 0.8, $\epsilon_p$ = 0.6 ($\sigma_N$ in the paper's "
                 "unit; R/H reached)", fontsize="medium")  # fmt: skip
    return fig, _profile_data(ds, rh, stress)


def _fig04(ctx: Context):
    from granflow.plot import profiles

    ds = ctx.study("fig04")
    stress = [1e-4, 1e-3, 7e-3]
    rh = [0.025, 0.034, 0.048]
    plot = cases(ds, **{"sigma_N": stress, "R/H": _rh(ds)})
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 4.2))
    profiles(plot, axes=axes, scale_T_by_RH2=True, quantities=("u", "nu", "T"))
    legend_below(fig, axes[-1])
    fig.suptitle(r"type B, $\epsilon_w$ = 0.8, $\epsilon_p$ = 0.6; T scaled by $(R/H)^2$",
                 fontsize="medium")  # fmt: skip
    return fig, _profile_data(ds, rh, stress)


#: Eq. (3): sigma_N = 0.567 (R/H)^2 in the paper's unit.
EQ3_COEFFICIENT = 0.567


def eq3_rh(ds: xr.Dataset) -> list[float]:
    """The R/H each point of the eq. (3) study was set for, from its sigma_N."""
    stress = np.atleast_1d(np.asarray(ds["normal_stress_paper"].values, dtype=float))
    return [round(float(np.sqrt(s / EQ3_COEFFICIENT)), 4) for s in stress]


def _fig05(ctx: Context):
    from granflow.plot import profiles

    ds = ctx.study("fig05")
    rh = eq3_rh(ds)
    stress = [EQ3_COEFFICIENT * r**2 for r in rh]
    plot = cases(ds, **{"R/H": _rh(ds)})
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(11.0, 4.2))
    profiles(plot, axes=axes, scale_T_by_RH2=True, quantities=("u", "nu", "T"))
    legend_below(fig, axes[-1])
    fig.suptitle(r"type B, $\sigma_N$ = 0.567 $(R/H)^2$ (eq. 3, paper's unit); "
                 r"T scaled by $(R/H)^2$", fontsize="medium")  # fmt: skip
    return fig, _profile_data(ds, rh, stress)


def _fig08(ctx: Context):
    from granflow.plot import profiles

    ds = ctx.study("fig04")
    plot = cases(ds, **{"sigma_N": [1e-4, 1e-3, 7e-3]})
    plt = _plt()
    fig, ax = plt.subplots(figsize=(4.8, 4.6))
    profiles(plot, axes=[ax], quantities=("spin",))
    ax.axvline(0.5, color="k", linestyle=":", linewidth=1.0, label=r"$-\omega H/U = 1/2$")
    ax.set_xlim(0.0, 1.0)
    ax.legend(fontsize="small")
    ax.set_title(r"scaled spin, type B, $\epsilon_w$ = 0.8, $\epsilon_p$ = 0.6")
    data = _keep(ds, ("spin_scaled", "spin_scaled_bulk", "H", "nu_bulk"))
    return fig, data


# --------------------------------------------------------------------------------------------
# figures 6, 7, 10-12: scalars against nu


def _both_ep(ctx: Context) -> xr.Dataset:
    """The two nu sweeps side by side along ``material.restitution``."""
    a = cases(ctx.study("nu_ep06"))
    b = cases(ctx.study("nu_ep08"))
    keep = [n for n in a.data_vars if n in b.data_vars and a[n].dims == b[n].dims]
    both = xr.concat([a[keep], b[keep]], dim="material.restitution", coords="minimal",
                     compat="override", join="override")  # fmt: skip
    return both.assign_coords({"material.restitution": [0.6, 0.8]})


def _scalar_data(both: xr.Dataset, names: Sequence[str]) -> xr.Dataset:
    data = _with_strain(_keep(both, ["nu_bulk", *names]), both)
    return data.rename({"material.restitution": "e_p"})


def _fig06(ctx: Context):
    from granflow.plot import scalars_vs
    from granflow.theory import jenkins_savage_s_prime, kinetic_theory_2d_simple_shear

    both = _both_ep(ctx)
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.2))
    nu = _theory_grid()
    theory = {}
    for ax, name in zip(axes, ("S", "S_prime"), strict=True):
        scalars_vs(both, "nu_bulk", name, ax=ax, by="material.restitution")
    for k, e in enumerate((0.6, 0.8)):
        js = float(jenkins_savage_s_prime(e))
        kt = kinetic_theory_2d_simple_shear(nu, e).s_prime
        axes[1].axhline(js, color=f"C{k}", linestyle="--", linewidth=0.9,
                        label=f"Jenkins & Savage, e = {e}")  # fmt: skip
        axes[1].plot(nu, kt, color=f"C{k}", linestyle=":", linewidth=1.0,
                     label=f"kinetic theory (smooth disks), e = {e}")  # fmt: skip
        theory[f"S_prime_js_{k}"] = js
        theory[f"S_prime_kt_{e}"] = ("nu_theory", kt)
    axes[0].set_title("S (eq. 4)")
    axes[1].set_title("S' (eq. 5)")
    axes[1].legend(fontsize="x-small")
    fig.suptitle(r"type B, $\epsilon_w$ = 0.8", fontsize="medium")
    data = _scalar_data(both, ("S", "S_prime"))
    data = data.assign_coords(nu_theory=nu)
    data["S_prime_kinetic_theory"] = (("e_p", "nu_theory"),
                                      np.stack([theory["S_prime_kt_0.6"][1],
                                                theory["S_prime_kt_0.8"][1]]))  # fmt: skip
    data["S_prime_jenkins_savage"] = ("e_p", [theory["S_prime_js_0"], theory["S_prime_js_1"]])
    return fig, data


def _fig07(ctx: Context):
    ds = ctx.study("nu_ep08")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.6, 4.4))
    for k, (name, label) in enumerate((
        ("uu_scaled", r"$\langle u'^2\rangle/(UR/H)^2$"),
        ("vv_scaled", r"$\langle v'^2\rangle/(UR/H)^2$"),
        ("ww_scaled", r"$\beta R^2\langle\omega'^2\rangle/(U/H)^2$"),
    )):  # fmt: skip
        _errorbars(ax, ds, "nu_bulk", name, fmt="os^"[k], color=f"C{k}", label=label)
    ax.set_yscale("log")
    ax.set_xlabel(r"$\nu$")
    ax.set_ylabel("scaled temperature component")
    ax.set_title(r"temperature partition, type B, $\epsilon_w = \epsilon_p$ = 0.8")
    ax.legend(fontsize="small")
    data = _keep(ds, ("nu_bulk", "uu_scaled", "vv_scaled", "ww_scaled", "converged_at"))
    return fig, _with_strain(data, ds)


def _stress_figure(ctx: Context, name: str, js_func, label: str):
    from granflow.plot import scalars_vs
    from granflow.theory import kinetic_theory_2d_simple_shear, nu_3d

    ds = ctx.study("nu_ep06")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.8))
    scalars_vs(ds, "nu_bulk", name, ax=ax)
    ax.containers[-1].set_label(r"granflow, $\epsilon_p$ = 0.6")
    paper = _keep(ds, ("nu_bulk", name))
    for var in (name, f"{name}_err"):
        if var in paper:
            paper[var] = paper[var] / PAPER_STRESS_FACTOR
    _errorbars(ax, paper, "nu_bulk", name, fmt="o", color="C0", markerfacecolor="none",
               label=r"the same $/ 2\pi$: in the unit of the paper's $\sigma_N$")  # fmt: skip
    nu = _theory_grid()
    js = js_func(nu_3d(nu), 0.6)
    kt = getattr(kinetic_theory_2d_simple_shear(nu, 0.6), name)
    ax.plot(nu, js, "k--", linewidth=1.0, label=JS_NOTE + r", $e$ = 0.6")
    ax.plot(nu, kt, "k:", linewidth=1.2, label=KT_NOTE + r", $e$ = 0.6")
    ax.plot([], [], " ", label=NOT_AT_HAND)
    ax.set_yscale("log")
    ax.set_xlim(0.0, 0.85)
    ax.set_ylim(0.05, None)
    nu_3d_axis(ax)
    ax.legend(fontsize="x-small", loc="upper left")
    legend_below(fig, ax, ncol=2, artists=True)  # the dense points reach the top left
    ax.set_title(f"{label}, type B, " + r"$\epsilon_w$ = 0.8", fontsize="medium", pad=28)
    data = _keep(ds, ("nu_bulk", name, "kinetic_fraction_xy", "kinetic_fraction_yy",
                      "converged_at"))  # fmt: skip
    data = _with_strain(data, ds)
    data = data.assign_coords(nu_theory=nu)
    data[f"{name}_jenkins_savage"] = ("nu_theory", js, {"long_name": JS_NOTE})
    data[f"{name}_kinetic_theory"] = ("nu_theory", kt, {"long_name": KT_NOTE})
    data["nu_3d_theory"] = ("nu_theory", nu_3d(nu))
    data[f"{name}_paper_unit"] = paper[name]
    data[f"{name}_paper_unit"].attrs = {"long_name": f"{name} / (2 pi), in the unit of the "
                                        "paper's sigma_N", "units": "1"}  # fmt: skip
    return fig, data


def _fig10(ctx: Context):
    from granflow.theory import jenkins_savage_fxy

    return _stress_figure(ctx, "f_xy", jenkins_savage_fxy, r"shear-stress function $f_{xy}$")


def _fig11(ctx: Context):
    from granflow.theory import jenkins_savage_fyy

    return _stress_figure(ctx, "f_yy", jenkins_savage_fyy, r"normal-stress function $f_{yy}$")


def _fig12(ctx: Context):
    from granflow.plot import scalars_vs
    from granflow.theory import jenkins_savage_friction, kinetic_theory_2d_simple_shear

    both = _both_ep(ctx)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.8))
    scalars_vs(both, "nu_bulk", "friction", ax=ax, by="material.restitution")
    nu = _theory_grid()
    kts = []
    for k, e in enumerate((0.6, 0.8)):
        ax.axhline(float(jenkins_savage_friction(e)), color=f"C{k}", linestyle="--",
                   linewidth=0.9, label=f"Jenkins & Savage, e = {e}")  # fmt: skip
        kt = kinetic_theory_2d_simple_shear(nu, e).friction
        kts.append(kt)
        ax.plot(nu, kt, color=f"C{k}", linestyle=":", linewidth=1.0,
                label=f"kinetic theory (smooth disks), e = {e}")  # fmt: skip
    ax.plot([], [], " ", label="Savage & Sayed (1981) measurements: not at hand")
    ax.set_xlim(0.0, 0.85)
    ax.set_ylim(0.0, 1.2)
    nu_3d_axis(ax)
    ax.legend(fontsize="x-small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ax.set_title(r"friction coefficient $\sigma_{xy}/\sigma_{yy}$, type B, $\epsilon_w$ = 0.8",
                 fontsize="medium", pad=28)  # fmt: skip
    data = _scalar_data(both, ("friction",))
    data = data.assign_coords(nu_theory=nu)
    data["friction_kinetic_theory"] = (("e_p", "nu_theory"), np.stack(kts))
    data["friction_jenkins_savage"] = ("e_p", [float(jenkins_savage_friction(e))
                                               for e in (0.6, 0.8)])  # fmt: skip
    return fig, data


# --------------------------------------------------------------------------------------------
# figure 9: velocity distributions


def velocity_cases(ctx: Context) -> xr.Dataset:
    """The runs of figure 9 (``fig09_velocity.toml``): for each e_p the type-B points of
    smallest and largest S', and the type-A case, labelled by wall and e_p."""
    ds = ctx.study("fig09")
    walls = [str(w) for w in ds["wall"].values]
    eps = [float(e) for e in ds["restitution"].values]
    sp = np.asarray(ds["S_prime"].values, dtype=float)
    picks = []
    for e in sorted(set(eps)):
        idx = [i for i in range(len(walls)) if walls[i] == "B" and eps[i] == e]
        if idx:
            picks += sorted({min(idx, key=lambda i: sp[i]), max(idx, key=lambda i: sp[i])})
    picks += [i for i, w in enumerate(walls) if w == "A"]
    sub = _select(ds, picks)
    labels = [f"{walls[i]}, e_p = {eps[i]:g}" for i in picks]
    keep = ["f_X", "nu_bulk", "S_prime", "S"]
    return cases(_keep(sub, keep), wall=labels)


def _fig09(ctx: Context):
    from granflow.plot import velocity_distribution

    ds = velocity_cases(ctx)
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.6))
    velocity_distribution(ds, ax=ax)
    ax.set_title("translational-velocity distributions (eq. 6) and the 2-D "
                 "Maxwellian", fontsize="medium")  # fmt: skip
    return fig, ds


# --------------------------------------------------------------------------------------------
# figures 14-17: collision angles and pair correlations

ANGLE_NU = (0.1, 0.3, 0.5, 0.63, 0.72, 0.76)


def _fig14(ctx: Context):
    from granflow.plot import collision_angles

    ds = ctx.study("fig14")
    plot = cases(ds, **{"N": [int(n) for n in ds["particles"].values]})
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    collision_angles(plot, ax=ax, paper_convention=True)
    ax.set_title(r"low density, $\epsilon_w$ = 1, $\epsilon_p$ = 0.6 ($\theta$ clockwise, "
                 "as the paper)", fontsize="medium")  # fmt: skip
    data = _keep(ds, ("P", "g", "nu_bulk", "S", "S_prime"))
    return fig, data


def _dense_series(ctx: Context) -> xr.Dataset:
    ds = ctx.study("nu_ep06")
    return _select(ds, _nearest(ds["nu_bulk"].values, ANGLE_NU))


def _fig15(ctx: Context):
    from granflow.plot import collision_angles

    ds = _dense_series(ctx)
    plot = cases(ds, N=[int(n) for n in ds["particles"].values])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.6))
    collision_angles(plot, ax=ax, paper_convention=True, which=("P",), theory=False)
    ax.set_title(r"collision angles against $\nu$, type B, $\epsilon_w$ = 0.8, "
                 r"$\epsilon_p$ = 0.6", fontsize="medium")  # fmt: skip
    data = _keep(ds, ("P", "nu_bulk"))
    return fig, _with_strain(data, ds)


def _pairs(ctx: Context, which: int):
    from granflow.plot import pair_correlations

    ds = _dense_series(ctx)
    plot = cases(ds, N=[int(n) for n in ds["particles"].values])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.0, 4.6))
    spare, other = plt.subplots()
    axes = [ax, other] if which == 0 else [other, ax]
    pair_correlations(plot, axes=axes)
    plt.close(spare)
    if which == 0:
        # beyond H/2 - 2R from the mid-plane the window reaches past the walls, where the
        # normalisation divides by little area: keep to the range all points measure
        reach = 0.5 * float(np.min(ds["H"].values)) - 2.5
        sep = np.asarray(ds["separation"].values, dtype=float)
        inside = np.asarray(ds["P_y"].values, dtype=float)[..., sep <= reach]
        ax.set_xlim(0.0, reach)
        ax.set_ylim(0.0, 1.1 * float(np.nanmax(inside)))
    leg = ax.get_legend()
    if leg is not None:
        leg.remove()
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0)
    ax.set_title(("normal pair correlation", r"parallel pair correlation, $|y - y_0| < 2R$")[which]
                 + r", type B, $\epsilon_p$ = 0.6", fontsize="medium")  # fmt: skip
    data = _keep(ds, ("P_y", "P_x", "pair_n", "nu_bulk"))
    return fig, _with_strain(data, ds)


def _fig16(ctx: Context):
    return _pairs(ctx, 0)


def _fig17(ctx: Context):
    return _pairs(ctx, 1)


# --------------------------------------------------------------------------------------------
# the registry


FIGURES: dict[int, FigureSpec] = {
    f.number: f
    for f in (
        FigureSpec(1, "cell_schematic", "Schematic of the Couette cell",
                   "Schematic of the Couette-flow simulation.",
                   "Disks between a stationary lower wall and an upper wall moving at U, "
                   "periodic boundaries L apart, strips parallel to the walls for averaging.",
                   (), _fig01),
        FigureSpec(2, "snapshots", "Snapshots",
                   "Typical snapshots of the Couette-flow simulation: (a) nu = 0.56; (b) 0.63; "
                   "(c) 0.76.",
                   "At nu = 0.76 the disks are arranged in layers parallel to the walls.",
                   ("nu_ep06",), _fig02),
        FigureSpec(3, "profiles_typeA", "Type-A profiles",
                   "Typical velocity, solid-fraction and temperature profiles for the type-A "
                   "Couette-flow simulation, e_w = 0.8, e_p = 0.6. sigma_N = 0.0001 and R/H = "
                   "0.025, sigma_N = 0.001 and R/H = 0.042 and sigma_N = 0.01 and R/H = 0.051.",
                   "Slip of about 20-25 % of U at either wall, large shear next to the walls; "
                   "a central region of constant density with less dense, hot layers at the "
                   "walls.",
                   ("fig03",), _fig03),
        FigureSpec(4, "profiles_typeB", "Type-B profiles",
                   "Typical velocity, solid fraction and temperature profiles for the type-B "
                   "Couette-flow simulations, e_w = 0.8, e_p = 0.6. sigma_N = 0.0001 and R/H = "
                   "0.025, sigma_N = 0.001 and R/H = 0.034, sigma_N = 0.007 and R/H = 0.048. "
                   "The temperature has been scaled by dividing by (R/H)^2.",
                   "No slip, a linear velocity profile, nearly uniform solid fraction and "
                   "temperature; no low-density layers at the walls; T (H/R)^2 decreases as "
                   "sigma_N and nu increase.",
                   ("fig04",), _fig04),
        FigureSpec(5, "profiles_eq3", "R/H series under eq. (3)",
                   "Comparison of type-B simulation results for different values of R/H, "
                   "e_w = 0.8, e_p = 0.6, all with the normal stress varied as sigma_N = "
                   "0.567 (R/H)^2. The temperature has been scaled by dividing by (R/H)^2.",
                   "The density is independent of R/H under eq. (3), and T/(U R/H)^2 is the "
                   "same for all: at constant density T is proportional to (U/H)^2.",
                   ("fig05",), _fig05),
        FigureSpec(6, "S_vs_nu", "S and S' against nu",
                   "Parameters S and S' as functions of nu for type-B Couette-flow "
                   "simulations, e_w = 0.8.",
                   "S and S' are increasing functions of nu (Jenkins & Savage predict S' "
                   "independent of nu).",
                   ("nu_ep06", "nu_ep08"), _fig06),
        FigureSpec(7, "temperature_partition", "Temperature partition",
                   "Scaled partition of temperature into its three components <u'^2>/(UR/H)^2, "
                   "<v'^2>/(UR/H)^2 and beta R^2 <w'^2>/(U/H)^2 as functions of nu for type-B "
                   "Couette-flow simulations, e_w = e_p = 0.8.",
                   "All three scaled components decrease with nu; <u'^2> is the largest and "
                   "beta R^2 <w'^2> the smallest in almost all cases.",
                   ("nu_ep08",), _fig07),
        FigureSpec(8, "spin_profiles", "Scaled spin across the depth",
                   "Distribution of scaled angular velocity -w H/U for type-B Couette-flow "
                   "simulations, e_w = 0.8, e_p = 0.6.",
                   "<w> is scattered about a mean of roughly -U/(2H).",
                   ("fig04",), _fig08),
        FigureSpec(9, "velocity_distributions", "Velocity distributions",
                   "Translational-velocity distributions for type-B Couette-flow simulations.",
                   "For small S' the distributions of X are indistinguishable from the 2-D "
                   "Maxwellian; as S' grows they deviate, the deviation depending on S' only "
                   "(not on nu or e_p) in type-B flow; type-A flows deviate much more.",
                   ("fig09",), _fig09),
        FigureSpec(10, "f_xy", "Shear-stress function",
                   "The shear-stress function f_xy(nu) for the type-B simulation, e_w = 0.8, "
                   "compared with measured and predicted values.",
                   "The simulation agrees with Jenkins & Savage only at large nu; at low nu "
                   "the theory, which has collisional transport only, falls well below: the "
                   "kinetic (streaming) stress explains the gap.",
                   ("nu_ep06",), _fig10),
        FigureSpec(11, "f_yy", "Normal-stress function",
                   "The normal-stress function f_yy(nu) for the type-B simulation, e_w = 0.8, "
                   "compared with measured and predicted values.",
                   "As for f_xy: agreement with Jenkins & Savage only at large nu.",
                   ("nu_ep06",), _fig11),
        FigureSpec(12, "friction", "Friction coefficient",
                   "The friction coefficient sigma_xy/sigma_yy as a function of nu for the "
                   "type-B simulations, e_w = 0.8, with the measurements of Savage & Sayed "
                   "(1981) and the predictions of Jenkins & Savage (1983).",
                   "The friction coefficient decreases with nu (Jenkins & Savage predict it "
                   "independent of nu).",
                   ("nu_ep06", "nu_ep08"), _fig12),
        FigureSpec(13, "collision_angle_definition", "The collision angle",
                   "(a) Definition of the collision angle theta. (b) Collision anisotropy "
                   "induced by bulk shear motion.",
                   "Shear makes collisions with the slower disks ahead and below, and the "
                   "faster ones behind and above, more likely: 0 < theta < pi/2.",
                   (), _fig13),
        FigureSpec(14, "collision_angles_low_density", "P(theta) and g(theta) at low density",
                   "Collision-angle distributions for two low-density simulations, e_w = 1.0. "
                   "The solid lines are those predicted by (9) and (10).",
                   "Except for an angular shift, measured P(theta) and g(theta) agree with "
                   "eq. (10) and (9).",
                   ("fig14",), _fig14),
        FigureSpec(15, "collision_angles_vs_nu", "P(theta) against nu",
                   "Collision-angle distributions for various solid fractions nu from type-B "
                   "Couette-flow simulations, e_w = 0.8, e_p = 0.6.",
                   "Eq. (10)'s form only at low density; a peak at theta = 0 grows with nu; at "
                   "nu = 0.76 only a sharp peak at 0 and a wider one near +-pi/2 are left.",
                   ("nu_ep06",), _fig15),
        FigureSpec(16, "pair_correlation_normal", "Normal pair correlation",
                   "Normal pair-correlation P(|y - y0|), showing the formation of layers with "
                   "increasing solid fraction, from the type-B simulations, e_w = 0.8, "
                   "e_p = 0.6.",
                   "A peak at 2R at low density; more peaks (4R, ...) form as nu grows; at "
                   "nu = 0.76 very sharp peaks: well-developed layers.",
                   ("nu_ep06",), _fig16),
        FigureSpec(17, "pair_correlation_parallel", "Parallel pair correlation",
                   "Parallel pair-correlation P(|x - x0|), showing the development of "
                   "structure within a layer with increasing solid fraction, from the type-B "
                   "simulations, e_w = 0.8, e_p = 0.6.",
                   "Structure within the layers develops as nu grows.",
                   ("nu_ep06",), _fig17),
    )
}  # fmt: skip


def write_figure(spec: FigureSpec, ctx: Context, outdir: Path, dpi: int = 150) -> list[Path]:
    """Draw ``spec`` and write ``<stem>.png``, ``.pdf`` and its data ``<stem>.nc``."""
    from granflow.io import write_netcdf
    from granflow.plot import save_figure

    fig, data = spec.draw(ctx)
    data = _nc_safe(data)
    data.attrs.update({"figure": spec.number, "title": spec.title, "caption": spec.caption,
                       "paper_finding": spec.finding, "quick": int(ctx.quick)})  # fmt: skip
    paths = save_figure(fig, outdir / f"{spec.stem}.png", pdf=True)
    nc = outdir / f"{spec.stem}.nc"
    write_netcdf(data, nc)
    return [*paths, nc]
