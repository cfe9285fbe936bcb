"""Numba options for the whole package.

Every compiled kernel in granflow is declared with :func:`njit` from this module, so the
options live in one place: results cached on disk (the first import compiles, later ones
load in well under a second), ``nogil`` so sweeps can run kernels in threads, and no
``fastmath`` (the engine relies on IEEE float64 semantics for its round-off guards).

Set ``GRANFLOW_DISABLE_JIT=1`` to run every kernel as plain Python for debugging (slow);
it sets numba's own ``NUMBA_DISABLE_JIT`` before numba is imported.

Where the compiled kernels are kept: numba checks a cached kernel only against its own source
file, not against the kernels it calls from other files, so after an upgrade (or an edit) that
changes only a callee, the caller would run stale code. granflow therefore keeps its kernels in
a directory named by a digest of all of its source files (:data:`KERNEL_CACHE`): any change of
the package compiles afresh. It lies under ``$GRANFLOW_CACHE_DIR``, else
``$XDG_CACHE_HOME/granflow``, else ``~/.cache/granflow``; other numba code is not affected.
When a new version first compiles, the directories of other versions unused for a week are
removed, beyond the three most recently used (:func:`prune_kernel_caches`).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

if os.environ.get("GRANFLOW_DISABLE_JIT", "0") not in ("", "0"):
    os.environ["NUMBA_DISABLE_JIT"] = "1"

import numba


def _skip_blas_probe():
    """numba asks whether scipy's BLAS is there when its first kernel is compiled or loaded,
    by importing scipy.linalg: a third of a second of every start. The answer only decides
    how np.correlate and np.convolve run inside kernels, which granflow's kernels do not call
    (np.dot and np.linalg still import the BLAS when a kernel uses them). So the question is
    put now, with scipy.linalg hidden (an import of a module whose sys.modules entry is None
    fails at once); afterwards scipy.linalg imports as usual. Nothing is done if either module
    is already imported."""
    import sys

    if JIT_DISABLED or "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None
    try:
        import numba.np.arraymath  # noqa: F401  (its import asks)
    finally:
        del sys.modules["scipy.linalg"]


__all__ = [
    "CACHING",
    "JIT_DISABLED",
    "KERNEL_CACHE",
    "kernels_cached",
    "njit",
    "prefetch",
    "prune_kernel_caches",
]

JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
_skip_blas_probe()


def kernel_sources() -> list[Path]:
    """Every source file of the package, subpackages too (measure/ holds kernels, and a kernel
    may call into any module): the kernel cache's digest covers them all, so a change anywhere
    compiles afresh and never leaves a stale callee."""
    return sorted(Path(__file__).resolve().parent.rglob("*.py"))


def _kernel_cache() -> Path:
    digest = hashlib.sha256()
    top = Path(__file__).resolve().parent
    for source in kernel_sources():
        digest.update(source.relative_to(top).as_posix().encode() + b"\0" + source.read_bytes())
    base = os.environ.get("GRANFLOW_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "granflow",
    )
    return Path(base) / f"kernels-{digest.hexdigest()[:16]}"


KERNEL_CACHE = _kernel_cache()


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.touch()
        probe.unlink()
        return True
    except OSError:
        return False


#: True if this version of the sources has no kernel directory yet (first import after an
#: upgrade or an edit)
NEW_VERSION = not KERNEL_CACHE.exists()
#: False where KERNEL_CACHE cannot be written: numba would then cache beside the sources,
#: where a changed callee goes unnoticed, so the kernels are compiled afresh in each process
CACHING = JIT_DISABLED or _writable(KERNEL_CACHE)

#: kernel directories of other versions kept beside this one (the most recently used), and
#: how long one must have gone unused before it is removed
KEEP_OTHER_VERSIONS = 3
PRUNE_AFTER_DAYS = 7.0


def prune_kernel_caches(
    current: Path,
    keep: int = KEEP_OTHER_VERSIONS,
    days: float = PRUNE_AFTER_DAYS,
    now: float | None = None,
) -> list[Path]:
    """Mark ``current`` as used and remove the kernel directories of other granflow versions
    beside it that are neither among the ``keep`` most recently used nor used in the last
    ``days`` days (each version compiles into a directory of its own, see above; without
    this, every upgrade would leave its kernels behind). Returns the directories removed;
    one that cannot be removed is left alone."""
    import shutil
    import time

    now = time.time() if now is None else now
    try:
        os.utime(current)
        others = [d for d in current.parent.glob("kernels-*") if d.is_dir() and d != current]
        ages = {d: d.stat().st_mtime for d in others}
    except OSError:
        return []
    by_use = sorted(others, key=ages.__getitem__, reverse=True)
    removed = []
    for d in by_use[keep:]:
        if now - ages[d] > days * 86400.0:
            shutil.rmtree(d, ignore_errors=True)
            if not d.exists():
                removed.append(d)
    return removed


if CACHING and not JIT_DISABLED:
    if NEW_VERSION:
        # a new version compiles into a new directory: the time to clear out old ones
        prune_kernel_caches(KERNEL_CACHE)
    else:
        try:
            os.utime(KERNEL_CACHE)  # used: the other versions' pruning goes by this
        except OSError:
            pass
if not CACHING:
    import warnings

    warnings.warn(
        f"granflow cannot write its kernel cache {KERNEL_CACHE} (set GRANFLOW_CACHE_DIR to a "
        "writable directory): the kernels are compiled in every process",
        RuntimeWarning,
        stacklevel=2,
    )


def kernels_cached() -> bool:
    """Are the engine's kernels compiled and cached for this version of the sources?"""
    return any(KERNEL_CACHE.glob("*/engine.run_events-*.nbi"))


def njit(*args, **kwargs):
    """``numba.njit`` with granflow's defaults (cached in :data:`KERNEL_CACHE` when it can
    be written, ``nogil=True``)."""
    kwargs.setdefault("cache", CACHING)
    kwargs.setdefault("nogil", True)
    kwargs.setdefault("error_model", "numpy")
    # numba fixes a kernel's cache directory when it is decorated
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(KERNEL_CACHE)
    try:
        if args and callable(args[0]) and len(args) == 1 and not kwargs.get("_sig"):
            return numba.njit(**kwargs)(args[0])
        return numba.njit(*args, **kwargs)
    finally:
        numba.config.CACHE_DIR = previous


if JIT_DISABLED:

    def prefetch(index, *arrays):
        """Hint that ``array[index]`` of each of ``arrays`` will be read soon (a no-op here)."""

else:
    from llvmlite import ir
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    @intrinsic
    def prefetch(typingctx, index, *arrays):
        """Hint that ``array[index]`` (row ``index`` of a 2-D array) of each of ``arrays``
        will be read soon: LLVM's ``prefetch`` of its cache line into all cache levels. It
        never faults, so a stale index is harmless; the engine uses it to fetch the data of
        the events that come next while it works on this one. Written into the caller: no
        call, no reference counts."""
        if len(arrays) == 1 and isinstance(arrays[0], types.StarArgTuple):
            arrays = tuple(arrays[0].types)
        if not isinstance(index, types.Integer) or not all(
            isinstance(a, types.Array) for a in arrays
        ):
            return None

        def codegen(context, builder, signature, args):
            idx = context.cast(builder, args[0], signature.args[0], types.intp)
            i8p = ir.IntType(8).as_pointer()
            i32 = ir.IntType(32)
            fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
            fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0i8")
            for k, aryty in enumerate(arrays):
                value = builder.extract_value(args[1], k)
                ary = context.make_array(aryty)(context, builder, value)
                zero = context.get_constant(types.intp, 0)
                ptr = cgutils.get_item_pointer(  # the first element of row ``index``
                    context,
                    builder,
                    aryty,
                    ary,
                    [idx] + [zero] * (aryty.ndim - 1),
                    wraparound=False,
                )
                # read (0), high temporal locality (3), data cache (1)
                args_ = [builder.bitcast(ptr, i8p), ir.Constant(i32, 0), ir.Constant(i32, 3),
                         ir.Constant(i32, 1)]  # fmt: skip
                builder.call(fn, args_)
            return context.get_dummy_value()

        return types.void(index, types.StarArgTuple.from_types(arrays)), codegen
