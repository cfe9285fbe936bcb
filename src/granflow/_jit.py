"""Numba options for the whole package.

Every compiled kernel in granflow is declared with :func:`njit` from this module, so the
options live in one place: results cached on disk (the first import compiles, later ones
load in well under a second), ``nogil`` so sweeps can run kernels in threads, and no
``fastmath`` (the engine relies on IEEE float64 semantics for its round-off guards).

Set ``GRANFLOW_DISABLE_JIT=1`` to run every kernel as plain Python for debugging (slow);
it sets numba's own ``NUMBA_DISABLE_JIT`` before numba is imported.
"""

from __future__ import annotations

import os

if os.environ.get("GRANFLOW_DISABLE_JIT", "0") not in ("", "0"):
    os.environ["NUMBA_DISABLE_JIT"] = "1"

import numba

__all__ = ["JIT_DISABLED", "njit"]

JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")


def njit(*args, **kwargs):
    """``numba.njit`` with granflow's defaults (``cache=True``, ``nogil=True``)."""
    kwargs.setdefault("cache", True)
    kwargs.setdefault("nogil", True)
    kwargs.setdefault("error_model", "numpy")
    if args and callable(args[0]) and len(args) == 1 and not kwargs.get("_sig"):
        return numba.njit(**kwargs)(args[0])
    return numba.njit(*args, **kwargs)
