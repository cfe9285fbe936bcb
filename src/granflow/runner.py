"""Run a config into an output directory: the work behind ``granflow run``.

``DIR`` receives (each written atomically, so no crash leaves a half-written file):

* ``config.toml``: the resolved config (every default filled in);
* ``checkpoint.gfc``: the whole experiment (:mod:`granflow.checkpoint`) every
  ``output.checkpoint_seconds`` of wall time (or at every multiple of
  ``output.checkpoint_every`` collisions per particle, when set), at a signal and at the end;
  ``resume=True`` continues from it exactly, and with a longer ``run.average`` or
  ``run.average_strain`` extends a finished run's averaging (the result equals a run that
  asked for the longer average from the start);
* ``results.nc``: the results (xarray / netCDF, engine units, ``units`` and ``long_name`` on
  every variable, the resolved config as global attributes);
* ``state.npz``: the final state (:meth:`granflow.simulation.Simulation.load` reads it);
* ``snapshot.png``: the final state drawn to scale, coloured by spin (like figure 2);
* ``trajectory.gsd`` when ``output.gsd_every > 0``.

SIGINT and SIGTERM (in the main thread) do not stop the run where it stands: it goes on to the
end of its step (at most :data:`granflow.flows.base.POLL_COLLISIONS` disk-collisions), writes
a checkpoint there and raises :class:`granflow.errors.Interrupted`; a second signal stops it
at once, leaving the last checkpoint. The checkpoints are taken where the run stops anyway
and written atomically, so a run killed at any moment (even by SIGKILL) and resumed gives the
results of a run never stopped, and its trajectory drops the frames written after the
checkpoint it resumes from.
"""

from __future__ import annotations

import signal
import threading
import time
import warnings
from pathlib import Path

from granflow.config import load_config
from granflow.errors import GranflowError, Interrupted
from granflow.flows import make_run, preflight
from granflow.flows.base import EXTENDABLE
from granflow.io import write_netcdf, write_text
from granflow.simulation import next_multiple

__all__ = ["CHECKPOINT", "make_run", "run_config"]

CHECKPOINT = "checkpoint.gfc"
OLD_CHECKPOINT = "checkpoint.pkl"  # the pickles of earlier versions, never read
SIGNALS = (signal.SIGINT, signal.SIGTERM)


class _Signals:
    """SIGINT and SIGTERM noted while the block runs (main thread only; elsewhere, as in a
    sweep's worker threads, signals are left to their owner). A second one raises
    :class:`Interrupted` at once."""

    def __init__(self):
        self.received = None
        self.previous = {}

    def _note(self, signum, frame):
        if self.received is not None:
            name = signal.Signals(signum).name
            raise Interrupted(f"stopped at once by a second signal ({name}), without a "
                              "checkpoint", signum)  # fmt: skip
        self.received = signum

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in SIGNALS:
                self.previous[sig] = signal.signal(sig, self._note)
        return self

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def run_config(config, outdir, *, resume=False, progress=None, log=print):
    """Run ``config`` (a Config, dict or TOML path) into ``outdir``; returns the results.

    ``progress`` is a callable ``progress(run)`` called as the run advances (the CLI passes a
    progress bar); ``log`` receives one-line messages. Raises :class:`Interrupted` after
    writing a checkpoint when SIGINT or SIGTERM arrives (see the module notes).
    """
    config = load_config(config)
    outdir = Path(outdir)
    with _Signals() as signals:
        exp = _start(config, outdir, resume, log)
        return _run(exp, config, outdir, resume, progress, log, signals)


def _start(config, outdir, resume, log):
    """The experiment: fresh, or read from the checkpoint in ``outdir``."""
    from granflow.flows.base import load_checkpoint

    ckpt = outdir / CHECKPOINT
    preflight(config)  # a system that cannot fit in memory stops here, before any work
    if not resume:
        outdir.mkdir(parents=True, exist_ok=True)
        return make_run(config)
    if not ckpt.exists():
        if (outdir / OLD_CHECKPOINT).exists():
            raise GranflowError(
                f"--resume: {outdir / OLD_CHECKPOINT} is a checkpoint of an earlier granflow "
                f"(a pickle, which is no longer read: the format changed to {CHECKPOINT}); "
                "start the run afresh, without --resume"
            )
        raise GranflowError(f"--resume: there is no checkpoint in {outdir} (no {CHECKPOINT})")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        exp = load_checkpoint(ckpt)
    for w in caught:
        log(f"warning: {w.message}")
    grown = _resume_changes(exp.config, config, ckpt, outdir)
    if grown:
        exp.extend(config)
        log(f"extending the averaging: {', '.join(grown)}")
    log(f"resuming from {ckpt} at {exp.cpp:.1f} collisions per particle")
    return exp


def _run(exp, config, outdir, resume, progress, log, signals):
    ckpt = outdir / CHECKPOINT
    write_text(outdir / "config.toml", config.to_toml())

    writer = None
    gsd_every = config.output.gsd_every
    if gsd_every > 0:
        from granflow.trajectory import GsdWriter, keep_frames_through

        path = outdir / "trajectory.gsd"
        append = resume and path.exists()
        if append:
            keep_frames_through(path, exp.sim.increments)
        elif resume:
            log(f"warning: {path} is missing: the trajectory starts at {exp.cpp:.1f} "
                "collisions per particle")  # fmt: skip
        writer = GsdWriter(path, mode="a" if append else "w")
        next_frame = [next_multiple(exp.cpp, gsd_every, exp.sim.n)]

    def stop_if_signalled(run):
        if signals.received is None:
            return
        save(run)
        name = signal.Signals(signals.received).name
        raise Interrupted(
            f"interrupted by {name} at {run.cpp:.1f} collisions per particle; checkpoint "
            f"written to {ckpt}",
            signals.received,
            checkpoint=ckpt,
            collisions_per_particle=run.cpp,
        )

    every_seconds = config.output.checkpoint_every is None
    seconds = config.output.checkpoint_seconds
    last_saved = [time.perf_counter()]

    def save(run):
        if writer is not None:
            writer.flush()  # every frame up to the checkpoint is in the file before it
        run.save_checkpoint(ckpt)
        last_saved[0] = time.perf_counter()

    def step(run):
        if every_seconds and time.perf_counter() - last_saved[0] >= seconds:
            save(run)  # a stop of the run: as good a place as any (none changes the trajectory)
        if writer is not None and run.cpp >= next_frame[0] - 0.5 / run.sim.n:
            writer.append(run.sim, run.sim.increments)
            next_frame[0] = next_multiple(run.cpp, gsd_every, run.sim.n)
        if progress is not None:
            progress(run)
        stop_if_signalled(run)

    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            stop_if_signalled(exp)  # a signal while building or loading
            exp.run(callback=step, checkpoint=save, checkpoint_every=config.output.checkpoint_every,
                    frame_every=gsd_every if gsd_every > 0 else None)  # fmt: skip
        finally:
            if writer is not None:
                writer.close()
            for w in caught:
                log(f"warning: {w.message}")
    exp.save_checkpoint(ckpt)
    results = exp.results()
    results.attrs["run_seconds"] = time.perf_counter() - t0
    write_netcdf(results, outdir / "results.nc")
    exp.sim.save(outdir / "state.npz")
    if config.output.snapshot:
        from granflow.plotting import save_snapshot

        save_snapshot(exp.sim, outdir / "snapshot.png",
                      title=f"{config.cell.kind}, {exp.sim.n} disks")  # fmt: skip
    return results


def _resume_changes(old, new, ckpt, outdir):
    """The settings a resume may change: exactly ``run.average`` and ``run.average_strain``,
    and only upwards (``run.progress`` is not part of the run). Returns the grown ones as
    ``"run.average 500 -> 800"``; any other change is refused, naming the setting."""
    a, b = old.flat(), new.flat()
    grown = []
    for key in sorted(set(a) | set(b)):
        if key == "run.progress" or a.get(key) == b.get(key):
            continue
        section, _, name = key.partition(".")
        if section == "run" and name in EXTENDABLE and key in a and key in b:
            if b[key] < a[key]:
                raise GranflowError(
                    f"--resume: {key} = {b[key]:g} is shorter than the {a[key]:g} {ckpt} was "
                    "run with; an averaging can only be extended"
                )
            grown.append(f"{key} {a[key]:g} -> {b[key]:g}")
            continue
        was = a.get(key, "unset")
        now = b.get(key, "unset")
        raise GranflowError(
            f"--resume: {key} = {now} differs from the {was} {ckpt} was run with (see "
            f"{outdir / 'config.toml'}); only run.average and run.average_strain may change, "
            "to extend the averaging"
        )
    return grown
