"""Atomic writers: text, bytes, netCDF and npz checkpoints."""

from __future__ import annotations

import math
import os
import stat

import numpy as np
import pytest
import xarray as xr

from granflow.io import (
    atomic_path,
    atomic_write,
    load_npz,
    netcdf_attrs,
    read_netcdf,
    save_npz,
    write_netcdf,
    write_text,
)


class Boom(RuntimeError):
    pass


def leftovers(directory):
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


@pytest.mark.parametrize("mode", ["wb", "w"])
def test_atomic_write_replaces(tmp_path, mode):
    path = tmp_path / "out.dat"
    path.write_bytes(b"old")
    with atomic_write(path, mode) as fh:
        fh.write(b"new" if mode == "wb" else "new")
        assert path.read_bytes() == b"old"  # not visible until the block ends
    assert path.read_bytes() == b"new"
    assert leftovers(tmp_path) == []


def test_atomic_write_leaves_old_file_when_writer_raises(tmp_path):
    path = tmp_path / "state.bin"
    path.write_bytes(b"precious")
    with pytest.raises(Boom), atomic_write(path) as fh:
        fh.write(b"half a fi")
        raise Boom
    assert path.read_bytes() == b"precious"
    assert leftovers(tmp_path) == []


def test_atomic_write_new_file_failure_creates_nothing(tmp_path):
    path = tmp_path / "new.txt"
    with pytest.raises(Boom), atomic_write(path, "w") as fh:
        fh.write("x")
        raise Boom
    assert list(tmp_path.iterdir()) == []


def test_atomic_write_keeps_permissions(tmp_path):
    path = tmp_path / "perm.txt"
    path.write_text("a")
    os.chmod(path, 0o640)
    write_text(path, "b")
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    fresh = tmp_path / "fresh.txt"
    write_text(fresh, "c")
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o666 & ~umask


def test_atomic_write_rejects_read_modes(tmp_path):
    with pytest.raises(ValueError), atomic_write(tmp_path / "x", "r"):
        pass
    with pytest.raises(ValueError), atomic_write(tmp_path / "x", "wb", encoding="utf-8"):
        pass


def test_write_text_unicode(tmp_path):
    path = tmp_path / "notes.md"
    write_text(path, "σ_N = 0.05\nν ≤ 0.85\n")
    assert path.read_text(encoding="utf-8") == "σ_N = 0.05\nν ≤ 0.85\n"


def test_atomic_path_failure(tmp_path):
    path = tmp_path / "f.nc"
    path.write_bytes(b"old")
    with pytest.raises(Boom), atomic_path(path) as tmp:
        tmp.write_bytes(b"partial")
        raise Boom
    assert path.read_bytes() == b"old" and leftovers(tmp_path) == []


def sample_dataset():
    y = np.linspace(0.025, 0.975, 20)
    return xr.Dataset(
        {
            "u": ("y", y.copy(), {"units": "U", "long_name": "mean velocity", "fitted": True}),
            "rough": ("y", y > 0.5),
        },
        coords={"y": ("y", y, {"units": "H", "note": None})},
        attrs={
            "cell.kind": "couette",
            "cell.particles": 400,
            "material.friction": math.inf,
            "material.restitution": 0.6,
            "run.progress": True,
            "output.snapshot": False,
            "cell.gap": None,
            "converged_at": np.float64(312.5),
            "walls": ["A", "B"],
            "meta": {"a": 1},
        },
    )


def test_netcdf_attrs_conversion():
    out = netcdf_attrs({"t": True, "f": np.bool_(False), "n": None, "x": math.inf, "s": "A"})
    assert out == {"t": 1, "f": 0, "x": math.inf, "s": "A"}
    assert type(out["t"]) is int


def test_write_netcdf_round_trip(tmp_path):
    ds = sample_dataset()
    before = dict(ds.attrs)
    path = tmp_path / "profiles.nc"
    write_netcdf(ds, path)
    assert dict(ds.attrs) == before and ds["u"].attrs["fitted"] is True  # input untouched
    back = read_netcdf(path)
    np.testing.assert_array_equal(back["u"].values, ds["u"].values)
    np.testing.assert_array_equal(back["rough"].values, ds["rough"].values)
    assert back["rough"].dtype == bool
    assert back.attrs["cell.kind"] == "couette"
    assert back.attrs["cell.particles"] == 400
    assert back.attrs["material.friction"] == math.inf
    assert back.attrs["material.restitution"] == 0.6
    assert back.attrs["run.progress"] == 1 and back.attrs["output.snapshot"] == 0
    assert "cell.gap" not in back.attrs
    assert back.attrs["converged_at"] == 312.5
    assert list(back.attrs["walls"]) == ["A", "B"]
    assert back.attrs["meta"] == '{"a": 1}'
    assert back["u"].attrs == {"units": "U", "long_name": "mean velocity", "fitted": 1}
    assert back["y"].attrs == {"units": "H"}
    assert leftovers(tmp_path) == []


def test_write_netcdf_failure_keeps_old_file(tmp_path, monkeypatch):
    path = tmp_path / "profiles.nc"
    write_netcdf(sample_dataset(), path)
    old = path.read_bytes()

    def fail(self, *args, **kwargs):
        raise Boom

    monkeypatch.setattr(xr.Dataset, "to_netcdf", fail)
    with pytest.raises(Boom):
        write_netcdf(sample_dataset(), path)
    assert path.read_bytes() == old and leftovers(tmp_path) == []


def test_npz_round_trip(tmp_path):
    path = tmp_path / "checkpoint.state"  # kept as given: no ".npz" appended
    x = np.random.default_rng(0).random(10)
    save_npz(path, x=x, n=np.int64(7), t=1.5, kind="couette", ids=np.arange(10, dtype=np.int32))
    assert path.exists() and not (tmp_path / "checkpoint.state.npz").exists()
    data = load_npz(path)
    np.testing.assert_array_equal(data["x"], x)
    assert data["n"] == 7 and data["t"] == 1.5 and str(data["kind"]) == "couette"
    assert data["ids"].dtype == np.int32
    assert leftovers(tmp_path) == []


def test_npz_refuses_objects_and_keeps_old(tmp_path):
    path = tmp_path / "c.npz"
    save_npz(path, a=np.zeros(3))
    with pytest.raises(TypeError, match="'b'"):
        save_npz(path, a=np.ones(3), b={"not": "an array"})
    np.testing.assert_array_equal(load_npz(path)["a"], np.zeros(3))
