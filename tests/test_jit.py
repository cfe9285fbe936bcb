"""Where the compiled kernels are kept: a directory named by the sources, so none goes stale."""

import os
import subprocess
import sys
import time
from pathlib import Path

import numba

from granflow import _jit
from granflow.simulation import Simulation


def _cache_dir_with(env_updates):
    env = {**os.environ, **env_updates}
    code = "from granflow._jit import KERNEL_CACHE; print(KERNEL_CACHE)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_kernels_live_under_the_chosen_directory_named_by_the_sources(tmp_path):
    chosen = _cache_dir_with({"GRANFLOW_CACHE_DIR": str(tmp_path)})
    assert os.path.dirname(chosen) == str(tmp_path)
    assert os.path.basename(chosen) == _jit.KERNEL_CACHE.name  # same sources, same name
    assert _jit.KERNEL_CACHE.name.startswith("kernels-")
    xdg = _cache_dir_with({"GRANFLOW_CACHE_DIR": "", "XDG_CACHE_HOME": str(tmp_path)})
    assert xdg == str(tmp_path / "granflow" / _jit.KERNEL_CACHE.name)


def test_the_engine_is_cached_there_and_numba_is_left_as_it_was():
    Simulation.box(20, 0.3, seed=1).run(collisions=1)
    assert _jit.kernels_cached()
    assert numba.config.CACHE_DIR != str(_jit.KERNEL_CACHE)  # other numba code unaffected

    @_jit.njit
    def twice(x):
        return 2 * x

    assert twice(4) == 8
    assert numba.config.CACHE_DIR != str(_jit.KERNEL_CACHE)


def test_an_unwritable_cache_is_said_and_not_replaced_by_the_package_folder():
    # numba's fallback, a cache beside the sources, would not notice a changed callee
    env = {**os.environ, "GRANFLOW_CACHE_DIR": "/proc/granflow-cannot-write-here"}
    code = "from granflow import _jit; print(_jit.CACHING)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
    assert "cannot write its kernel cache" in out.stderr


def test_kernels_of_other_versions_are_pruned_when_long_unused(tmp_path):
    now = 1.0e9
    day = 86400.0
    current = tmp_path / "kernels-current"
    current.mkdir()
    ages = {"a": 1, "b": 2, "c": 3, "d": 8, "e": 30, "f": 400}  # days since last use
    for name, age in ages.items():
        d = tmp_path / f"kernels-{name}"
        d.mkdir()
        (d / "engine.run_events-1.nbi").write_bytes(b"x")
        os.utime(d, (now - age * day, now - age * day))
    (tmp_path / "notes").mkdir()  # not a kernel directory: never touched
    removed = _jit.prune_kernel_caches(current, keep=3, days=7.0, now=now)
    # the three most recent stay whatever their age; of the rest, those unused for a week go
    assert sorted(d.name for d in removed) == ["kernels-d", "kernels-e", "kernels-f"]
    left = sorted(d.name for d in tmp_path.iterdir())
    assert left == ["kernels-a", "kernels-b", "kernels-c", "kernels-current", "notes"]
    # a short absence is not enough: with a 60-day limit nothing more goes
    assert _jit.prune_kernel_caches(current, keep=0, days=60.0, now=now) == []


def test_a_new_version_prunes_on_its_first_import_only(tmp_path):
    old = time.time() - 30 * 86400.0
    for name in ("a", "b", "c", "d"):
        d = tmp_path / f"kernels-{name}"
        d.mkdir()
        os.utime(d, (old, old))
    # first import of these sources under tmp_path: the oldest beyond three goes (all are
    # equally old here, so one of the four)
    _cache_dir_with({"GRANFLOW_CACHE_DIR": str(tmp_path)})
    left = [d.name for d in tmp_path.glob("kernels-*")]
    assert len(left) == 4 and _jit.KERNEL_CACHE.name in left
    # later imports only mark their directory as used
    (tmp_path / "kernels-e").mkdir()
    os.utime(tmp_path / "kernels-e", (old, old))
    _cache_dir_with({"GRANFLOW_CACHE_DIR": str(tmp_path)})
    assert len(list(tmp_path.glob("kernels-*"))) == 5
    assert time.time() - (tmp_path / _jit.KERNEL_CACHE.name).stat().st_mtime < 600


def test_kernel_digest_covers_the_subpackages():
    # kernels live in measure/ too, and flows/ calls them: a change there must recompile
    top = Path(_jit.__file__).resolve().parent
    names = {p.relative_to(top).as_posix() for p in _jit.kernel_sources()}
    assert {"engine.py", "measure/_cells.py", "flows/base.py", "flows/couette.py"} <= names


def test_a_run_starts_without_scipy_linalg_and_numba_still_finds_the_blas():
    code = (
        "import sys, numpy as np, numba\n"
        "from granflow.simulation import Simulation\n"
        "Simulation.box(20, 0.3, seed=1).run(collisions=1)\n"
        "print('scipy.linalg' in sys.modules)\n"
        "@numba.njit\n"
        "def products(a, b):\n"
        "    return np.dot(a, b), np.convolve(a, b)\n"
        "dot, conv = products(np.arange(3.0), np.arange(3.0))\n"
        "import scipy.linalg\n"
        "print(dot, conv.tolist(), scipy.linalg.norm([3.0, 4.0]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["False", "5.0 [0.0, 0.0, 1.0, 4.0, 4.0] 5.0"]
