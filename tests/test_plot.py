"""Figures from files (granflow.plot, ``granflow plot``): what each function draws, from a
short run's results.nc and from synthetic sweep Datasets with and without error variables."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.container import ErrorbarContainer
from matplotlib.patches import Arc, Circle, Rectangle, Wedge
from typer.testing import CliRunner

from granflow import plot
from granflow.cli import app
from granflow.errors import GranflowError
from granflow.io import write_netcdf
from granflow.plot import MissingDataError

# A tiny Couette cell: 60 disks, 20 + 30 collisions per particle (about a second once the
# kernels are compiled). Too short to converge: the figures only need its files.
TINY = {
    "cell": {"kind": "couette", "particles": 60, "length": 16.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 3, "settle": 20, "average": 30, "strips": 8},
    "output": {"gsd_every": 5.0, "checkpoint_every": 1000, "snapshot": False},
    "measure": {"pair_bins": 40, "angle_bins": 18, "velocity_bins": 20},
}  # fmt: skip
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PDF_SIGNATURE = b"%PDF"


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory, time_limit):
    """A run directory made by a short run (results.nc, trajectory.gsd, config.toml)."""
    from granflow.runner import run_config

    out = tmp_path_factory.mktemp("tiny_run")
    with time_limit(300):
        run_config(TINY, out, log=lambda message: None)
    return out


@pytest.fixture(scope="session")
def results(tiny_run):
    return xr.load_dataset(tiny_run / "results.nc")


def _sweep(results, with_errors=True):
    """A grid sweep over cell.normal_stress (3) and seed (2): copies of one run whose values
    are scaled per point (so each line is distinguishable), with ``_err`` variables or not."""
    stresses = [0.001, 0.003, 0.01]
    seeds = [1, 2]
    bare = _without_errors(results)
    rows = []
    for i, _ in enumerate(stresses):
        cols = []
        for j, _ in enumerate(seeds):
            k = 1.0 + 0.1 * i + 0.01 * j
            p = bare.copy(deep=True)
            for name in ("nu", "T", "nu_bulk", "f_xy", "f_yy", "friction", "S_prime", "H"):
                p[name] = p[name] * k
            if with_errors:
                for name in ("u", "nu", "T", "f_xy", "nu_bulk"):
                    p[f"{name}_err"] = 0.05 * abs(p[name]) + 1e-4
            cols.append(p)
        rows.append(xr.concat(cols, dim=pd.Index(seeds, name="seed"), combine_attrs="override"))
    return xr.concat(rows, dim=pd.Index(stresses, name="cell.normal_stress"),
                     combine_attrs="override")  # fmt: skip


def _without_errors(ds):
    """``ds`` without its ``<name>_err`` variables."""
    return ds.drop_vars([name for name in ds.data_vars if name.endswith("_err")])


@pytest.fixture(scope="session")
def sweep(results):
    return _sweep(results)


def _data_lines(ax):
    """The lines drawn by errorbar (one per measured series), in drawing order."""
    return [c.lines[0] for c in ax.containers if isinstance(c, ErrorbarContainer)]


def _errorbars(ax):
    return [c for c in ax.containers if isinstance(c, ErrorbarContainer)]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# --------------------------------------------------------------------------------------------
# reading


def test_load_from_directory_file_and_dataset(tiny_run, results):
    assert plot.load(tiny_run).identical(results)
    assert plot.load(tiny_run / "results.nc").identical(results)
    assert plot.load(results) is results


def test_load_errors_are_one_line(tmp_path):
    with pytest.raises(GranflowError, match="does not exist"):
        plot.load(tmp_path / "missing.nc")
    with pytest.raises(GranflowError, match=r"neither results\.nc nor sweep\.nc"):
        plot.load(tmp_path)
    bad = tmp_path / "bad.nc"
    bad.write_text("not a netCDF file\n")
    with pytest.raises(GranflowError, match="not a readable netCDF file") as info:
        plot.load(bad)
    assert "\n" not in str(info.value)


def test_points_label_every_swept_setting(sweep):
    pts = plot.points(sweep, ["u"])
    assert len(pts) == 6
    labels = [label for label, _ in pts]
    assert len(set(labels)) == 6
    assert r"$\sigma_N$ = 0.003" in labels[2] and "seed = 1" in labels[2]
    nu = float(sweep["nu_bulk"].isel({"cell.normal_stress": 1, "seed": 0}))
    assert f"= {nu:.3g}" in labels[2]
    for _, sub in pts:
        assert sub["u"].dims == ("y",)


def test_points_of_a_zip_sweep_and_failed_points(results):
    zipped = xr.concat([results, results.copy(deep=True)], dim="point",
                       combine_attrs="override")  # fmt: skip
    zipped = zipped.assign_coords({"material.restitution": ("point", [0.6, 0.8])})
    zipped["u"][1] = np.nan  # the second point failed
    pts = plot.points(zipped, ["u"])
    assert len(pts) == 1
    assert r"$\epsilon_p$ = 0.6" in pts[0][0]


def test_points_say_which_did_not_converge(sweep):
    flags = np.ones(sweep.nu_bulk.shape)
    flags.flat[[1, 4]] = 0.0  # two runs failed their drift tests
    flags.flat[5] = 0.5  # a mean over seeds, one of which failed
    marked = sweep.assign(converged=(sweep.nu_bulk.dims, flags))
    labels = [label for label, _ in plot.points(marked, ["u"])]
    assert [k for k, label in enumerate(labels) if label.endswith(", not converged")] == [1, 4, 5]
    # and so do the legends of the figures drawn from them
    axes = plot.profiles(marked)
    texts = [t.get_text() for t in axes[-1].get_legend().get_texts()]
    assert sum(t.endswith("not converged") for t in texts) == 3


# --------------------------------------------------------------------------------------------
# profiles


def test_profiles_of_a_run(results):
    axes = plot.profiles(results)
    assert [ax.get_title() for ax in axes] == ["velocity", "solid fraction", "temperature",
                                               "spin"]  # fmt: skip
    yh = results["y_over_H"].values
    for ax, values in zip(axes, (results.u, results.nu, results.T, results.spin_scaled),
                          strict=True):  # fmt: skip
        (line,) = _data_lines(ax)
        np.testing.assert_allclose(line.get_xdata(), values.values)
        np.testing.assert_allclose(line.get_ydata(), yh)
    assert axes[0].get_ylabel() == r"$y/H$"
    assert axes[3].get_xlabel() == r"$-\langle\omega\rangle H/U$"
    assert axes[0].get_xlim() == (0.0, 1.0)
    # results.nc holds per-strip errors: horizontal bars of twice the standard error
    spin_err = (
        results["spin_scaled_err"]
        if "spin_scaled_err" in results
        else (
            results["omega_err"] * float(results.H) / float(results.attrs["config.cell.wall_speed"])
        )
    )
    for ax, err in zip(axes, (results.u_err, results.nu_err, results.T_err, spin_err),
                       strict=True):  # fmt: skip
        (bars,) = _errorbars(ax)
        assert bars.has_xerr and not bars.has_yerr
        widths = np.array([s[1][0] - s[0][0] for s in bars.lines[2][0].get_segments()])
        np.testing.assert_allclose(widths, 2.0 * err.values[np.isfinite(err.values)])
    # and none without them
    axes = plot.profiles(_without_errors(results))
    assert not any(c.has_xerr for ax in axes for c in _errorbars(ax))


def test_profiles_scaled_temperature_and_log_axis(results):
    axes = plot.profiles(results, scale_T_by_RH2=True, quantities=("T",))
    (line,) = _data_lines(axes[0])
    np.testing.assert_allclose(line.get_xdata(), results["T"].values * float(results.H) ** 2)
    assert axes[0].get_xlabel() == r"$T\,(H/R)^2/U^2$"

    axes = plot.profiles(results, log_T=True)
    ax = axes[2]
    assert ax.get_xscale() == "log"
    ax.figure.canvas.draw()
    lo, hi = ax.get_xlim()
    labels = [t.get_text() for t in ax.get_xticklabels()
              if lo <= t.get_position()[0] <= hi and t.get_text()]  # fmt: skip
    assert len(labels) >= 2, labels
    for text in labels:  # plain numbers, no 10^k exponents
        assert "^" not in text and "times" not in text
        float(text)


def test_readable_log_axis_over_decades():
    _, ax = plt.subplots()
    ax.plot([1e-4, 3e-2], [0, 1])
    ax.set_xscale("log")
    ax.set_xlim(1e-4, 3e-2)
    plot.readable_log_axis(ax.xaxis)
    ax.figure.canvas.draw()
    shown = {t.get_text() for t in ax.get_xticklabels() if t.get_text()}
    assert {"0.0001", "0.001", "0.01", "0.002", "0.02"} <= shown


def _shown_labels(ax):
    ax.figure.canvas.draw()
    lo, hi = ax.get_xlim()
    return [t for t in ax.get_xticklabels() if t.get_text() and lo <= t.get_position()[0] <= hi]


@pytest.mark.parametrize("width", [4.0, 11.0])
def test_readable_log_axis_labels_never_overlap_on_a_narrow_panel(width):
    # figure 3's temperature panel: three panels side by side, T over 2.2 decades
    fig, axes = plt.subplots(1, 3, figsize=(width, 4.5), layout="constrained")
    ax = axes[2]
    ax.plot([1.5e-4, 2.5e-2], [0, 1])
    ax.set_xscale("log")
    ax.set_xlim(1.5e-4, 2.5e-2)
    plot.readable_log_axis(ax.xaxis)
    shown = _shown_labels(ax)
    assert len(shown) >= 2, [t.get_text() for t in shown]
    renderer = fig.canvas.get_renderer()
    boxes = sorted((t.get_window_extent(renderer) for t in shown), key=lambda b: b.x0)
    for left, right in itertools.pairwise(boxes):
        assert left.x1 < right.x0, [t.get_text() for t in shown]
    values = [float(t.get_text()) for t in shown]
    assert all(np.isclose(v, round(v, -math.floor(math.log10(v)))) for v in values)
    plt.close(fig)


def test_profiles_of_a_sweep_one_line_per_point_with_error_bars(sweep):
    axes = plot.profiles(sweep)
    for ax in axes:
        assert len(_data_lines(ax)) == 6
    # u and nu carry _err: horizontal error bars of the stated size
    bars = _errorbars(axes[1])
    assert all(c.has_xerr for c in bars)
    segments = bars[0].lines[2][0].get_segments()
    first = sweep.isel({"cell.normal_stress": 0, "seed": 0})
    widths = np.array([s[1][0] - s[0][0] for s in segments])
    np.testing.assert_allclose(widths, 2.0 * first["nu_err"].values)
    # the spin carries none
    assert not any(c.has_xerr for c in _errorbars(axes[3]))
    legend = axes[-1].get_legend()
    assert legend is not None and len(legend.get_texts()) == 6


def test_profiles_without_error_variables(results):
    swept = _sweep(results, with_errors=False)
    axes = plot.profiles(swept)
    assert len(_data_lines(axes[0])) == 6
    assert not any(c.has_xerr for ax in axes for c in _errorbars(ax))


def test_spin_from_omega_when_not_stored(results):
    ds = results.drop_vars("spin_scaled")
    (ax,) = plot.profiles(ds, quantities=("spin",))
    (line,) = _data_lines(ax)
    speed = float(results.attrs["config.cell.wall_speed"])
    np.testing.assert_allclose(line.get_xdata(), -results.omega.values * float(results.H) / speed)


def test_profiles_need_the_profiles(results):
    with pytest.raises(MissingDataError, match="profiles: the data has no nu"):
        plot.profiles(results.drop_vars("nu"))


# --------------------------------------------------------------------------------------------
# distributions


def test_velocity_distribution_with_the_maxwellian(results):
    ax = plot.velocity_distribution(results)
    (data,) = _data_lines(ax)
    np.testing.assert_allclose(data.get_xdata(), results.X.values)
    np.testing.assert_allclose(data.get_ydata(), results.f_X.values)
    assert _errorbars(ax)[0].has_yerr  # the Poisson errors f_X_err
    (maxwell,) = [line for line in ax.get_lines() if line.get_label() == r"$2X\exp(-X^2)$"]
    x, y = maxwell.get_xdata(), maxwell.get_ydata()
    for X in (0.5, 1.0 / math.sqrt(2.0), 1.5, 2.5):
        assert np.interp(X, x, y) == pytest.approx(2.0 * X * math.exp(-(X**2)), abs=2e-4)
    np.testing.assert_allclose(y, 2.0 * x * np.exp(-(x**2)), rtol=1e-12)
    assert x[0] == 0.0 and x[-1] == pytest.approx(float(results.X[-1]) + 0.5 * float(
        results.X[1] - results.X[0]))  # fmt: skip
    assert ax.get_xlabel() == r"$X$"
    assert "S'" in _errorbars(ax)[0].get_label()


def test_velocity_distribution_of_a_sweep(sweep):
    ax = plot.velocity_distribution(sweep)
    assert len(_data_lines(ax)) == 6
    maxwell = [line for line in ax.get_lines() if line.get_label() == r"$2X\exp(-X^2)$"]
    assert len(maxwell) == 1


def test_velocity_distribution_needs_it(results):
    with pytest.raises(MissingDataError, match="f_X"):
        plot.velocity_distribution(results.drop_vars("f_X"))


def _angle_lines(ax):
    """(P lines, g lines) among the data lines: P with filled circles, g with open squares."""
    lines = _data_lines(ax)
    p = [line for line in lines if line.get_marker() == "o"]
    g = [line for line in lines if line.get_marker() == "s"]
    assert all(line.get_markerfacecolor() == "none" for line in g)
    return p, g


def test_collision_angles_and_the_paper_convention(results):
    ours = plot.collision_angles(results)
    paper = plot.collision_angles(results, paper_convention=True)
    (p1,), (g1,) = _angle_lines(ours)
    (p2,), (g2,) = _angle_lines(paper)
    deg = np.degrees(results.theta.values)
    np.testing.assert_allclose(p1.get_xdata(), deg)
    np.testing.assert_allclose(p1.get_ydata(), results.P.values)
    np.testing.assert_allclose(g1.get_ydata(), results.g.values)
    # mirrored: the paper's theta is minus ours
    np.testing.assert_allclose(p2.get_xdata(), -deg[::-1])
    np.testing.assert_allclose(p2.get_ydata(), results.P.values[::-1])
    np.testing.assert_allclose(g2.get_ydata(), results.g.values[::-1])
    # the isotropic level and eq. (10), (9) for this run's S and S', mirrored likewise
    assert any(np.allclose(line.get_ydata(), 1.0 / math.pi) for line in ours.get_lines())
    theory1 = [ln for ln in ours.get_lines() if len(ln.get_xdata()) == 361]
    theory2 = [ln for ln in paper.get_lines() if len(ln.get_xdata()) == 361]
    assert len(theory1) == len(theory2) == 2
    for a, b in zip(theory1, theory2, strict=True):
        np.testing.assert_allclose(b.get_ydata(), a.get_ydata()[::-1], rtol=1e-9, atol=1e-12)
    # with S' > 0 eq. (10) peaks at negative theta counter-clockwise, positive in the paper's
    assert theory1[0].get_xdata()[np.argmax(theory1[0].get_ydata())] < 0.0
    assert theory2[0].get_xdata()[np.argmax(theory2[0].get_ydata())] > 0.0
    assert "clockwise (paper)" not in ours.get_xlabel()
    assert ours.get_xlabel().endswith("counter-clockwise from the flow direction)")
    assert "(degrees, clockwise" in paper.get_xlabel()


def test_collision_angles_of_a_sweep_p_only(sweep):
    ax = plot.collision_angles(sweep, which=("P",), theory=False)
    p, g = _angle_lines(ax)
    assert len(p) == 6 and not g
    assert not [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 361]


def test_collision_angles_need_p(results):
    with pytest.raises(MissingDataError, match="angles"):
        plot.collision_angles(results.drop_vars(["P", "g"]))


def test_pair_correlations_with_n_marked(results):
    axes = plot.pair_correlations(results)
    n = float(results.pair_n)
    for ax, name in zip(axes, ("P_y", "P_x"), strict=True):
        (line,) = _data_lines(ax)
        np.testing.assert_allclose(line.get_xdata(), results.separation.values)
        np.testing.assert_allclose(line.get_ydata(), results[name].values)
        levels = [ln for ln in ax.get_lines() if np.allclose(ln.get_ydata(), n)]
        assert len(levels) == 1 and levels[0].get_linestyle() == ":"
        assert any(t.get_text() == "$n$" for t in ax.texts)
    assert axes[0].get_xlabel() == r"$|y - y_0|/R$"
    assert axes[1].get_xlabel() == r"$|x - x_0|/R$"


def test_pair_correlations_of_a_sweep(sweep):
    axes = plot.pair_correlations(sweep)
    for ax in axes:
        assert len(_data_lines(ax)) == 6
        assert sum(t.get_text() == "$n$" for t in ax.texts) == 6


# --------------------------------------------------------------------------------------------
# scalars over a sweep


def test_scalars_vs_with_error_bars_both_ways(sweep):
    ax = plot.scalars_vs(sweep, "nu_bulk", "f_xy")
    (bars,) = _errorbars(ax)
    assert bars.has_xerr and bars.has_yerr
    line = bars.lines[0]
    nu = sweep.nu_bulk.values.ravel()
    fxy = sweep.f_xy.values.ravel()
    order = np.argsort(nu)
    np.testing.assert_allclose(line.get_xdata(), nu[order])
    np.testing.assert_allclose(line.get_ydata(), fxy[order])
    assert ax.get_xlabel() == r"$\nu$" and ax.get_ylabel() == r"$f_{xy}$"


def test_scalars_vs_by_a_dimension_and_without_errors(results, sweep):
    ax = plot.scalars_vs(sweep, "nu_bulk", "friction", by="seed")
    assert len(_errorbars(ax)) == 2
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    crossed = bool((sweep.converged < 1).any())  # the tiny run behind it never converged
    assert sorted(labels) == sorted(["seed = 1", "seed = 2"] + [plot.UNCONVERGED_LABEL] * crossed)
    assert not _errorbars(ax)[0].has_yerr  # friction has no _err
    ax = plot.scalars_vs(results, "nu_bulk", "f_yy")
    (bars,) = _errorbars(ax)
    assert bars.has_xerr and bars.has_yerr  # a run's results carry their errors
    ax = plot.scalars_vs(_without_errors(results), "nu_bulk", "f_yy")
    (bars,) = _errorbars(ax)
    assert not bars.has_xerr and not bars.has_yerr
    assert len(bars.lines[0].get_xdata()) == 1
    with pytest.raises(MissingDataError, match="not a scalar"):
        plot.scalars_vs(results, "nu_bulk", "u")
    with pytest.raises(ValueError, match="not a dimension"):
        plot.scalars_vs(sweep, by="material.restitution")


def test_scalars_vs_crosses_the_points_that_did_not_converge(sweep):
    flags = np.ones(sweep.nu_bulk.shape)
    flags.flat[[1, 4]] = 0.0  # two runs failed their drift tests
    marked = sweep.assign(converged=(sweep.nu_bulk.dims, flags))
    ax = plot.scalars_vs(marked, "nu_bulk", "f_xy")
    crosses = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert len(crosses) == 1
    nu, fxy = marked.nu_bulk.values.ravel(), marked.f_xy.values.ravel()
    np.testing.assert_allclose(sorted(crosses[0].get_xdata()), sorted(nu[[1, 4]]))
    np.testing.assert_allclose(sorted(crosses[0].get_ydata()), sorted(fxy[[1, 4]]))
    assert plot.UNCONVERGED_LABEL in [t.get_text() for t in ax.get_legend().get_texts()]
    # every run converged: no cross, no legend of its own
    ax = plot.scalars_vs(sweep.assign(converged=(sweep.nu_bulk.dims, np.ones(flags.shape))),
                         "nu_bulk", "f_xy")  # fmt: skip
    assert not [ln for ln in ax.lines if ln.get_marker() == "x"] and ax.get_legend() is None


# --------------------------------------------------------------------------------------------
# drawings


def test_cell_schematic_from_a_config():
    ax = plot.cell_schematic(TINY, disks=9)
    walls = [p for p in ax.patches if isinstance(p, Rectangle)]
    disks = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(walls) == 2 and len(disks) == 9
    height = 60 * math.pi / (16.0 * 0.5)  # from the start's solid fraction
    assert walls[1].get_y() == pytest.approx(height)
    for d in disks:  # to scale, inside the cell, apart
        assert d.get_radius() == 1.0
        x, y = d.center
        assert 1.0 <= x <= 15.0 and 1.0 <= y <= height - 1.0
    centres = np.array([d.center for d in disks])
    gaps = np.hypot(*(centres[:, None, :] - centres[None, :, :]).transpose(2, 0, 1))
    assert np.all(gaps[np.triu_indices(9, 1)] >= 2.0)
    strips = [ln for ln in ax.get_lines() if ln.get_linestyle() == ":"]
    assert len(strips) == TINY["run"]["strips"] - 1
    texts = {t.get_text() for t in ax.texts}
    assert {"$U$", "$H$", "$L$", r"$\sigma_N = 0.005$", "8 strips"} <= texts


def test_cell_schematic_from_results(results, tiny_run):
    ax = plot.cell_schematic(results)
    walls = [p for p in ax.patches if isinstance(p, Rectangle)]
    assert walls[1].get_y() == pytest.approx(float(results.H))  # the measured gap
    assert f"H = {float(results.H):.3g} R" in ax.get_title()
    ax = plot.cell_schematic(tiny_run / "config.toml")
    assert "60 disks" in ax.get_title()
    with pytest.raises(MissingDataError, match="no config"):
        plot.cell_schematic(xr.Dataset())
    with pytest.raises(MissingDataError, match="has no walls"):
        plot.cell_schematic({"cell": {"kind": "box", "particles": 10, "solid_fraction": 0.3}})


def test_collision_angle_definition():
    ax = plot.collision_angle_definition()
    wedges = sorted((w.theta1, w.theta2) for w in ax.patches if isinstance(w, Wedge))
    assert wedges == [(-90.0, 0.0), (90.0, 180.0)]  # front-below, behind-above
    (arc,) = [p for p in ax.patches if isinstance(p, Arc)]
    assert (arc.theta1, arc.theta2) == (0.0, 35.0)
    assert any("-90° < θ < 0" in t.get_text() for t in ax.texts)
    ax = plot.collision_angle_definition(paper_convention=True)
    (arc,) = [p for p in ax.patches if isinstance(p, Arc)]
    assert (arc.theta1, arc.theta2) == (-35.0, 0.0)
    # the second disk touches the first along the line at -35 degrees
    disks = [p for p in ax.patches if isinstance(p, Circle)]
    x, y = disks[1].center
    assert math.degrees(math.atan2(y, x)) == pytest.approx(-35.0)
    assert math.hypot(x, y) == pytest.approx(2.0)
    assert any("0 < θ < 90°" in t.get_text() for t in ax.texts)


def test_strip_profiles_plot_profiles_draws_from_its_dataset():
    from granflow.measure import StripProfiles

    rng = np.random.default_rng(1)
    prof = StripProfiles(20.0, 4)
    y = rng.uniform(1.0, 19.0, 200)
    prof.accumulate(rng.uniform(0, 20, 200), y, y / 20.0, rng.normal(0, 0.1, 200),
                    rng.normal(0, 0.1, 200), 20.0)  # fmt: skip
    fig = prof.plot_profiles()
    assert len(fig.axes) == 3
    (line,) = _data_lines(fig.axes[0])
    np.testing.assert_allclose(line.get_xdata(), prof.u)
    np.testing.assert_allclose(line.get_ydata(), prof.y_over_H)
    assert fig.axes[2].get_xscale() == "log"


# --------------------------------------------------------------------------------------------
# granflow plot


def invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


def assert_one_line_error(result, *needles):
    assert result.exit_code == 2, result.output
    text = result.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    for needle in needles:
        assert needle in text, text


def test_cli_plot_run_dir(tiny_run, tmp_path):
    out = tmp_path / "figs"
    result = invoke("plot", tiny_run, "-o", out, "--pdf", "--paper-angles", "--scale-T")
    assert result.exit_code == 0, result.output
    printed = [Path(line) for line in result.stdout.splitlines()]
    names = {"profiles", "velocity", "angles", "pairs", "schematic"}
    assert {p.name for p in printed} == {f"{n}.{s}" for n in names for s in ("png", "pdf")}
    for p in printed:
        head = p.read_bytes()[:8]
        assert head.startswith(PNG_SIGNATURE if p.suffix == ".png" else PDF_SIGNATURE)
    assert "skipped scalars" in result.stderr
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left


def test_cli_plot_one_figure_of_a_sweep_dir(sweep, tmp_path):
    write_netcdf(sweep, tmp_path / "sweep.nc")
    result = invoke("plot", tmp_path, "--figure", "scalars")
    assert result.exit_code == 0, result.output
    assert result.stdout.strip() == str(tmp_path / "scalars.png")
    assert (tmp_path / "scalars.png").read_bytes().startswith(PNG_SIGNATURE)


def test_cli_plot_errors(tiny_run, results, tmp_path):
    assert_one_line_error(invoke("plot", tmp_path / "nothing"), "does not exist")
    bad = tmp_path / "bad.nc"
    bad.write_text("garbage")
    assert_one_line_error(invoke("plot", bad), "not a readable netCDF file")
    assert_one_line_error(invoke("plot", tiny_run, "--figure", "nope", "-o", tmp_path),
                          "--figure nope is not valid")  # fmt: skip
    partial = tmp_path / "partial.nc"
    write_netcdf(results.drop_vars(["f_X"]), partial)
    assert_one_line_error(invoke("plot", partial, "--figure", "velocity"), "velocity",
                          "f_X")  # fmt: skip
    assert_one_line_error(invoke("plot", tiny_run, "--figure", "scalars", "-o", tmp_path),
                          "single run")  # fmt: skip
    empty = tmp_path / "empty.nc"
    write_netcdf(xr.Dataset({"a": ((), 1.0)}), empty)
    assert_one_line_error(invoke("plot", empty), "no figure can be drawn")
