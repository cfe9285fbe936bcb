"""Where the engine state lives: one block of memory, on huge pages where the system has them.

An event touches a dozen or so state arrays at unrelated places: the disks of the event, their
neighbours, the calendar's pool. At 10^6 disks the state spans about 170 MB. With 4 KiB pages
nearly every one of those reads also misses the address-translation cache (TLB) and waits for a
page walk; on 2 MiB pages the whole state needs under a hundred translations. Linux backs an
anonymous mapping with such pages when asked (``madvise(MADV_HUGEPAGE)``, transparent huge
pages); elsewhere the block is an ordinary mapping and only the layout below applies.

The arrays are laid out one after another, each starting on its own cache line and shifted by
a further line per array: arrays that start at the same offset within a page put their element
``i`` into the same set of the first-level cache, and the engine reads element ``i`` of many
arrays at once (measured at N = 10^6: +15 % collisions per second, see ``benchmarks/``).
"""

from __future__ import annotations

import mmap
import os

import numpy as np

__all__ = ["HUGE_PAGE", "LINE", "huge_pages_in_use", "packed", "physical_memory"]

HUGE_PAGE = 2 << 20  # bytes of a huge page (x86-64, arm64 with 4 KiB base pages)
LINE = 64  # bytes of a cache line
PAGE = 4096
_HUGEPAGE_ADVICE = getattr(mmap, "MADV_HUGEPAGE", None)  # Linux only
_PRIVATE = getattr(mmap, "MAP_PRIVATE", None)  # POSIX only


def packed(arrays):
    """Copies of ``arrays`` (same shapes, dtypes and contents, C-contiguous) in one block.

    A block of at least a huge page is a mapping of its own, asked for huge pages, each array
    on a fresh page shifted by one more cache line than the last; a smaller one is one numpy
    buffer with each array on its own cache line. The block is released with the last of the
    copies. Returns a tuple in the order given."""
    arrays = [np.ascontiguousarray(a) for a in arrays]
    spread = sum(a.nbytes for a in arrays) >= HUGE_PAGE
    offsets = []
    size = 0
    for k, a in enumerate(arrays):
        if spread:  # distinct cache sets for a[i], b[i], ... (see the module's notes)
            size = -(-size // PAGE) * PAGE + (k % (PAGE // LINE)) * LINE
        else:
            size = -(-size // LINE) * LINE
        offsets.append(size)
        size += a.nbytes
    if spread and _PRIVATE is not None:
        # private: a shared anonymous mapping would be backed by shmem, without huge pages
        block = mmap.mmap(-1, size + HUGE_PAGE, flags=_PRIVATE | mmap.MAP_ANONYMOUS)
        if _HUGEPAGE_ADVICE is not None:
            try:
                block.madvise(_HUGEPAGE_ADVICE)
            except OSError:  # a kernel without transparent huge pages
                pass
        raw = np.frombuffer(block, dtype=np.uint8)
    else:
        raw = np.empty(size + HUGE_PAGE if spread else size + LINE, dtype=np.uint8)
    start = -raw.ctypes.data % (HUGE_PAGE if spread else LINE)
    out = []
    for a, off in zip(arrays, offsets, strict=True):
        view = raw[start + off : start + off + a.nbytes].view(a.dtype).reshape(a.shape)
        view[...] = a
        out.append(view)
    return tuple(out)


def huge_pages_in_use() -> int:
    """Bytes of this process's memory now backed by transparent huge pages (0 if unknown)."""
    try:
        with open("/proc/self/smaps_rollup") as f:
            for line in f:
                if line.startswith("AnonHugePages:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def physical_memory() -> int | None:
    """Bytes of memory this machine has (None where the system does not say)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return None
