"""The flows package: one module per flow, the same trajectories as before the split.

``data/flows_reference.npz`` holds the final disk records of a periodic box (300 disks, Walton
rule with finite friction, TC guard on) and a type-A Couette cell under stress control, run
from fixed seeds by the code as it stood before the flows were split into ``granflow/flows/``.
Moving code between modules must not change a single bit of either trajectory; a deliberate
change of the physics or of the schedule regenerates the file (and says so). The Couette record
was regenerated when the schedule moved from collision counts to time (control steps at
intervals of time, samples on a fixed time grid, the TC duration relative to Enskog's
collision time) and the TC guard was extended to wall collisions; the box has no walls and
kept its record. Its f_xy was rewritten when the results became one vectorised evaluation over
the jackknife replicas (the bulk shear rate's least-squares line summed in another order than
numpy.polyfit's: 1.8e-15 relative; the trajectory did not move). The Couette case names its
TC duration (``run.tc_relative = 1e-4``, the default when the record was made), so a change of
the default does not touch it. The Couette record was regenerated again when the cell's grid
began to move with the flow (``engine.P_VGRID`` = U/2): the cells are bookkeeping, so the
collisions are the same but for round-off (``tests/test_moving_grid.py``), which chaos then
amplifies; the box's grid stays at rest and kept its record. It was regenerated once more
when the Couette cell's cell rows began to slide with its flow (``Simulation.grid_shear`` =
U/H, the disks' x and u kept in their rows' frames): again the same collisions but for
round-off (``tests/test_sliding_rows.py``).
"""

from __future__ import annotations

import importlib
import warnings
from pathlib import Path

import numpy as np
import pytest

import granflow.config as gc
from granflow.config import Material, load_config
from granflow.flows import FLOWS, build_simulation, make_run
from granflow.flows.couette import CouetteRun
from granflow.simulation import Simulation

REFERENCE = Path(__file__).parent / "data" / "flows_reference.npz"


def test_box_trajectory_bit_for_bit():
    ref = np.load(REFERENCE)
    material = Material(restitution=0.8, tangential_restitution=0.2, friction=0.4)
    box = Simulation.box(300, 0.45, material=material, seed=11, tc=1e-6)
    box.run(collisions=40)
    assert box.now == ref["box_now"]
    np.testing.assert_array_equal(box.state[0], ref["box_kin"])


def test_couette_trajectory_bit_for_bit():
    ref = np.load(REFERENCE)
    cfg = load_config({
        "cell": {"kind": "couette", "particles": 120, "length": 24.0, "wall": "A",
                 "normal_stress": 0.002},
        "run": {"settle": 30, "average": 30, "seed": 5, "progress": False,
                "settle_strain": 0, "average_strain": 0, "tc_relative": 1e-4},
    })  # fmt: skip
    run = CouetteRun(cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run.run()
    assert run.sim.now == ref["couette_now"]
    np.testing.assert_array_equal(run.sim.state[0], ref["couette_kin"])
    res = run.results()
    assert float(res.f_xy) == ref["couette_f_xy"]
    assert float(res.H) == ref["couette_H"]


def test_every_flow_is_registered_with_its_cell_model():
    assert set(FLOWS) == set(gc.CELL_MODELS)
    for kind, (module, run_class, builder) in FLOWS.items():
        mod = importlib.import_module(module)
        assert hasattr(mod, run_class) and hasattr(mod, builder), kind


@pytest.mark.parametrize(
    "cell",
    [
        {"kind": "box", "particles": 50, "solid_fraction": 0.3},
        {"kind": "couette", "particles": 50, "length": 20.0, "wall": "B", "gap": 20.0},
    ],
)
def test_build_and_make_run_follow_the_kind(cell):
    cfg = load_config({"cell": cell})
    sim = build_simulation(cfg)
    assert sim.n == 50
    run = make_run(cfg)
    assert type(run).__module__ == f"granflow.flows.{cell['kind']}"
    # the simulation a run builds is the one build_simulation gives: same start, bit for bit
    np.testing.assert_array_equal(run.sim.positions(), sim.positions())


def test_simulation_knows_no_flow_kind():
    source = (Path(gc.__file__).parent / "simulation.py").read_text()
    # no dispatch on the kind and no import of a flow's code or of the whole config
    for text in (
        "kind ==",
        "from granflow.config",
        "import granflow.config",
        "CouetteCell",
        "BoxCell",
        "from granflow.flows.couette",
        "from granflow.couette",
    ):
        assert text not in source, text


def test_config_does_not_load_the_engine():
    import subprocess
    import sys

    code = (
        "import sys, granflow.config; "
        "print('granflow.engine' in sys.modules, 'numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


@pytest.mark.parametrize(
    "old,new", [("couette", "couette"), ("box", "box"), ("experiment", "base")]
)
def test_old_module_paths_still_work_with_a_deprecation_warning(old, new):
    import sys

    sys.modules.pop(f"granflow.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"granflow.flows.{new}"):
        mod = importlib.import_module(f"granflow.{old}")
    target = importlib.import_module(f"granflow.flows.{new}")
    for name in target.__all__:
        assert getattr(mod, name) is getattr(target, name)


def test_a_box_run_writes_its_results(tmp_path):
    # the box through the runner, as `granflow run` drives it: results.nc holds the pressure,
    # half the trace of the kinetic plus collisional tensors, each with its standard error
    from granflow.io import read_netcdf
    from granflow.runner import run_config

    cfg = load_config({
        "cell": {"kind": "box", "particles": 200, "solid_fraction": 0.4},
        "run": {"settle": 20, "average": 20, "progress": False},
    })  # fmt: skip
    ds = run_config(cfg, tmp_path, log=lambda message: None)
    on_disk = read_netcdf(tmp_path / "results.nc")
    assert float(on_disk["pressure"]) == float(ds["pressure"])
    tensor = ds["pressure_kinetic"].values + ds["pressure_collisional"].values
    assert float(ds["pressure"]) == pytest.approx(0.5 * np.trace(tensor), rel=1e-12)
    for name in ("pressure", "pressure_kinetic", "pressure_collisional", "T"):
        err = ds[f"{name}_err"].values
        assert np.all(np.isfinite(err)) and np.all(err > 0.0), name
