"""The fast paths of the Couette averaging equal the plain ones they replace.

* the plain samples taken inside the compiled loop (:mod:`granflow.flows.couette_sampling`)
  give the same trajectory and the same results, every variable bit for bit, as one stop per
  sample, at a fixed gap and under stress control;
* both phases in the compiled loops, the settling's control steps
  (:mod:`granflow.flows.couette_control`) and the averaging's samples, distributions and
  control steps (:mod:`granflow.flows.couette_sampling`), give the same trajectory, history,
  checkpoints and results, bit for bit, as one stop per step and sample: at a fixed gap,
  under stress control, with a settling limit, an absolute TC duration, a gap that outgrows
  its cells, checkpoint marks;
  its mean of v^2 and Enskog's rate equal numpy's and the experiment's to the last bit;
* the settling history row in one compiled pass (:meth:`StripProfiles.summary_records`)
  equals the row built from :meth:`StripProfiles.instantaneous_records` on recorded states;
* the results evaluated for every jackknife replica in one vectorised call equal the same
  function evaluated replica by replica (and the least-squares slope equals numpy.polyfit's);
* the drift tests blocked together equal the tests one quantity at a time.
"""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow import engine as eg
from granflow.config import load_config
from granflow.flows import couette_control as cc
from granflow.flows.base import enskog_rate
from granflow.flows.convergence import drift, drifts
from granflow.flows.couette import BANDS, CouetteRun, _band_cuts
from granflow.flows.couette_results import CouetteAverages, _bulk_slope
from granflow.flows.window import MAX_RECORDS

FIXED = {"cell": {"kind": "couette", "particles": 120, "length": 24.0, "wall": "B", "gap": 30.0}}
STRESS = {"cell": {"kind": "couette", "particles": 120, "length": 24.0, "wall": "A",
                   "normal_stress": 0.002}}  # fmt: skip


def _config(cell, **run):
    return load_config({
        **cell,
        "run": {"seed": 3, "settle": 40, "average": 60, "settle_strain": 0, "average_strain": 0,
                "progress": False, **run},
    })  # fmt: skip


def _run(cfg, compiled, control=True, **run_args):
    run = CouetteRun(cfg)
    run.compiled_sampling = compiled
    run.compiled_control = control
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run.run(**run_args)
        return run, run.results()


def _assert_same_run(fast, res_fast, plain, res_plain):
    assert fast.sim.now == plain.sim.now
    for name, array in plain.sim.state_arrays().items():
        np.testing.assert_array_equal(fast.sim.state_arrays()[name], array, err_msg=name)
    np.testing.assert_array_equal(fast.history.rows[: fast.history.count],
                                  plain.history.rows[: plain.history.count])  # fmt: skip
    assert set(res_fast.data_vars) == set(res_plain.data_vars)
    for name in res_plain.data_vars:
        np.testing.assert_array_equal(res_fast[name].values, res_plain[name].values,
                                      err_msg=name)  # fmt: skip


SETTLING_CASES = {
    "fixed gap": (FIXED, {}),
    "stress control": (STRESS, {}),
    "type B, settling limit": ({"cell": {**STRESS["cell"], "wall": "B"}}, {"settle_limit": 4.0}),
    "absolute tc": (STRESS, {"tc": 1e-5, "tc_relative": None}),
    # the gap opens past the cells' room: the step that grows them is the experiment's
    "gap outgrowing its cells": ({"cell": {**STRESS["cell"], "normal_stress": 2e-5}}, {}),
    # nu = 0.69: the cell rows stop sliding for the averaging (the grid moves as a whole)
    "dense": ({"cell": {**FIXED["cell"], "particles": 110, "gap": 21.0}}, {}),
}


@pytest.mark.parametrize("case", list(SETTLING_CASES), ids=list(SETTLING_CASES))
def test_control_steps_in_the_compiled_loop_change_nothing(case):
    cell, run_settings = SETTLING_CASES[case]
    cfg = _config(cell, settle=120, average=40, **run_settings)
    saved = {True: [], False: []}
    runs = {}
    for control in (False, True):

        def checkpoint(run, control=control):
            saved[control].append((run.cpp, run.strain))

        # both phases in the compiled loops, or every step and sample a stop
        runs[control] = _run(cfg, compiled=control, control=control, checkpoint_every=7.0,
                             checkpoint=checkpoint)  # fmt: skip
    (plain, res_plain), (fast, res_fast) = runs[False], runs[True]
    assert len(plain.history) > 100
    assert saved[True] == saved[False] and len(saved[True]) >= 17
    _assert_same_run(fast, res_fast, plain, res_plain)
    assert fast.converged_at == plain.converged_at or (
        math.isnan(fast.converged_at) and math.isnan(plain.converged_at)
    )
    assert fast.tc == plain.tc and fast.next_control_time == plain.next_control_time


def test_the_compiled_control_grows_the_cells_where_the_gap_outgrows_them():
    # the case above is only a test of that step if the gap did outgrow its first cells
    cell, run_settings = SETTLING_CASES["gap outgrowing its cells"]
    cfg = _config(cell, settle=120, average=20, **run_settings)
    start = CouetteRun(cfg)
    room = float(start.sim.prm[eg.P_LY])
    fast, _ = _run(cfg, compiled=True)
    assert float(fast.sim.prm[eg.P_LY]) > room


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3000), st.floats(1e-3, 1e3), st.integers(0, 2**32 - 1))
def test_mean_square_is_numpys_to_the_last_bit(n, scale, seed):
    kin = np.random.default_rng(seed).normal(scale=scale, size=(n, 8))
    assert cc.mean_square(kin, eg.K_V, np.empty(n)) == float(np.mean(kin[:, eg.K_V] ** 2))


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 0.9), st.floats(0.0, 1e4))
def test_the_compiled_enskog_rate_is_the_experiments_to_the_last_bit(nu, temperature):
    assert cc.enskog_rate(nu, temperature, 2.0) == enskog_rate(nu, temperature)


@pytest.mark.parametrize("cell", [FIXED, STRESS], ids=["fixed gap", "stress control"])
def test_samples_in_the_compiled_loop_change_nothing(cell):
    cfg = _config(cell, average=130)  # > 2 * MAX_RECORDS samples: records merge on the way
    plain, res_plain = _run(cfg, compiled=False)
    fast, res_fast = _run(cfg, compiled=True)
    assert fast.samples == plain.samples > 2 * MAX_RECORDS
    assert fast.window.record_len == plain.window.record_len >= 2
    assert fast.window.n_records == plain.window.n_records
    assert fast.sim.now == plain.sim.now
    np.testing.assert_array_equal(fast.sim.state[eg.S_KIN], plain.sim.state[eg.S_KIN])
    assert set(res_fast.data_vars) == set(res_plain.data_vars)
    for name in res_plain.data_vars:
        np.testing.assert_array_equal(res_fast[name].values, res_plain[name].values,
                                      err_msg=name)  # fmt: skip
    np.testing.assert_array_equal(fast.window.marks, plain.window.marks)


def test_a_strain_length_ends_the_window_at_the_same_sample():
    # the averaging ends on its strain: the compiled loop hands that sample back
    cfg = _config(FIXED, average=1, average_strain=3.0)
    plain, res_plain = _run(cfg, compiled=False)
    fast, res_fast = _run(cfg, compiled=True)
    assert fast.samples == plain.samples
    assert float(res_fast.averaging_strain) == float(res_plain.averaging_strain) >= 3.0 - 1e-9
    assert float(res_fast.f_xy) == float(res_plain.f_xy)


@pytest.fixture(scope="module")
def settled():
    run = CouetteRun(_config(FIXED))
    run.sim.run(collisions=20.0)
    return run


def test_the_compiled_history_row_equals_the_snapshot(settled):
    run = settled
    sim = run.sim
    for _ in range(4):
        sim.run(collisions=0.7)
        row = run._history_row()
        h = run.height
        snap = run.profiles.instantaneous_records(sim.lab_records(), sim.now, run.length, h)
        bulk = run._bulk_strips()
        mass = snap.n_disks
        t1 = np.nansum((snap.uu + snap.vv)[bulk] * mass[bulk]) / (2.0 * mass[bulk].sum())
        assert row["nu_bulk"] == pytest.approx(np.mean(snap.nu[bulk]), rel=1e-13)
        assert row["t1_kin"] == pytest.approx(t1, rel=1e-12)
        assert row["energy"] == pytest.approx(sum(sim.kinetic_energy()), rel=1e-13)
        for k, (lo, hi) in enumerate(itertools.pairwise(_band_cuts(run.profiles.nstrips))):
            m = mass[lo:hi]
            u = np.nan_to_num(snap.u[lo:hi] * m).sum() / m.sum()
            assert row[f"u_band{k}"] == pytest.approx(u, rel=1e-12, abs=1e-15)
            assert row[f"nu_band{k}"] == pytest.approx(np.mean(snap.nu[lo:hi]), rel=1e-13)
    assert k == BANDS - 1


def test_the_replicas_in_one_call_equal_them_one_by_one():
    run, _ = _run(_config(STRESS), compiled=True)
    func = CouetteAverages(run)
    window = run.window
    total = window.last - window.marks[0]
    rows = np.vstack([total, total[None, :] - window.records()[:7]])
    batch = func(window.layout.unpack(rows))
    for b in range(rows.shape[0]):
        one = func(window.layout.unpack(rows[b : b + 1]))
        for name, value in batch.items():
            np.testing.assert_allclose(one[name][0], value[b], rtol=1e-14, atol=0,
                                       err_msg=name)  # fmt: skip
    # and the jackknife estimate takes the whole window as its value
    est = window.estimate(func)
    assert est.value["f_xy"] == batch["f_xy"][0]
    assert est.records == window.n_records


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(2, 12),
    seed=st.integers(0, 2**31),
    holes=st.lists(st.integers(0, 11), max_size=4),
)
def test_the_bulk_slope_is_numpys_least_squares_line(n, seed, holes):
    rng = np.random.default_rng(seed)
    x = np.sort(rng.uniform(0.0, 1.0, n))
    y = rng.normal(size=(3, n)) + 2.5 * x
    for h in holes:
        if h < n:
            y[1, h] = np.nan
    slope = _bulk_slope(x, y)
    for row, s in zip(y, slope, strict=True):
        ok = np.isfinite(row)
        if ok.sum() >= 2 and np.ptp(x[ok]) > 0:
            assert s == pytest.approx(np.polyfit(x[ok], row[ok], 1)[0], rel=1e-9, abs=1e-12)
        elif ok.sum() < 2:
            assert math.isnan(s)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(3, 200), seed=st.integers(0, 2**31), phi=st.floats(0.0, 0.95))
def test_drifts_together_equal_each_alone(n, seed, phi):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    x = np.empty((n, 4))
    e = rng.normal(size=(n, 4))
    x[0] = e[0]
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    x[:, 1] += 0.01 * t
    x[:, 2] = 3.0  # no spread at all
    if n > 5:
        x[n // 2, 3] = np.nan  # a column with a gap is done alone
    d, se, mean = drifts(t, x)
    for j in range(4):
        dj, sej, meanj = drift(t, x[:, j])
        for a, b in ((d[j], dj), (se[j], sej), (mean[j], meanj)):
            if math.isnan(b):
                assert math.isnan(a)
            else:
                assert a == pytest.approx(b, rel=1e-9, abs=1e-12)
