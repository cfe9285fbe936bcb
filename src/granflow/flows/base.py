"""What every experiment shares: a settling phase, an averaging phase, checkpoints.

Both phases are counted in collisions per particle. The loop advances the simulation to the
next scheduled stop (end of a phase, a sample, a control step, ...), lets the experiment act,
and repeats; schedules are multiples of their interval in collisions per particle
(:func:`granflow.simulation.next_multiple`), so where a run was interrupted and resumed never
changes what it does. Subclasses (:class:`granflow.flows.couette.CouetteRun`,
:class:`granflow.flows.box.BoxRun`) provide ``_stops``, ``_after_step`` and ``_start_averaging``.
"""

from __future__ import annotations

import math
import pickle

import xarray as xr

from granflow.io import atomic_write
from granflow.simulation import next_multiple

__all__ = ["Experiment", "add_scalars", "load_checkpoint", "merge_measurements"]


class Experiment:
    """Base of the experiments; ``self.sim``, ``self.config``, ``self.settle_end``,
    ``self.average_end`` and ``self.phase`` are set by the subclass."""

    phase: str

    @property
    def cpp(self) -> float:
        """Collisions per particle so far."""
        return self.sim.collisions_per_particle

    def reached(self, mark: float) -> bool:
        """True once ``mark`` (collisions per particle) is reached, within half a collision."""
        return self.cpp >= mark - 0.5 / self.sim.n

    def next_mark(self, every: float) -> float:
        return next_multiple(self.cpp, every, self.sim.n)

    # the hooks
    def _stops(self) -> list[float]:
        """Scheduled stops ahead, besides the ends of the phases."""
        return []

    def _advance(self, step: float) -> None:
        self.sim.run(collisions=step, chunk=step)

    def _after_step(self) -> None:
        """Act on whatever stop was reached."""

    def _start_averaging(self) -> None:
        self.phase = "average"

    def run(self, callback=None, checkpoint=None, checkpoint_every=None):
        """Run both phases to the end. ``callback(self)`` is called after every step (progress
        bars); ``checkpoint(self)`` every ``checkpoint_every`` collisions per particle."""
        next_checkpoint = math.inf if checkpoint is None else self.next_mark(checkpoint_every)
        while not self.reached(self.average_end):
            if self.phase == "settle" and self.reached(self.settle_end):
                self._start_averaging()
            stops = [self.average_end, *self._stops()]
            if self.phase == "settle":
                stops.append(self.settle_end)
            self._advance(max(min(stops) - self.cpp, 0.5 / self.sim.n))
            self._after_step()
            if callback is not None:
                callback(self)
            if self.reached(next_checkpoint):
                checkpoint(self)
                next_checkpoint = self.next_mark(checkpoint_every)
        if self.phase == "settle":
            self._start_averaging()
        return self

    def save_checkpoint(self, path):
        """Everything needed to continue exactly (written atomically)."""
        with atomic_write(path, "wb") as fh:
            pickle.dump(self, fh, protocol=pickle.HIGHEST_PROTOCOL)


def load_checkpoint(path):
    """Read an experiment written by :meth:`Experiment.save_checkpoint` and check its state."""
    with open(path, "rb") as fh:
        run = pickle.load(fh)
    if not isinstance(run, Experiment):
        raise ValueError(f"{path} is not a granflow checkpoint")
    run.sim._check_no_overlap()
    return run


# --------------------------------------------------------------------------------------------
# results assembly shared by the flows


def add_scalars(ds, scalars):
    """``ds`` with the scalars ``{name: (value, units, long_name)}`` added as 0-d variables."""
    for name, (val, units, long_name) in scalars.items():
        ds[name] = ((), val, {"units": units, "long_name": long_name})
    return ds


def merge_measurements(ds, velocity=None, angles=None, contacts=None, pairs=None):
    """``ds`` merged with the measurements of sections 4 and 6 that are given and hold data:
    the velocity distributions, P(theta) (its counts as ``P_counts``), g(theta) (as
    ``g_counts``; only beside P(theta)) and the pair correlations (``pair_n``,
    ``pair_n_test``)."""
    if velocity is not None:
        ds = xr.merge([ds, velocity.to_dataset().drop_attrs(deep=False)], compat="override")
    if angles is not None and angles.counts.sum() > 0:
        ang = angles.to_dataset().rename(counts="P_counts")
        ds = xr.merge([ds, ang.drop_attrs(deep=False)], compat="override")
        if contacts is not None and contacts.counts.sum() > 0:
            con = contacts.to_dataset().rename(counts="g_counts")
            ds = xr.merge([ds, con.drop_attrs(deep=False)], compat="override")
    if pairs is not None and pairs.n_samples > 0:
        pairs_ds = pairs.to_dataset().rename(n="pair_n", n_test="pair_n_test")
        ds = xr.merge([ds, pairs_ds.drop_attrs(deep=False)], compat="override")
    return ds
