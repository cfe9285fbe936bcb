r"""The averaging window: its sums in records, and every result with an error bar.

Everything a flow reports is a function ``F`` of sums over the averaging window: the wall
impulses and the elapsed time (the wall stresses), the strip sums of the profiles (mass,
momentum, ... of each strip over the samples), the collisional virial of each strip, the
collision counts. All of those are running totals (the event loop accumulates the impulses,
the virial and the counts; :meth:`granflow.measure.strips.StripProfiles.to_arrays` the strip
sums), so the window needs nothing per sample: it keeps the totals at the boundaries of its
*records*, consecutive groups of ``record_len`` samples, and the sums over a record are the
difference of two such marks. When there are ``2 * max_records`` records, every other mark is
dropped: pairs of records merge and ``record_len`` doubles. Memory and cost stay bounded
(``max_records`` to ``2 * max_records`` records of one vector each), and the records are the
finest level of a Flyvbjerg-Petersen blocking; which marks are kept depends on the number of
samples only, so a resumed or extended run keeps the same records.

Errors (:meth:`AveragingWindow.estimate`): with ``n`` records, ``theta = F(total)`` and
``theta_b = F(total - record_b)`` (leave one record out), the jackknife pseudovalues
``p_b = n theta - (n - 1) theta_b`` are blocked as a time series
(:func:`granflow.measure.blocking.strip_errors`, one column per output): their level-0
estimate ``std(p) / sqrt(n)`` is the plain jackknife error over records, and the block length
is then grown, for every output on its own, until the estimate stops rising (to first order
a block mean of pseudovalues is the pseudovalue of the merged block). Ratios and products
(f_xy = sigma_xy / gamma^2 with gamma from the least-squares fit, S, S', the friction, the
bulk stresses) get their error with every correlation between their parts taken as it is,
since each replicate removes the same stretch of time from every input. An unfinished last
record joins the one before it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping

import numpy as np

from granflow.measure.blocking import strip_errors

__all__ = ["AveragingWindow", "Estimate", "Layout"]

#: Records kept at least (once there are samples enough); between this and twice it.
MAX_RECORDS = 256
#: Marks the store holds at first (it doubles as they come).
STORE_START = 64


class Layout:
    """Named arrays packed into one flat float64 vector (plain: a dict of shapes)."""

    def __init__(self, shapes: Mapping[str, tuple[int, ...]]):
        self.shapes = {name: tuple(int(k) for k in shape) for name, shape in shapes.items()}

    @property
    def size(self) -> int:
        return sum(math.prod(shape) for shape in self.shapes.values())

    def pack(self, arrays: Mapping[str, object]) -> np.ndarray:
        parts = []
        for name, shape in self.shapes.items():
            a = np.asarray(arrays[name], dtype=np.float64)
            if a.shape != shape:
                raise ValueError(f"{name} has shape {a.shape}, {shape} expected")
            parts.append(a.ravel())
        return np.concatenate(parts)

    def unpack(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """The named arrays of ``flat`` (``(..., size)``: leading axes are kept, so a stack
        of vectors unpacks into stacks of arrays)."""
        out = {}
        k = 0
        lead = flat.shape[:-1]
        for name, shape in self.shapes.items():
            size = math.prod(shape)
            out[name] = flat[..., k : k + size].reshape(lead + shape)
            k += size
        return out


class Estimate:
    """Values and standard errors of a function of the window (:meth:`AveragingWindow.estimate`).

    ``value[name]`` and ``error[name]`` (floats or arrays, as the function returned them),
    ``reliable[name]`` (False where blocking found no plateau: too few records for the
    correlation time, the error is then likely too small), ``blocks[name]`` (independent
    blocks at the chosen level), ``records`` (records in the window), ``pseudo[name]`` (the
    jackknife pseudovalues of a scalar, one a record, in time order) and ``record_ends``
    (each record's last sample, as the ``clock`` entry of the running totals gives it).
    """

    def __init__(self, value, error, reliable, blocks, records, pseudo=None, record_ends=None):
        self.value = value
        self.error = error
        self.reliable = reliable
        self.blocks = blocks
        self.records = records
        self.pseudo = pseudo or {}
        self.record_ends = record_ends


class AveragingWindow:
    """Running totals at record boundaries over one averaging window (see the module notes).

    ``open(vector)`` at the start of the window, ``sampled(vector)`` at every sample, each
    with the running totals as :class:`Layout` packs them (or ``skipped()`` for a sample
    whose totals :meth:`needs_totals` says are not kept, never for the last one). The window
    ends at its last sample: what accumulates after it is not part of it.
    """

    def __init__(self, shapes: Mapping[str, tuple[int, ...]], max_records: int = MAX_RECORDS):
        self.layout = Layout(shapes)
        self.max_records = int(max_records)
        self.record_len = 1
        self.pending = 0  # samples since the last mark
        self.samples = 0
        # the marks, in a store that grows by doubling (at most 2 max_records + 1 are kept)
        self.store = np.zeros((0, self.layout.size))
        self.n_marks = 0
        self.last = np.empty(0)

    # ------------------------------------------------------------------ filling
    @property
    def marks(self) -> np.ndarray:
        """The running totals at the record boundaries kept so far."""
        return self.store[: self.n_marks]

    @property
    def is_open(self) -> bool:
        return self.n_marks > 0

    def open(self, vector: np.ndarray) -> None:
        # room for a few records first: the store doubles as marks come, up to the
        # 2 max_records + 1 that are ever kept (a short window of wide records stays small)
        self.store = np.zeros((min(STORE_START, 2 * self.max_records + 1), self.layout.size))
        self.store[0] = vector
        self.n_marks = 1
        self.last = self.store[0].copy()
        self.record_len = 1
        self.pending = 0
        self.samples = 0

    def needs_totals(self) -> bool:
        """True when the next sample ends a record, so its running totals are kept; the
        totals of the samples in between are needed only at the window's last sample
        (:meth:`skipped` counts them without)."""
        return self.pending + 1 >= self.record_len

    def skipped(self) -> None:
        """Count one sample inside a record without its running totals (the window's last
        sample must be given to :meth:`sampled`)."""
        self.samples += 1
        self.pending += 1

    def sampled(self, vector: np.ndarray) -> None:
        """Count one sample, with the running totals at it."""
        self.last = np.array(vector, dtype=np.float64)
        self.samples += 1
        self.pending += 1
        if self.pending < self.record_len:
            return
        self.pending = 0
        if self.n_marks == self.store.shape[0]:
            grown = np.zeros((min(2 * self.n_marks, 2 * self.max_records + 1), self.layout.size))
            grown[: self.n_marks] = self.store
            self.store = grown
        self.store[self.n_marks] = self.last
        self.n_marks += 1
        if self.n_marks - 1 >= 2 * self.max_records:
            kept = self.store[: self.n_marks : 2].copy()
            self.store[: kept.shape[0]] = kept
            self.store[kept.shape[0] :] = 0.0
            self.n_marks = kept.shape[0]
            self.record_len *= 2

    @property
    def n_records(self) -> int:
        """Records so far (an unfinished one joins the last finished one)."""
        return self._bounds().shape[0] - 1

    def _bounds(self) -> np.ndarray:
        """The running totals bounding the records (an unfinished last record, from the last
        mark to the last sample, joins the one before it)."""
        if not self.pending:
            return self.marks
        base = self.marks[:-1] if self.marks.shape[0] > 1 else self.marks
        return np.vstack([base, self.last[None, :]])

    def records(self) -> np.ndarray:
        """The sums over each record, ``(n_records, size)``."""
        return np.diff(self._bounds(), axis=0)

    def total(self) -> dict[str, np.ndarray]:
        """The sums over the whole window, unpacked."""
        return self.layout.unpack(self.last - self.marks[0])

    # ------------------------------------------------------------------ results
    def parts(self, k: int) -> list[dict[str, np.ndarray]] | None:
        """The window cut into ``k`` consecutive parts of (nearly) equal numbers of records,
        each part's sums unpacked; None with fewer than ``k`` records."""
        bounds = self._bounds()
        n = bounds.shape[0] - 1
        if n < k:
            return None
        cuts = (np.arange(k + 1) * n) // k
        return [self.layout.unpack(bounds[b] - bounds[a]) for a, b in itertools.pairwise(cuts)]

    def estimate(self, func: Callable[[dict[str, np.ndarray]], dict], clock: str | None = None):
        """Values of ``func(sums)`` over the window and their standard errors (module notes).

        ``func`` takes the unpacked sums (a ratio of them must not depend on their scale)
        and returns a dict of floats and arrays. A ``func`` whose ``batched`` attribute is
        true takes sums with one leading axis, one set of sums along it, and returns its
        values with that leading axis: the whole window and every replica are then one call.
        ``clock``: the entry of the running totals that holds the time (for
        :attr:`Estimate.record_ends`).
        """
        total = self.last - self.marks[0]
        rec = self.records()
        n = rec.shape[0]
        batched = getattr(func, "batched", False)
        if batched:
            # row 0 the whole window, then each record left out
            stack = total[None, :] - np.vstack([np.zeros_like(total[None, :]), rec])
            with np.errstate(invalid="ignore", divide="ignore"):
                out = func(self.layout.unpack(stack if n >= 2 else stack[:1]))
            names = list(out)
            shapes = [np.shape(out[k])[1:] for k in names]
            rows = np.concatenate(
                [np.asarray(out[k], dtype=np.float64).reshape(out[k].shape[0], -1)
                 for k in names], axis=1,
            )  # fmt: skip
            value = {k: (out[k][0] if shape else float(out[k][0]))
                     for k, shape in zip(names, shapes, strict=True)}  # fmt: skip
        else:
            value = func(self.layout.unpack(total))
            names = list(value)
            shapes = [np.shape(value[k]) for k in names]

        def flat(result):
            return np.concatenate(
                [np.ravel(np.asarray(result[k], dtype=np.float64)) for k in names]
            )

        theta = rows[0] if batched else flat(value)
        error = np.full(theta.shape, np.nan)
        reliable = np.zeros(theta.shape, dtype=bool)
        blocks = np.zeros(theta.shape, dtype=np.int64)
        pseudo = None
        if n >= 2:
            with np.errstate(invalid="ignore", divide="ignore"):
                if batched:
                    replicas = rows[1:]
                else:
                    replicas = np.array([flat(func(self.layout.unpack(total - r))) for r in rec])
                pseudo = n * theta[None, :] - (n - 1.0) * replicas
            res = strip_errors(pseudo)
            error = np.asarray(res.error, dtype=np.float64)
            reliable = np.asarray(res.reliable, dtype=bool)
            blocks = np.asarray(res.n_blocks, dtype=np.int64)

        def split(a):
            out, k = {}, 0
            for name, shape in zip(names, shapes, strict=True):
                size = math.prod(shape)
                part = a[k : k + size]
                out[name] = part.reshape(shape) if shape else part[0].item()
                k += size
            return out

        ends = None
        if clock is not None:
            bounds = self._bounds()
            ends = np.array(self.layout.unpack(bounds[1:])[clock], dtype=np.float64)
        series = {}
        if pseudo is not None:
            k = 0
            for name, shape in zip(names, shapes, strict=True):
                if not shape:
                    series[name] = pseudo[:, k]
                k += math.prod(shape)
        return Estimate(value, split(error), split(reliable), split(blocks), n, series, ends)
