"""Runs that nothing can corrupt: ``granflow run`` in real processes, killed and resumed.

A run killed with SIGKILL (at a checkpoint, or at any moment between two) and resumed gives
the results.nc and the trajectory of the run never stopped, variable by variable and frame by
frame; SIGTERM and SIGINT write a checkpoint, say in one line how to continue, and exit with
128 + the signal number.
"""

from __future__ import annotations

import os
import random
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gsd.hoomd
import numpy as np
import pytest
import tomli_w
import xarray as xr

import granflow
from granflow import checkpoint
from granflow.runner import run_config

# 150 disks for 5 + 200 collisions per particle: a few seconds, a checkpoint every 10 (the
# first in the averaging phase) and a trajectory frame every 5
CONFIG = {
    "cell": {"kind": "couette", "particles": 150, "length": 30.0, "wall": "B",
             "normal_stress": 0.005, "start_solid_fraction": 0.5},
    "run": {"seed": 6, "settle": 5, "average": 200, "strips": 10},
    "output": {"checkpoint_every": 10, "gsd_every": 5, "snapshot": False},
}  # fmt: skip
WAIT = 600  # seconds a step of a test may wait for the run (compiling included)
SRC = str(Path(granflow.__file__).resolve().parents[1])


@pytest.fixture(scope="module")
def config_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("config") / "small.toml"
    path.write_text(tomli_w.dumps(CONFIG))
    return path


@pytest.fixture(scope="module")
def whole(tmp_path_factory, config_file):
    """The run never stopped."""
    out = tmp_path_factory.mktemp("whole") / "out"
    run_config(config_file, out, log=lambda message: None)
    return out


def start(config_file, out, *extra):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([SRC, os.environ.get("PYTHONPATH", "")])}
    args = [sys.executable, "-m", "granflow.cli", "run", str(config_file), "-o", str(out),
            "--no-progress", *extra]  # fmt: skip
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def wait_for(condition, proc, what):
    deadline = time.monotonic() + WAIT
    while not condition():
        if proc.poll() is not None:
            pytest.fail(f"the run ended (code {proc.returncode}) before {what}: "
                        f"{proc.stderr.read()}")  # fmt: skip
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail(f"no {what} after {WAIT} s")
        time.sleep(0.01)


def checkpoint_cpp(out):
    try:
        return checkpoint.read_header(out / "checkpoint.gfc")["collisions_per_particle"]
    except Exception:  # not there yet (or being replaced: the rename is atomic)
        return None


def kill(proc, sig=signal.SIGKILL):
    assert proc.poll() is None, "the run had already ended"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=WAIT)
    return proc.returncode, err


def assert_same_results(a_dir, b_dir):
    a = xr.load_dataset(a_dir / "results.nc")
    b = xr.load_dataset(b_dir / "results.nc")
    for ds in (a, b):
        del ds.attrs["run_seconds"]  # wall-clock time, the one thing allowed to differ
    assert sorted(a.variables) == sorted(b.variables)
    for name in a.variables:
        x, y = a[name], b[name]
        assert x.dims == y.dims and x.attrs == y.attrs, name
        assert np.array_equal(x.values, y.values, equal_nan=x.dtype.kind in "fc"), name
    xr.testing.assert_identical(a, b)


def assert_same_trajectory(a_dir, b_dir):
    with (gsd.hoomd.open(str(a_dir / "trajectory.gsd")) as a,
          gsd.hoomd.open(str(b_dir / "trajectory.gsd")) as b):  # fmt: skip
        assert len(a) == len(b) > 0
        for fa, fb in zip(a, b, strict=True):
            assert fa.configuration.step == fb.configuration.step
            np.testing.assert_array_equal(fa.particles.position, fb.particles.position)
            np.testing.assert_array_equal(fa.particles.velocity, fb.particles.velocity)
            np.testing.assert_array_equal(fa.log["particles/spin"], fb.log["particles/spin"])


def test_sigkill_at_any_moment_then_resume_gives_the_same_results(tmp_path, config_file, whole):
    out = tmp_path / "out"
    # killed as soon as the first checkpoint is there, in the averaging phase
    proc = start(config_file, out)
    wait_for(lambda: checkpoint_cpp(out) is not None, proc, "checkpoint")
    code, _ = kill(proc)
    assert code == -signal.SIGKILL
    first = checkpoint_cpp(out)
    assert CONFIG["run"]["settle"] < first < CONFIG["run"]["settle"] + CONFIG["run"]["average"]
    assert not (out / "results.nc").exists()
    saved = tmp_path / "first.gfc"
    shutil.copy(out / "checkpoint.gfc", saved)
    # resumed, and killed again at a moment between two checkpoints
    proc = start(config_file, out, "--resume")
    wait_for(lambda: (checkpoint_cpp(out) or 0) > first, proc, "later checkpoint")
    time.sleep(random.Random(3).uniform(0.0, 0.3))
    code, _ = kill(proc)
    assert code == -signal.SIGKILL
    assert not (out / "results.nc").exists()
    # resumed to the end
    proc = start(config_file, out, "--resume")
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, err
    assert "resuming from" in err
    assert_same_results(whole, out)
    assert_same_trajectory(whole, out)

    # a trajectory holding frames beyond the checkpoint resumed from: they are dropped and
    # written again (a finished run's directory, sent back to the first checkpoint)
    again = tmp_path / "again"
    shutil.copytree(whole, again)
    (again / "results.nc").unlink()
    shutil.copy(saved, again / "checkpoint.gfc")
    with gsd.hoomd.open(str(again / "trajectory.gsd")) as traj:
        assert traj[-1].configuration.step > first * CONFIG["cell"]["particles"]
    proc = start(config_file, again, "--resume")
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, err
    assert_same_results(whole, again)
    assert_same_trajectory(whole, again)


MESSAGE = re.compile(
    r"interrupted by (SIG\w+) at ([\d.]+) collisions per particle; checkpoint written to "
    r"(\S+); continue with: (.*--resume)$"
)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)],
                         ids=["SIGTERM", "SIGINT"])  # fmt: skip
def test_a_signal_writes_a_checkpoint_and_says_how_to_resume(
    tmp_path, config_file, whole, sig, code
):
    out = tmp_path / "out"
    proc = start(config_file, out, "--set", "run.seed=6")
    wait_for(lambda: checkpoint_cpp(out) is not None, proc, "checkpoint")
    returncode, err = kill(proc, sig)
    assert returncode == code, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    found = MESSAGE.search(" ".join(last.split()))
    assert found, last
    assert found.group(1) == sig.name
    assert Path(found.group(3)) == out / "checkpoint.gfc"
    assert f"{checkpoint_cpp(out):.1f}" == found.group(2)
    assert not (out / "results.nc").exists()
    if sig == signal.SIGINT:
        return
    # the command it prints continues the run to the results of the run never stopped
    args = shlex.split(found.group(4))
    assert args[:2] == ["granflow", "run"] and "--set" in args
    proc = start(config_file, out, *args[args.index("--set") :])
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 0, err
    assert_same_results(whole, out)
    assert_same_trajectory(whole, out)


def test_resume_without_a_checkpoint_says_so(tmp_path, config_file):
    proc = start(config_file, tmp_path / "nothing", "--resume")
    _, err = proc.communicate(timeout=WAIT)
    assert proc.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "no checkpoint" in lines[0] and "Traceback" not in err
