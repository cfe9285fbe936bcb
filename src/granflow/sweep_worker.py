"""The embedded sweep cluster's worker preload: warm a worker while the cluster starts.

A fresh worker process pays, before its first point can run, for importing the runner (numba,
pydantic, the flows), for the modules xarray and h5netcdf import only when a Dataset is first
built or written, and for loading the compiled kernels from the cache; a serial run pays this
once, a sweep once per worker. :func:`granflow.sweep.local_cluster` names this module as the
workers' dask preload: :func:`dask_setup` starts that work in a background thread as soon as
the worker process exists, while it registers with the scheduler and the rest of the cluster
starts, so that the first point finds it done or under way. Nothing here is needed: a point
that starts first imports and loads what it needs itself (imports and kernel loads wait for
each other, never run twice), and any failure of the warm-up is ignored.

On a cluster started by hand, ``dask worker ADDRESS --preload granflow.sweep_worker`` does
the same.

The module also ends a worker quickly when its cluster closes it: the interpreter's own
teardown of numba, LLVM and h5py takes about half a second, which would be the last thing a
sweep waits for.
"""

from __future__ import annotations

import atexit
import os
import sys
import threading

__all__ = ["POINT_STARTED", "WARM", "dask_setup", "dask_teardown", "warm", "warm_xarray"]

#: Set when :func:`warm` has finished (or given up) in this process
WARM = threading.Event()
#: Set by :func:`granflow.sweep.run_point` when a point starts: the kernels it needs are then
#: loaded by its own calls, and the warm-up stops loading others
POINT_STARTED = threading.Event()
_closing = threading.Event()


def warm() -> None:
    """Import what a point runs and load every cached kernel of this version of the sources
    (never compile one: with an empty cache the first point compiles, one worker at a time,
    see :func:`granflow.sweep.run_point`). Returns when done; never raises."""
    try:
        import granflow.runner  # noqa: F401  (numba, the config models, every flow)

        _load_cached_kernels()
        warm_xarray()
    except Exception:  # a warm-up only: the point does the same work if this did not
        pass
    finally:
        WARM.set()


def warm_xarray() -> None:
    """Build a small Dataset and write a small netCDF file in memory: the first Dataset built
    imports xarray's array backends (dask.array among them), the first file written h5netcdf
    and h5py. The file is written with h5netcdf itself: xarray would take a write lock, a
    dask one wherever a dask client is about, which cannot lock a file in memory."""
    import io

    import h5netcdf
    import numpy as np
    import xarray as xr

    xr.Dataset({"a": (("x",), np.zeros(2))}, coords={"x": np.arange(2.0)})
    xr.backends.list_engines()  # xarray's backends, h5netcdf's among them
    with h5netcdf.File(io.BytesIO(), "w") as nc:
        nc.dimensions = {"x": 2}
        var = nc.create_variable("a", ("x",), np.float64)
        var[:] = np.zeros(2)
        var.attrs["units"] = "1"


def _load_cached_kernels() -> None:
    from granflow._jit import JIT_DISABLED, kernels_cached

    if JIT_DISABLED or not kernels_cached():
        return
    from numba.core.registry import CPUDispatcher

    dispatchers = {}
    for name, module in list(sys.modules.items()):
        if name.startswith("granflow.") and module is not None:
            for value in list(vars(module).values()):
                if isinstance(value, CPUDispatcher):
                    dispatchers[id(value)] = value
    for dispatcher in dispatchers.values():
        if POINT_STARTED.is_set():
            return
        for signature in _cached_signatures(dispatcher):
            # a signature found in the cache index for these very sources loads, it does
            # not compile
            dispatcher.compile(signature)


def _cached_signatures(dispatcher) -> list:
    """The signatures the kernel cache holds for ``dispatcher``'s present source and this
    CPU (numba's own index, as its ``compile`` consults it)."""
    try:
        cache = dispatcher._cache
        index = cache._cache_file._load_index()
        codegen = dispatcher.targetctx.codegen()
        return [key[0] for key in index if key == cache._index_key(key[0], codegen)]
    except Exception:  # another numba version's internals: nothing is loaded ahead
        return []


def _exit_now() -> None:
    """At the exit of a worker its cluster closed: skip the interpreter's teardown."""
    if _closing.is_set():
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        os._exit(0)


def dask_setup(worker) -> None:
    """dask's preload hook: start :func:`warm` in a daemon thread; where the worker is a
    process of its own under a nanny, arrange its quick exit."""
    threading.Thread(target=warm, name="granflow-warm", daemon=True).start()
    import multiprocessing

    if getattr(worker, "nanny", None) and multiprocessing.parent_process() is not None:
        atexit.register(_exit_now)


def dask_teardown(worker) -> None:
    """dask's preload hook, run when the worker is closed (by its nanny or its cluster, not
    when it dies): the process may then end without the interpreter's teardown."""
    _closing.set()
