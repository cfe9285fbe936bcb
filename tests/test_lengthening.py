"""Phases that end by the drift test: run.settle_limit and run.average_limit.

* :func:`granflow.flows.convergence.lengthening` asks for the factor its definition gives:
  1 when every test passes, ``(2 s_d / tol)^2`` for a window that only fails to resolve its
  tolerance (after which such a test, with ``s_d`` scaled as the window's length to the
  power -1/2, resolves it exactly), 2 for a drift or no tests;
* a lengthened averaging gives the very results of a run asked for the longer lengths from
  the start (every variable of results.nc, bit for bit, but for the lengthening's own record);
* the settling under a limit ends at the control step that judged it steady, or at the limit;
* bad limits are refused, naming the setting and its range, before any work starts.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from granflow import engine as eg
from granflow.config import load_config
from granflow.errors import ConfigError
from granflow.flows.convergence import (
    DRIFT_LENGTHENING,
    SIGNIFICANT,
    TOLERANCES,
    DriftTest,
    _verdict,
    lengthening,
)
from granflow.flows.couette import CouetteRun

CELL = {"kind": "couette", "particles": 120, "length": 24.0, "wall": "B", "normal_stress": 0.002}


FIXED = {"kind": "couette", "particles": 120, "length": 24.0, "wall": "B", "gap": 30.0}


def _config(cell=CELL, **run):
    return load_config({
        "cell": cell,
        "run": {"seed": 3, "settle": 40, "average": 60, "settle_strain": 0, "average_strain": 0,
                "progress": False, **run},
    })  # fmt: skip


def _ran(run):
    """``run`` (a flow's experiment) run to its end, its warnings silenced; it and its
    results."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run.run()
        return run, run.results()


def _run(cfg):
    return _ran(CouetteRun(cfg))


class _Saved(Exception):
    pass


def _interrupted(cfg, path, when):
    """The Couette run of ``cfg`` checkpointed to ``path`` at its first step where
    ``when(run)`` holds, and stopped there: the experiment loaded back from that file."""

    def save_and_stop(run):
        if when(run):
            run.save_checkpoint(path)
            raise _Saved

    from granflow.flows.base import load_checkpoint

    with warnings.catch_warnings(), pytest.raises(_Saved):
        warnings.simplefilter("ignore")
        CouetteRun(cfg).run(callback=save_and_stop)
    return load_checkpoint(path)


# --- the factor ------------------------------------------------------------------------------


def test_passing_tests_ask_for_nothing_and_no_tests_for_a_doubling():
    ok = DriftTest("H", 0.001, 0.001, 30.0, 0.6, True)
    assert lengthening([ok, ok]) == 1.0
    assert lengthening([]) == DRIFT_LENGTHENING == 2.0


@given(
    mean=st.floats(0.1, 100.0),
    drift_share=st.floats(0.0, 0.25),
    noise=st.floats(0.51, 20.0),
)
@settings(max_examples=200, deadline=None)
def test_an_unresolved_window_is_lengthened_until_it_resolves(mean, drift_share, noise):
    tol = TOLERANCES["nu_bulk"][0] * mean
    se = noise * tol  # 2 s_d > tol: the window does not resolve the tolerance
    d = drift_share * tol  # a drift within tolerance and not significant
    test = _verdict("nu_bulk", d, se, mean, None)
    assert not test.passed
    factor = lengthening([test])
    assert factor == pytest.approx((2.0 * se / tol) ** 2, rel=1e-12)
    # the same drift in the longer window: s_d down by factor^(1/2), the tolerance resolved
    longer = _verdict("nu_bulk", d, se / math.sqrt(factor) * (1 - 1e-12), mean, None)
    assert longer.passed


@given(mean=st.floats(0.1, 100.0), over=st.floats(1.01, 10.0))
@settings(max_examples=100, deadline=None)
def test_a_drift_doubles_the_window(mean, over):
    tol = TOLERANCES["H"][0] * mean
    se = 0.1 * tol  # resolved
    test = _verdict("H", over * tol, se, mean, None)  # beyond the tolerance
    assert not test.passed
    assert lengthening([test]) == DRIFT_LENGTHENING
    significant = _verdict("H", 0.6 * tol, 0.6 * tol / (1.5 * SIGNIFICANT), mean, None)
    assert not significant.passed and lengthening([significant]) == DRIFT_LENGTHENING


def test_a_test_that_need_not_resolve_asks_only_for_its_drift():
    # the wall stresses (resolve False): a noisy window passes, a drift doubles it
    tol = TOLERANCES["sigma_yy"][0] * 1.0
    noisy = _verdict("sigma_yy", 0.0, 10 * tol, 1.0, None)
    assert noisy.passed and not noisy.resolve and lengthening([noisy]) == 1.0
    drifting = _verdict("sigma_yy", 2 * tol, 10 * tol, 1.0, None)
    assert not drifting.passed and lengthening([drifting]) == DRIFT_LENGTHENING


# --- the averaging, lengthened ---------------------------------------------------------------


def test_a_lengthened_averaging_equals_the_longer_run_from_the_start():
    cfg = _config(average_limit=6.0)
    run, res = _run(cfg)
    scale = run.average_scale
    assert run.lengthened >= 1 and 1.5 <= scale <= 6.0  # this window drifts at 60 cpp
    assert float(res.averaging_lengthened) == scale
    assert float(res.averaged_collisions_per_particle) >= scale * 60 - 1 / 120
    longer, res_longer = _run(_config(average=60 * scale))
    assert longer.average_scale == 1.0
    assert run.samples == longer.samples and run.sim.now == longer.sim.now
    np.testing.assert_array_equal(run.sim.state[eg.S_KIN], longer.sim.state[eg.S_KIN])
    assert set(res.data_vars) == set(res_longer.data_vars)
    for name in res.data_vars:
        if name != "averaging_lengthened":
            np.testing.assert_array_equal(res[name].values, res_longer[name].values,
                                          err_msg=name)  # fmt: skip


def test_the_averaging_stops_at_its_limit():
    run, res = _run(_config(average_limit=1.7))
    assert run.average_scale <= 1.7
    assert float(res.averaged_collisions_per_particle) < 1.7 * 60 + 1


def test_a_window_that_passes_is_not_lengthened(monkeypatch):
    monkeypatch.setattr(CouetteRun, "_averaging_factor", lambda self: 1.0)
    run, res = _run(_config(average_limit=10.0))
    assert run.average_scale == 1.0 and run.lengthened == 0
    assert float(res.averaging_lengthened) == 1.0


# --- the settling, until steady --------------------------------------------------------------


def test_settling_ends_when_judged_steady_or_at_its_limit():
    # a flow that its drift tests judge steady within the limit in every realisation tried: 200
    # disks at nu = 0.39 settled within 50 x 40 collisions per particle for 8 seeds of 8
    # (at 840-1570); the 120 disks at nu = 0.52 of FIXED did for 2 of 8
    steady = {**FIXED, "particles": 200, "length": 40.0, "gap": 40.0}
    run, res = _run(_config(steady, settle=40, settle_limit=50.0))
    settled = float(res.settling_collisions_per_particle)
    assert math.isfinite(run.converged_at)
    assert run.converged_at > 40  # the fixed length alone would have averaged it too early
    assert settled == pytest.approx(run.converged_at - run.starts["settle"]["cpp"], abs=1e-9)
    assert settled < 50 * 40
    short, res_short = _run(_config(FIXED, settle=40, settle_limit=1.2))
    assert float(res_short.settling_collisions_per_particle) == pytest.approx(48.0, abs=1 / 120)
    assert not math.isfinite(short.converged_at)


# --- bad limits ------------------------------------------------------------------------------


@pytest.mark.parametrize("key", ["settle_limit", "average_limit"])
@pytest.mark.parametrize("value", [0.5, 0.0, -1.0, 1e4, math.inf, math.nan])
def test_a_limit_out_of_range_is_refused(key, value):
    with pytest.raises(ConfigError, match=rf"run\.{key}.*1"):
        _config(**{key: value})


@pytest.mark.parametrize("key", ["settle_limit", "average_limit"])
def test_the_box_has_no_limits(key):
    with pytest.raises(ConfigError, match=rf"run\.{key}.*box"):
        load_config({"cell": {"kind": "box", "particles": 100, "solid_fraction": 0.3},
                     "run": {key: 2.0}})  # fmt: skip


def test_a_run_checkpointed_while_lengthened_resumes_exactly(tmp_path):
    cfg = _config(average_limit=6.0)
    whole, res_whole = _run(cfg)
    assert whole.lengthened >= 1
    resumed = _interrupted(cfg, tmp_path / "checkpoint.gfc",
                           lambda run: run.lengthened and not run.complete)  # fmt: skip
    assert resumed.average_scale > 1.0
    _, res = _ran(resumed)
    for name in res_whole.data_vars:
        np.testing.assert_array_equal(res[name].values, res_whole[name].values, err_msg=name)


# --- the other judged flows ------------------------------------------------------------------


def _shear(**run):
    from granflow.flows.shear import ShearRun

    cfg = load_config({
        "cell": {"kind": "shear", "particles": 100, "solid_fraction": 0.5, "shear_rate": 1.0},
        "material": {"restitution": 0.8},
        "run": {"settle": 50, "average": 20, "settle_strain": 0, "average_strain": 0,
                "strips": 4, "seed": 2, "progress": False, **run},
    })  # fmt: skip
    return _ran(ShearRun(cfg))


def test_the_shear_cell_lengthens_as_the_couette_cell_does():
    run, res = _shear(average_limit=8.0)
    scale = run.average_scale
    assert run.lengthened >= 1 and 1.5 <= scale <= 8.0  # 20 collisions a disk: too short
    assert float(res.averaging_lengthened) == scale
    longer, res_longer = _shear(average=20 * scale)
    assert run.sim.now == longer.sim.now
    np.testing.assert_array_equal(run.sim.state[eg.S_KIN], longer.sim.state[eg.S_KIN])
    for name in res.data_vars:
        if name != "averaging_lengthened":
            np.testing.assert_array_equal(res[name].values, res_longer[name].values,
                                          err_msg=name)  # fmt: skip


def _chute(**run):
    from granflow.flows.chute import ChuteRun, chute_simulation

    cfg = load_config({
        "cell": {"kind": "chute", "particles": 60, "length": 15.0, "angle": 26.0,
                 "floor": "bumpy", "floor_spacing": 3.0, "start_solid_fraction": 0.5},
        "material": {"restitution": 0.6, "wall_restitution": 0.8},
        "run": {"seed": 1, "settle": 0, "average": 1000, "sample_every": 10,
                "control_every": 100, "strips": 8, "tc": 1e-4, "progress": False, **run},
        "output": {"snapshot": False},
    })  # fmt: skip
    sim = chute_simulation(cfg)
    sim.run(time_span=120.0, chunk=1000.0)  # the flow develops (as tests/test_chute.py)
    return _ran(ChuteRun(cfg, sim))


def test_the_chute_lengthens_a_window_too_short_to_test():
    run, res = _chute(average_limit=4.0)
    assert res["regime"].item() == "steady"
    assert run.lengthened >= 1 and run.average_scale >= 2.0  # 10 control steps: untestable
    assert float(res.averaging_lengthened) == run.average_scale
    longer, res_longer = _chute(average=1000 * run.average_scale)
    assert run.sim.now == longer.sim.now
    for name in res.data_vars:
        if name != "averaging_lengthened" and res[name].dtype.kind in "biuf":
            np.testing.assert_array_equal(res[name].values, res_longer[name].values,
                                          err_msg=name)  # fmt: skip


def test_a_checkpoint_from_before_the_limits_resumes(tmp_path):
    cfg = _config()
    _, res_whole = _run(cfg)

    def averaging(run):
        if run.phase == "average" and run.samples > 10:
            # as one written before the lengthening existed, the experiment holds neither
            # attribute (an averaging never lengthened leaves them to the class)
            assert not {"average_scale", "lengthened"} & set(vars(run))
            return True
        return False

    resumed = _interrupted(cfg, tmp_path / "old.gfc", averaging)
    assert "average_scale" not in vars(resumed) and resumed.average_scale == 1.0
    _, res = _ran(resumed)
    for name in res_whole.data_vars:
        np.testing.assert_array_equal(res[name].values, res_whole[name].values, err_msg=name)
