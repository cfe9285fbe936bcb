"""Atomic file output: a reader never sees a half-written file, a crash never leaves one.

Every writer goes to a temporary file in the target's directory, flushes and fsyncs it, then
renames it over the target with :func:`os.replace` (atomic on POSIX and Windows within one file
system). If the writer raises, the temporary file is removed and the old target is untouched.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

__all__ = [
    "atomic_path",
    "atomic_write",
    "load_npz",
    "netcdf_attrs",
    "read_netcdf",
    "save_npz",
    "write_netcdf",
    "write_text",
]

PathLike = str | os.PathLike[str]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    """Persist a rename (best effort; not possible on every platform)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically.

    For writers that want a file name rather than a file object (netCDF, GSD). The temporary
    file exists (empty) when the block starts. The new file gets the old file's permissions, or
    the default ``0o666 & ~umask`` for a new file.
    """
    target = Path(path)
    directory = target.parent
    fd, name = tempfile.mkstemp(dir=directory, prefix=f".{target.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        try:
            mode = target.stat().st_mode & 0o7777
        except FileNotFoundError:
            mode = 0o666 & ~_umask()
        os.chmod(tmp, mode)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    _fsync_dir(directory)


@contextlib.contextmanager
def atomic_write(path: PathLike, mode: str = "wb", encoding: str | None = None) -> Iterator[IO]:
    """Open ``path`` for writing atomically: ``with atomic_write(p, "w") as f: f.write(...)``.

    ``mode`` is ``"wb"`` (default) or ``"w"`` (text, UTF-8 unless ``encoding`` says otherwise).
    The data is fsynced before the rename; on an exception the target is left as it was.
    """
    if mode not in ("w", "wt", "wb"):
        raise ValueError(f"atomic_write mode must be 'w' or 'wb', not {mode!r}")
    binary = "b" in mode
    if binary and encoding is not None:
        raise ValueError("atomic_write: encoding is only for text mode")
    with atomic_path(path) as tmp:
        if binary:
            fh = open(tmp, "wb")
        else:
            fh = open(tmp, "w", encoding=encoding or "utf-8", newline="")
        with fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())


def write_text(path: PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_write(path, "w", encoding=encoding) as fh:
        fh.write(text)


# --------------------------------------------------------------------------------------------
# netCDF


def _attr_value(value: Any) -> Any:
    """A value netCDF can store as an attribute, or None to drop it."""
    if value is None:
        return None
    if isinstance(value, bool | np.bool_):
        return int(value)
    if isinstance(value, str | bytes | int | float | np.integer | np.floating):
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, Mapping):
        return json.dumps(_jsonable(value))
    if isinstance(value, np.ndarray | list | tuple):
        arr = np.asarray(value)
        if arr.dtype == bool:
            return arr.astype(np.int8)
        if arr.dtype.kind in "iuf":
            return arr
        if arr.dtype.kind == "U" and arr.ndim == 1 and arr.size:
            return [str(s) for s in arr]
        return json.dumps(_jsonable(value))
    return str(value)


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple | np.ndarray):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return str(value)


def netcdf_attrs(attrs: Mapping[str, Any]) -> dict[str, Any]:
    """``attrs`` made storable in netCDF: bools to 0/1, None dropped, dicts as JSON text.

    Floats (inf and nan included), ints, strings and numeric arrays pass unchanged.
    """
    out = {}
    for key, value in attrs.items():
        stored = _attr_value(value)
        if stored is not None:
            out[str(key)] = stored
    return out


def write_netcdf(ds: Any, path: PathLike) -> None:
    """Write an ``xarray.Dataset`` to ``path`` atomically with the h5netcdf engine.

    Attributes of the dataset and of every variable are converted by :func:`netcdf_attrs`
    (the dataset passed in is not modified).
    """
    if importlib.util.find_spec("h5py") is None:
        raise ImportError("write_netcdf needs h5py, which the h5netcdf engine writes through")
    out = ds.copy(deep=False)
    out.attrs = netcdf_attrs(ds.attrs)
    for name, var in out.variables.items():
        var.attrs = netcdf_attrs(ds.variables[name].attrs)
    # no _FillValue on floats: NaN is stored as NaN and read back as NaN, and each fill value
    # costs h5netcdf an attribute of its own (a fifth of the time of writing results.nc)
    encoding = {name: {"_FillValue": None} for name, var in out.variables.items()
                if var.dtype.kind == "f"}  # fmt: skip
    with atomic_path(path) as tmp, _local_scheduler():
        out.to_netcdf(tmp, engine="h5netcdf", encoding=encoding)


@contextlib.contextmanager
def _local_scheduler():
    """In a dask worker, xarray would lock each file it writes with a cluster-wide lock (a
    client of the worker's own, a scheduler round trip per file, and a lease a dying writer
    holds for half a minute); the file is a temporary one of this process alone, so it is
    written under dask's local scheduler, whose lock is this process's."""
    if "distributed" not in sys.modules:  # no dask cluster can be in use
        yield
        return
    import dask

    with dask.config.set(scheduler="synchronous"):
        yield


def read_netcdf(path: PathLike) -> Any:
    """Load a netCDF file written by :func:`write_netcdf` into memory (file closed on return)."""
    import xarray as xr

    return xr.load_dataset(path, engine="h5netcdf")


# --------------------------------------------------------------------------------------------
# npz checkpoints


def save_npz(path: PathLike, **arrays: Any) -> None:
    """Save arrays (and scalars) to an uncompressed ``.npz`` at exactly ``path``, atomically.

    Object arrays are refused (they would need pickle to load).
    """
    converted = {}
    for key, value in arrays.items():
        arr = np.asarray(value)
        if arr.dtype.hasobject:
            raise TypeError(f"save_npz: {key!r} is an object array, which cannot be stored")
        converted[key] = arr
    with atomic_write(path, "wb") as fh:
        np.savez(fh, **converted)


def load_npz(path: PathLike) -> dict[str, np.ndarray]:
    """Read a file written by :func:`save_npz` into a dict of arrays (scalars as 0-d arrays)."""
    with np.load(path, allow_pickle=False) as data:
        return {key: data[key] for key in data.files}
