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

from granflow.simulation import next_multiple

__all__ = ["POLL_COLLISIONS", "Experiment", "load_checkpoint"]

#: The longest step, in disk-collisions (about a second of engine time): how soon a run can
#: answer a signal (SIGINT, SIGTERM) at a point where it can be checkpointed.
POLL_COLLISIONS = 2**20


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
        bars; it may raise to stop the run there, a point a checkpoint can be taken at);
        ``checkpoint(self)`` at every multiple of ``checkpoint_every`` collisions per particle.

        The checkpoints' marks are stops, and so are multiples of :data:`POLL_COLLISIONS`
        disk-collisions, so no step outlasts a few seconds of engine time; where the engine
        stops never changes the trajectory."""
        next_checkpoint = math.inf if checkpoint is None else self.next_mark(checkpoint_every)
        poll_every = POLL_COLLISIONS / self.sim.n
        while not self.reached(self.average_end):
            if self.phase == "settle" and self.reached(self.settle_end):
                self._start_averaging()
            stops = [self.average_end, *self._stops(), next_checkpoint, self.next_mark(poll_every)]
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
        """Everything needed to continue exactly, written atomically
        (:func:`granflow.checkpoint.save`: a portable file, no pickle)."""
        from granflow import checkpoint

        checkpoint.save(self, path)


def load_checkpoint(path):
    """Read an experiment written by :meth:`Experiment.save_checkpoint`, every part checked
    (:func:`granflow.checkpoint.load`; a bad file raises
    :class:`granflow.errors.CheckpointError`)."""
    from granflow import checkpoint

    return checkpoint.load(path)
